"""SE(3) poses as (..., 4, 4) numpy arrays.

Conventions (pinned by tests/geometry/test_se3.py):
- `T_a_b` maps points from frame b to frame a: `p_a = T_a_b @ p_b`.
- KITTI pose files hold `T_w_ci` (camera i to world) as 12 numbers, the 3x4 matrix row-major.
- The relative motion of a pair (i, j) is `T_i_j = inv(T_w_i) @ T_w_j`, and trajectories
  accumulate as `T_w_j = T_w_i @ T_i_j`, starting at the identity.

Functions are pure, batched over leading dimensions, and keep the input dtype.
"""

from __future__ import annotations

import numpy as np


def make_pose(R: np.ndarray, t: np.ndarray) -> np.ndarray:
    """(..., 3, 3), (..., 3) -> (..., 4, 4)."""
    R = np.asarray(R)
    t = np.asarray(t)
    dtype = np.result_type(R, t, np.float32)
    shape = np.broadcast_shapes(R.shape[:-2], t.shape[:-1])
    T = np.zeros(shape + (4, 4), dtype=dtype)
    T[..., :3, :3] = R
    T[..., :3, 3] = t
    T[..., 3, 3] = 1
    return T


def compose(T_a_b: np.ndarray, T_b_c: np.ndarray) -> np.ndarray:
    """T_a_c = T_a_b @ T_b_c; (..., 4, 4) x (..., 4, 4) -> (..., 4, 4)."""
    return np.matmul(T_a_b, T_b_c)


def inverse(T: np.ndarray) -> np.ndarray:
    """Closed-form inverse of rigid transforms: (..., 4, 4) -> (..., 4, 4)."""
    T = np.asarray(T)
    R = T[..., :3, :3]
    t = T[..., :3, 3]
    Rt = np.swapaxes(R, -1, -2)
    out = np.zeros_like(T)
    out[..., :3, :3] = Rt
    out[..., :3, 3] = -np.einsum("...ij,...j->...i", Rt, t)
    out[..., 3, 3] = 1
    return out


def relative_poses(T_w: np.ndarray, stride: int = 1) -> np.ndarray:
    """T_i_(i+stride) = inv(T_w_i) @ T_w_(i+stride): (N, 4, 4) -> (N - stride, 4, 4)."""
    T_w = np.asarray(T_w)
    if stride < 1:
        raise ValueError(f"stride must be >= 1, got {stride}")
    return compose(inverse(T_w[:-stride]), T_w[stride:])


def accumulate(T_rel: np.ndarray) -> np.ndarray:
    """The inverse of `relative_poses`: (N, 4, 4) relative motions -> (N + 1, 4, 4) poses, the first I.

    T_w_0 = I and T_w_(i+1) = T_w_i @ T_i_(i+1).
    """
    T_rel = np.asarray(T_rel)
    out = np.empty((T_rel.shape[0] + 1, 4, 4), dtype=np.result_type(T_rel, np.float32))
    out[0] = np.eye(4)
    for i in range(T_rel.shape[0]):
        out[i + 1] = out[i] @ T_rel[i]
    return out


def transform_points(T: np.ndarray, points: np.ndarray) -> np.ndarray:
    """Apply T_a_b to points in frame b: (..., 4, 4), (..., N, 3) -> (..., N, 3) in frame a."""
    T = np.asarray(T)
    points = np.asarray(points)
    return np.einsum("...ij,...nj->...ni", T[..., :3, :3], points) + T[..., None, :3, 3]


def rotation_angle(R: np.ndarray) -> np.ndarray:
    """Rotation angle in radians, as the KITTI devkit computes it: acos(clip((trace - 1) / 2)).

    Accepts (..., 3, 3) or (..., 4, 4).
    """
    R = np.asarray(R)
    d = 0.5 * (R[..., 0, 0] + R[..., 1, 1] + R[..., 2, 2] - 1.0)
    return np.arccos(np.clip(d, -1.0, 1.0))


def from_kitti_rows(rows: np.ndarray) -> np.ndarray:
    """KITTI 12-number rows (row-major 3x4) -> (..., 4, 4) poses."""
    rows = np.asarray(rows)
    if rows.shape[-1] != 12:
        raise ValueError(f"KITTI pose rows have 12 numbers, got shape {rows.shape}")
    T = np.zeros(rows.shape[:-1] + (4, 4), dtype=np.result_type(rows, np.float32))
    T[..., :3, :] = rows.reshape(rows.shape[:-1] + (3, 4))
    T[..., 3, 3] = 1
    return T


def to_kitti_rows(T: np.ndarray) -> np.ndarray:
    """(..., 4, 4) poses -> KITTI 12-number rows (row-major 3x4)."""
    T = np.asarray(T)
    return T[..., :3, :].reshape(T.shape[:-2] + (12,))


def orthonormality_error(R: np.ndarray) -> np.ndarray:
    """max |R^T R - I| per matrix: (..., 3, 3) -> (...)."""
    R = np.asarray(R, dtype=np.float64)
    err = np.swapaxes(R, -1, -2) @ R - np.eye(3)
    return np.abs(err).max(axis=(-1, -2))
