"""Run a trained pose model on any image folder or video (`wganvo infer`).

Frames are preprocessed exactly as the preprocess stage does (data/preprocess.py: the central
`crop` box, cut to the image within `crop_tolerance` px, then an area-interpolated resize to the
network's 128x96; grey), every consecutive pair goes through the network (evaluate.py), and the
motions accumulate to a trajectory, the first pose the identity. Only the 128x96 frames are kept
in memory (12 KB each). No params.yaml is needed: the model file carries its own config.
"""

from __future__ import annotations

import time
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path

import cv2
import numpy as np
import torch

from wganvo.data.images import opencv_path, read_image_grey
from wganvo.data.preprocess import central_crop_box, crop_and_resize
from wganvo.errors import DataError
from wganvo.evaluation.evaluate import predict_trajectory
from wganvo.fsutil import read_bytes
from wganvo.models.critic import IMAGE_SIZE
from wganvo.progress import ProgressFn

IMAGE_SUFFIXES = (".png", ".jpg", ".jpeg", ".bmp", ".tif", ".tiff", ".pgm", ".ppm", ".webp")
NETWORK_SIZE = (IMAGE_SIZE[1], IMAGE_SIZE[0])  # (w, h) = (128, 96)


def list_images(folder: Path) -> list[Path]:
    """Image files of a folder in name order (KITTI's 000000.png ... sort correctly)."""
    folder = Path(folder)
    if not folder.is_dir():
        raise DataError(f"{folder}: no such image folder")
    files = sorted(p for p in folder.iterdir() if p.suffix.lower() in IMAGE_SUFFIXES)
    for p in files:  # a folder, a dangling link or a link loop where a frame should be
        if not p.is_file():
            read_bytes(p, "image")
            raise DataError(f"{p}: not a regular file, expected an image")
    if len(files) < 2:
        raise DataError(f"{folder}: {len(files)} image(s) found, need at least 2 ({', '.join(IMAGE_SUFFIXES)})")
    return files


def iter_folder(files: list[Path]) -> Iterator[np.ndarray]:
    for path in files:
        yield read_image_grey(path)


def video_frame_count(path: Path) -> int | None:
    cap = cv2.VideoCapture(opencv_path(path))
    try:
        n = int(cap.get(cv2.CAP_PROP_FRAME_COUNT)) if cap.isOpened() else 0
    finally:
        cap.release()
    return n if n > 0 else None


def iter_video(path: Path) -> Iterator[np.ndarray]:
    """Grey frames of a video file, decoded by OpenCV."""
    path = Path(path)
    if not path.is_file():
        raise DataError(f"{path}: no such video file")
    cap = cv2.VideoCapture(opencv_path(path))
    if not cap.isOpened():
        raise DataError(f"{path}: OpenCV cannot open this video")
    try:
        while True:
            ok, frame = cap.read()
            if not ok:
                break
            yield cv2.cvtColor(frame, cv2.COLOR_BGR2GRAY) if frame.ndim == 3 else frame
    finally:
        cap.release()


def preprocess_stream(
    frames: Iterator[np.ndarray],
    crop: tuple[int, int],
    crop_tolerance: int,
    source: str,
    progress: ProgressFn | None = None,
) -> tuple[np.ndarray, tuple[int, int], tuple[int, int, int, int]]:
    """(N, 96, 128) uint8 network frames, the native size (w, h) and the crop box used."""
    out: list[np.ndarray] = []
    box = native = None
    for k, image in enumerate(frames):
        size = (int(image.shape[1]), int(image.shape[0]))
        if native is None:
            native = size
            try:
                box = central_crop_box(native, crop, crop_tolerance)
            except DataError as e:
                raise DataError(f"{source}: {e} (choose a smaller --crop)") from None
        elif size != native:
            raise DataError(f"{source}: frame {k} is {size[0]}x{size[1]}, the first is {native[0]}x{native[1]}")
        assert box is not None  # set with the first frame
        out.append(crop_and_resize(image, box, NETWORK_SIZE))
        if progress is not None:
            progress(1)
    if len(out) < 2:
        raise DataError(f"{source}: {len(out)} frame(s), need at least 2")
    assert native is not None and box is not None
    return np.stack(out), native, box


@dataclass(frozen=True)
class InferResult:
    poses: np.ndarray  # (N, 4, 4) T_w_i, the first the identity
    native_size: tuple[int, int]
    crop_box: tuple[int, int, int, int]
    seconds_total: float  # decode + preprocess + network
    seconds_network: float

    @property
    def fps(self) -> float:
        return len(self.poses) / self.seconds_total if self.seconds_total > 0 else float("inf")

    @property
    def network_fps(self) -> float:
        return (len(self.poses) - 1) / self.seconds_network if self.seconds_network > 0 else float("inf")


def infer(
    model: torch.nn.Module,
    frames: Iterator[np.ndarray],
    source: str,
    crop: tuple[int, int] = (500, 375),
    crop_tolerance: int = 5,
    device: torch.device | None = None,
    batch: int = 64,
    progress: ProgressFn | None = None,
) -> InferResult:
    """Trajectory of a stream of grey frames through `model` (a loaded critic)."""
    device = device or torch.device("cpu")
    start = time.perf_counter()
    images, native, box = preprocess_stream(frames, crop, crop_tolerance, source, progress)
    model = model.to(device).eval()
    t_net = time.perf_counter()
    poses = predict_trajectory(model, images, batch, device)
    if device.type == "cuda":
        torch.cuda.synchronize(device)
    end = time.perf_counter()
    return InferResult(poses, native, box, end - start, end - t_net)
