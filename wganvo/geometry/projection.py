"""Pinhole projection, how intrinsics follow image operations, and what a rectified pair allows.

Pixel coordinates are continuous with integer values at pixel centres (OpenCV's convention):
pixel (0, 0) covers [-0.5, 0.5]^2. Hence
- a crop whose top-left pixel is (x0, y0) shifts the principal point: c -> c - (x0, y0);
- a resize by factors (sx, sy) (OpenCV `resize`, which maps pixel centres) scales f and maps
  c -> (c + 0.5) s - 0.5;
- a left-right flip of a W-pixel-wide image maps c_x -> (W - 1) - c_x (geometry/mirror.py).

In a rectified stereo pair a point's two images lie on the same row and the left one further
right (positive disparity): `band_candidates` lists the keypoint pairs that allows, for
triangulation and the classical stereo baseline alike.
"""

from __future__ import annotations

import numpy as np


def project(K: np.ndarray, points: np.ndarray) -> np.ndarray:
    """pi(K X) (paper, eq. 8-9): (..., 3, 3), (..., N, 3) camera points -> (..., N, 2) pixels."""
    K = np.asarray(K)
    points = np.asarray(points)
    uvw = np.einsum("...ij,...nj->...ni", K, points)
    return uvw[..., :2] / uvw[..., 2:3]


def crop_intrinsics(K: np.ndarray, x0: float, y0: float) -> np.ndarray:
    """K of the crop whose top-left pixel is (x0, y0) of the original image."""
    K = np.array(K, dtype=np.float64, copy=True)
    K[..., 0, 2] -= x0
    K[..., 1, 2] -= y0
    return K


def scale_intrinsics(K: np.ndarray, sx: float, sy: float) -> np.ndarray:
    """K of the image resized by (sx, sy) = (new width / old width, new height / old height)."""
    K = np.array(K, dtype=np.float64, copy=True)
    K[..., 0, 0] *= sx
    K[..., 0, 1] *= sx
    K[..., 1, 1] *= sy
    K[..., 0, 2] = (K[..., 0, 2] + 0.5) * sx - 0.5
    K[..., 1, 2] = (K[..., 1, 2] + 0.5) * sy - 0.5
    return K


def band_candidates(uv_l: np.ndarray, uv_r: np.ndarray, max_dy: float) -> tuple[np.ndarray, np.ndarray]:
    """Every (left, right) index pair a rectified pair allows: |v_l - v_r| <= max_dy and a positive
    disparity u_l - u_r. Found through the right keypoints sorted by row, so the cost is the number
    of keypoints in each left keypoint's row band, not n x m; pairs sorted by left index."""
    order = np.argsort(uv_r[:, 1], kind="stable")
    v_r = uv_r[order, 1]
    lo = np.searchsorted(v_r, uv_l[:, 1] - max_dy, side="left")
    hi = np.searchsorted(v_r, uv_l[:, 1] + max_dy, side="right")
    counts = hi - lo
    li = np.repeat(np.arange(len(uv_l)), counts)
    ri = order[np.arange(counts.sum()) - np.repeat(np.cumsum(counts) - counts - lo, counts)]
    keep = uv_l[li, 0] - uv_r[ri, 0] > 0
    return li[keep], ri[keep]
