"""Pinhole projection and how intrinsics follow image operations.

Pixel coordinates are continuous with integer values at pixel centres (OpenCV's convention):
pixel (0, 0) covers [-0.5, 0.5]^2. Hence
- a crop whose top-left pixel is (x0, y0) shifts the principal point: c -> c - (x0, y0);
- a resize by factors (sx, sy) (OpenCV `resize`, which maps pixel centres) scales f and maps
  c -> (c + 0.5) s - 0.5;
- a left-right flip of a W-pixel-wide image maps c_x -> (W - 1) - c_x (geometry/mirror.py).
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
