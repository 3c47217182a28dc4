"""Raw KITTI frames -> the 128x96 grey frames table (paper, Sec. 4.1).

Each left grey image (image_0) is cropped to its central `crop` region (500x375 px by default,
centred whatever the sequence's native size: KITTI has 1241x376, 1242x375 and 1226x370) and resized
to `size` (128x96) with area interpolation. The intrinsics of the result follow both operations
(geometry/projection.py): the crop shifts the principal point by the box corner, the resize scales f
and maps c -> (c + 0.5) s - 0.5.

A crop larger than the image is an error, except by at most `crop_tolerance` px, where the box is cut
to the image in that dimension: KITTI 04-12 are 370 rows high for the paper's 375-row crop. The box
actually used is stored in the table, and K follows it exactly.

PNG decoding (data/images.py) runs on a thread pool: OpenCV releases the GIL while it decodes.
"""

from __future__ import annotations

import os
from collections.abc import Sequence
from pathlib import Path

import cv2
import numpy as np

from wganvo.config import PreprocessConfig, validate
from wganvo.data.frames import FrameTable, open_frames, write_frames
from wganvo.data.images import map_ordered, read_grey
from wganvo.data.kitti import read_sequence
from wganvo.errors import DataError
from wganvo.fsutil import check_output
from wganvo.geometry.projection import crop_intrinsics, scale_intrinsics
from wganvo.progress import ProgressFn
from wganvo.runtime import resolve_workers

# --------------------------------------------------------------------------------------------
# Geometry of the crop


def central_crop_box(
    native_size: tuple[int, int], crop: tuple[int, int], tolerance: int = 0
) -> tuple[int, int, int, int]:
    """(x0, y0, w, h) of the central `crop` (w, h) of an image of `native_size` (w, h).

    The box is centred (an odd margin puts the extra pixel right/below). Where the crop exceeds the
    image by at most `tolerance` px it is cut to the image; beyond that, DataError.
    """
    (W, H), (cw, ch) = native_size, crop
    if cw <= 0 or ch <= 0:
        raise DataError(f"crop {cw}x{ch} must be positive")
    if cw > W + tolerance or ch > H + tolerance:
        raise DataError(
            f"crop {cw}x{ch} (preprocess.crop) is larger than the {W}x{H} image "
            f"(preprocess.crop_tolerance allows {tolerance} px)"
        )
    cw, ch = min(cw, W), min(ch, H)
    return (W - cw) // 2, (H - ch) // 2, cw, ch


def preprocessed_intrinsics(K: np.ndarray, box: tuple[int, int, int, int], size: tuple[int, int]) -> np.ndarray:
    """K (3, 3) of the image cropped to `box` (x0, y0, w, h) and resized to `size` (w, h)."""
    x0, y0, cw, ch = box
    return scale_intrinsics(crop_intrinsics(K, x0, y0), size[0] / cw, size[1] / ch)


def crop_and_resize(image: np.ndarray, box: tuple[int, int, int, int], size: tuple[int, int]) -> np.ndarray:
    """(H, W) uint8 -> (size[1], size[0]) uint8: crop to `box`, then area-interpolated resize."""
    x0, y0, cw, ch = box
    return cv2.resize(image[y0 : y0 + ch, x0 : x0 + cw], tuple(size), interpolation=cv2.INTER_AREA)


# --------------------------------------------------------------------------------------------
# A whole sequence


def preprocess_images(
    files: Sequence[Path],
    crop: tuple[int, int],
    size: tuple[int, int],
    crop_tolerance: int = 0,
    workers: int = 0,
    progress: ProgressFn | None = None,
) -> tuple[np.ndarray, tuple[int, int], tuple[int, int, int, int]]:
    """Decode, crop and resize PNG frames in parallel.

    Returns images (N, size[1], size[0]) uint8, the native size (w, h) and the crop box. Every image
    must have the first one's size (DataError naming the first that does not).
    """
    if not files:
        raise DataError("no frames to preprocess")
    first = read_grey(files[0])
    native = (int(first.shape[1]), int(first.shape[0]))
    try:
        box = central_crop_box(native, crop, crop_tolerance)
    except DataError as e:
        raise DataError(f"{files[0]}: {e}") from None
    out = np.empty((len(files), size[1], size[0]), dtype=np.uint8)

    def one(i: int) -> None:
        image = first if i == 0 else read_grey(files[i])
        if image.shape != first.shape:
            raise DataError(
                f"{files[i]}: image is {image.shape[1]}x{image.shape[0]}, but {files[0].name} is "
                f"{native[0]}x{native[1]} (every frame of a sequence must have one size)"
            )
        out[i] = crop_and_resize(image, box, size)

    map_ordered(one, len(files), resolve_workers(workers), progress)
    return out, native, box


def preprocess_sequence(
    raw: str | os.PathLike[str],
    sequence: str,
    out: str | os.PathLike[str],
    cfg: PreprocessConfig,
    progress: ProgressFn | None = None,
) -> FrameTable:
    """Write the frames table of `raw`/sequences/`sequence` to `out` (atomically) and open it.

    Poses come from `raw`/poses/`sequence`.txt when it exists (one per frame, else DataError); the
    table then has no T_w_c column.
    """
    validate(cfg, "preprocess")
    check_output(out)
    seq = read_sequence(raw, sequence, cameras=("image_0",))
    poses = seq.poses()
    K_native = seq.calib().intrinsics("P0")
    images, native, box = preprocess_images(
        seq.images["image_0"], cfg.crop, cfg.size, cfg.crop_tolerance, cfg.workers, progress
    )
    write_frames(
        out,
        sequence=sequence,
        images=images,
        K=preprocessed_intrinsics(K_native, box, cfg.size),
        native_size=native,
        crop_box=box,
        poses=poses,
        mirrored=False,
    )
    return open_frames(out)
