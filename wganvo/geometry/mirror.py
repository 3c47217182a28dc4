"""Mirroring about the camera's vertical plane (left-right image flip).

Flipping every image left-right is seeing the world through M = diag(-1, 1, 1): a point (x, y, z)
in camera coordinates appears at (-x, y, z). A pose T (absolute T_w_c or relative T_i_j) becomes
M T M, that is R* = M R M and t* = M t: t_x changes sign. Relative poses of a mirrored trajectory
are the mirrored relative poses, since inv(M A M) (M B M) = M inv(A) B M.

The paper (eq. 4-6) and its original code mirror R but keep t unchanged. That does not describe
the flipped images (a car turning left while drifting right); it is offered only behind
`paper_translation=True`.

Intrinsics follow the flip: pixel u maps to (W - 1) - u, so c_x -> (W - 1) - c_x.
"""

from __future__ import annotations

import numpy as np

from wganvo.geometry.se3 import accumulate, relative_poses

M = np.diag([-1.0, 1.0, 1.0])
_M4 = np.diag([-1.0, 1.0, 1.0, 1.0])


def mirror_pose(T: np.ndarray, paper_translation: bool = False) -> np.ndarray:
    """M T M (R* = M R M, t* = M t): (..., 4, 4) -> (..., 4, 4).

    With `paper_translation`, t is kept unchanged (the paper's eq. 5; inconsistent with the images).
    """
    T = np.asarray(T)
    M4 = _M4.astype(np.result_type(T, np.float32))
    out = M4 @ T @ M4
    if paper_translation:
        out[..., :3, 3] = T[..., :3, 3]
    return out


def mirror_trajectory(T_w: np.ndarray, paper_translation: bool = False) -> np.ndarray:
    """Absolute poses (N, 4, 4) of the mirrored sequence.

    Consistent mirroring is M T_w_c M frame by frame. The paper's version is defined on relative
    motions, so there the relative poses are mirrored its way and accumulated from M T_w_0 M.
    """
    T_w = np.asarray(T_w)
    if not paper_translation:
        return mirror_pose(T_w)
    rel = mirror_pose(relative_poses(T_w), paper_translation=True)
    out = accumulate(rel)
    return mirror_pose(T_w[0]) @ out


def mirror_points(points: np.ndarray) -> np.ndarray:
    """Points in camera coordinates seen in the flipped image: (..., 3) -> (..., 3), x -> -x."""
    points = np.asarray(points)
    out = points.copy()
    out[..., 0] = -out[..., 0]
    return out


def mirror_intrinsics(K: np.ndarray, width: int) -> np.ndarray:
    """K of the left-right flipped image of `width` pixels: c_x -> (W - 1) - c_x. (..., 3, 3)."""
    K = np.array(K, copy=True)
    K[..., 0, 2] = (width - 1) - K[..., 0, 2]
    return K
