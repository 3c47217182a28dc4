"""Tiny KITTI-layout sequences for the data tests, written into tmp_path.

Images are blurred-noise textures (SIFT finds plenty of keypoints); the right image of a stereo
pair is the left one seen from the right camera of a fronto-parallel textured plane at `depth`, i.e.
the left image shifted left by the disparity f b / depth.
"""

from __future__ import annotations

from pathlib import Path

import cv2
import numpy as np

from wganvo.data.kitti import poses_path, sequence_dir, write_calib, write_poses, write_times
from wganvo.geometry.se3 import make_pose

F, BASELINE = 718.856, 0.5371  # KITTI 00-02: focal length (px), stereo baseline (m)


def intrinsics(size: tuple[int, int]) -> np.ndarray:
    """A KITTI-like K for an image of `size` (w, h), principal point a little off centre."""
    w, h = size
    return np.array([[F, 0.0, (w - 1) / 2 + 6.7], [0.0, F, (h - 1) / 2 - 2.3], [0.0, 0.0, 1.0]])


def calib(size: tuple[int, int], with_p1: bool = True) -> dict[str, np.ndarray]:
    K = intrinsics(size)
    P0 = np.hstack([K, np.zeros((3, 1))])
    P1 = np.hstack([K, np.array([[-F * BASELINE], [0.0], [0.0]])])
    return {"P0": P0, "P1": P1} if with_p1 else {"P0": P0}


def texture(rng: np.random.Generator, size: tuple[int, int], blur: float = 2.0) -> np.ndarray:
    """(h, w) uint8 blurred noise with full contrast."""
    w, h = size
    img = cv2.GaussianBlur(rng.normal(size=(h, w)).astype(np.float32), (0, 0), blur)
    img = (img - img.min()) / (img.max() - img.min())
    return (img * 255).round().astype(np.uint8)


def shift_left(image: np.ndarray, disparity: float) -> np.ndarray:
    """The right camera's view of a fronto-parallel plane: right(x) = left(x + disparity)."""
    M = np.array([[1.0, 0.0, disparity], [0.0, 1.0, 0.0]])
    h, w = image.shape
    return cv2.warpAffine(
        image, M, (w, h), flags=cv2.INTER_LINEAR | cv2.WARP_INVERSE_MAP, borderMode=cv2.BORDER_REFLECT
    )


def trajectory(n: int) -> np.ndarray:
    """(n, 4, 4) T_w_c: 1 m forward a frame, drifting right and turning slowly."""
    out = []
    for k in range(n):
        a = 0.02 * k
        R = np.array([[np.cos(a), 0, np.sin(a)], [0, 1, 0], [-np.sin(a), 0, np.cos(a)]])
        out.append(make_pose(R, np.array([0.1 * k, 0.01 * k, 1.0 * k])))
    return np.stack(out)


def write_sequence(
    root: Path,
    sequence: str = "00",
    n: int = 4,
    size: tuple[int, int] = (1241, 376),
    seed: int = 0,
    poses: bool = True,
    stereo: bool = True,
    depth: float = 10.0,
    images: list[np.ndarray] | None = None,
    T_w_c: np.ndarray | None = None,
) -> Path:
    """Write one sequence (image_0, image_1, calib.txt, times.txt, poses/XX.txt); return its folder."""
    rng = np.random.default_rng(seed)
    folder = sequence_dir(root, sequence)
    (folder / "image_0").mkdir(parents=True, exist_ok=True)
    if images is None:
        images = [texture(rng, size) for _ in range(n)]
    size = (images[0].shape[1], images[0].shape[0])
    n = len(images)
    for k, img in enumerate(images):
        cv2.imwrite(str(folder / "image_0" / f"{k:06d}.png"), img)
    if stereo:
        (folder / "image_1").mkdir(exist_ok=True)
        for k, img in enumerate(images):
            cv2.imwrite(str(folder / "image_1" / f"{k:06d}.png"), shift_left(img, F * BASELINE / depth))
    write_calib(folder / "calib.txt", calib(size))
    write_times(folder / "times.txt", [0.1 * k for k in range(n)])
    if poses:
        write_poses(poses_path(root, sequence), trajectory(n) if T_w_c is None else T_w_c)
    return folder


def blob_image(size: tuple[int, int], uv: np.ndarray, sigma: float = 5.0) -> np.ndarray:
    """(h, w) uint8: black, with a Gaussian blob (peak 255) at each (u, v) of uv (n, 2)."""
    w, h = size
    yy, xx = np.mgrid[0:h, 0:w]
    img = np.zeros((h, w))
    for u, v in uv:
        img = np.maximum(img, np.exp(-((xx - u) ** 2 + (yy - v) ** 2) / (2 * sigma**2)))
    return (img * 255).round().astype(np.uint8)


def blob_centroids(image: np.ndarray, threshold: int = 8) -> np.ndarray:
    """(m, 2) intensity centroids (u, v) of the bright blobs of a black image."""
    n, labels = cv2.connectedComponents((image > threshold).astype(np.uint8), connectivity=8)
    ys, xs = np.mgrid[0 : image.shape[0], 0 : image.shape[1]]
    weight = image.astype(np.float64)
    out = []
    for k in range(1, n):
        w = np.where(labels == k, weight, 0.0)
        out.append([(xs * w).sum() / w.sum(), (ys * w).sum() / w.sum()])
    return np.array(out).reshape(-1, 2)


def nearest_blob_error(image: np.ndarray, uv: np.ndarray) -> np.ndarray:
    """(n,) distance from each predicted (u, v) to the nearest blob centroid found in `image`."""
    found = blob_centroids(image)
    return np.linalg.norm(uv[:, None, :] - found[None, :, :], axis=-1).min(axis=1)
