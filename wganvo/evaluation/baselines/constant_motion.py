"""Constant motion: the training set's mean relative motion, applied at every frame.

The baseline a learned method must beat by a wide margin: it knows the typical speed and nothing
about the images. "Mean" of the relative motions T_i_(i+1) = [R_k | t_k] of every training pair
(the fold's training sequences and, by default, their mirrors):
- translation: the arithmetic mean of t_k (metres per frame);
- rotation: the chordal L2 mean, the rotation nearest (Frobenius) to the arithmetic mean of the
  R_k, found by projecting that mean onto SO(3) with an SVD. It equals the eigenvector of largest
  eigenvalue of sum_k q_k q_k^T (the quaternion mean), and is insensitive to the sign of q.
With mirrored sequences in the training set, left and right turns cancel, so the mean rotation is
close to the identity and the trajectory a straight line at the mean speed.
"""

from __future__ import annotations

from collections.abc import Iterable

import numpy as np

from wganvo.errors import DataError
from wganvo.geometry.se3 import accumulate, make_pose, relative_poses


def project_to_so3(M: np.ndarray) -> np.ndarray:
    """The rotation nearest to a 3x3 matrix in the Frobenius norm: (3, 3) -> (3, 3), det +1."""
    u, _, vt = np.linalg.svd(M)
    d = np.sign(np.linalg.det(u @ vt))
    return u @ np.diag([1.0, 1.0, d]) @ vt


def mean_relative_motion(trajectories: Iterable[np.ndarray]) -> np.ndarray:
    """Mean relative motion (4, 4) of every consecutive pair of (N_s, 4, 4) T_w_c trajectories."""
    rel = [relative_poses(np.asarray(T, dtype=np.float64)) for T in trajectories if len(T) >= 2]
    if not rel:
        raise DataError("constant motion: no training trajectory with two or more poses")
    motions = np.concatenate(rel)  # (K, 4, 4)
    t = motions[:, :3, 3].mean(axis=0)
    R = project_to_so3(motions[:, :3, :3].mean(axis=0))
    return make_pose(R, t)


def constant_motion_trajectory(motion: np.ndarray, n_frames: int) -> np.ndarray:
    """(n_frames, 4, 4) poses: the identity, then `motion` (4, 4) applied at every frame."""
    if n_frames < 1:
        raise ValueError(f"n_frames must be >= 1, got {n_frames}")
    return accumulate(np.broadcast_to(np.asarray(motion, np.float64), (n_frames - 1, 4, 4)))
