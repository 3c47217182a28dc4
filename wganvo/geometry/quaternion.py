"""Unit quaternions q = (w, x, y, z), w first, canonicalised to w >= 0.

q and -q are the same rotation; every quaternion this module returns has w >= 0 (for w == 0 the
first non-zero of x, y, z is made positive), so labels are unique. SciPy and roma are x-y-z-w:
convert at that boundary explicitly.

Pose labels are `[t (3), q (4)]` of a relative motion T_i_j (see se3.py).
"""

from __future__ import annotations

import numpy as np

from wganvo.geometry.se3 import make_pose


def canonical_quaternion(q: np.ndarray) -> np.ndarray:
    """Flip the sign of q where needed so that w >= 0 (ties broken by x, y, z): (..., 4) -> (..., 4)."""
    q = np.asarray(q)
    sign = np.ones(q.shape[:-1], dtype=q.dtype)
    decided = np.zeros(q.shape[:-1], dtype=bool)
    for k in range(4):
        c = q[..., k]
        sign = np.where(~decided & (c < 0), -1, sign)
        decided |= c != 0
    return q * sign[..., None]


def matrix_to_quaternion(R: np.ndarray) -> np.ndarray:
    """Rotation matrices to unit quaternions (w, x, y, z), w >= 0: (..., 3, 3) -> (..., 4).

    Shepperd's method: pick the largest of 4w^2, 4x^2, 4y^2, 4z^2 to divide by, so the result is
    accurate for every rotation (no loss of precision near 180 degrees).
    """
    R = np.asarray(R)
    dtype = np.result_type(R, np.float32)
    R = R[..., :3, :3].astype(dtype, copy=False)
    m00, m01, m02 = R[..., 0, 0], R[..., 0, 1], R[..., 0, 2]
    m10, m11, m12 = R[..., 1, 0], R[..., 1, 1], R[..., 1, 2]
    m20, m21, m22 = R[..., 2, 0], R[..., 2, 1], R[..., 2, 2]
    # Four candidate (unnormalised) quaternions, each exact when its leading component is largest.
    cands = np.stack(
        [
            np.stack([1 + m00 + m11 + m22, m21 - m12, m02 - m20, m10 - m01], -1),
            np.stack([m21 - m12, 1 + m00 - m11 - m22, m01 + m10, m02 + m20], -1),
            np.stack([m02 - m20, m01 + m10, 1 - m00 + m11 - m22, m12 + m21], -1),
            np.stack([m10 - m01, m02 + m20, m12 + m21, 1 - m00 - m11 + m22], -1),
        ],
        -2,
    )  # (..., 4 candidates, 4)
    diag = np.stack([1 + m00 + m11 + m22, 1 + m00 - m11 - m22, 1 - m00 + m11 - m22, 1 - m00 - m11 + m22], -1)
    best = np.argmax(diag, axis=-1)
    q = np.take_along_axis(cands, best[..., None, None], axis=-2)[..., 0, :]
    q = q / np.linalg.norm(q, axis=-1, keepdims=True)
    return canonical_quaternion(q).astype(dtype, copy=False)


def quaternion_to_matrix(q: np.ndarray) -> np.ndarray:
    """Quaternions (w, x, y, z), normalised first, to rotation matrices: (..., 4) -> (..., 3, 3)."""
    q = np.asarray(q)
    q = q / np.linalg.norm(q, axis=-1, keepdims=True)
    w, x, y, z = q[..., 0], q[..., 1], q[..., 2], q[..., 3]
    R = np.stack(
        [
            1 - 2 * (y * y + z * z),
            2 * (x * y - w * z),
            2 * (x * z + w * y),
            2 * (x * y + w * z),
            1 - 2 * (x * x + z * z),
            2 * (y * z - w * x),
            2 * (x * z - w * y),
            2 * (y * z + w * x),
            1 - 2 * (x * x + y * y),
        ],
        -1,
    )
    return R.reshape(q.shape[:-1] + (3, 3))


def pose_to_label(T: np.ndarray) -> np.ndarray:
    """(..., 4, 4) relative motion -> (..., 7) label [t (3), q (4) w-first, w >= 0]."""
    T = np.asarray(T)
    return np.concatenate([T[..., :3, 3], matrix_to_quaternion(T[..., :3, :3])], axis=-1)


def label_to_pose(label: np.ndarray) -> np.ndarray:
    """(..., 7) label [t, q] -> (..., 4, 4); q is normalised first."""
    label = np.asarray(label)
    return make_pose(quaternion_to_matrix(label[..., 3:7]), label[..., :3])
