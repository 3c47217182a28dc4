"""Aligning an estimated trajectory to ground truth before scoring.

- `none`:  as estimated.
- `se3`:   rigid Umeyama alignment of positions (rotation + translation).
- `sim3`:  Umeyama with scale (7 DoF), as the paper aligns monocular ORB-SLAM2.
- `scale`: scale only, the least-squares factor s = <p_gt, p_est> / <p_est, p_est>.
- `frame_scale`: every frame's relative translation rescaled to the ground truth's length, as
  published sim-to-real methods (TartanVO) score monocular VO: t_i_j -> t_i_j |t_gt_i_j| / |t_i_j|,
  then integrated again from the first pose. Directions and rotations stay as estimated, so only
  the metric scale, frame by frame, is forgiven (a translation estimated as zero has no direction
  and stays zero).

The transform found on positions is applied to whole poses: p -> s R p + t for positions, and
R_est -> R R_est for orientations (for `scale`, positions only). This is what the common Python
port of the KITTI devkit (kitti-odom-eval) does, and what published numbers assume.
"""

from __future__ import annotations

from typing import Literal

import numpy as np

from wganvo.geometry.se3 import compose, relative_poses

Alignment = Literal["none", "se3", "sim3", "scale", "frame_scale"]
ALIGNMENTS: tuple[str, ...] = ("none", "se3", "sim3", "scale", "frame_scale")


def umeyama(x: np.ndarray, y: np.ndarray, with_scale: bool) -> tuple[np.ndarray, np.ndarray, float]:
    """Least-squares (R, t, s) with y ~ s R x + t (Umeyama 1991): (N, 3), (N, 3) -> (3, 3), (3,), float."""
    x = np.asarray(x, dtype=np.float64)
    y = np.asarray(y, dtype=np.float64)
    n = x.shape[0]
    if n < 3 and with_scale:
        raise ValueError(f"Sim(3) alignment needs at least 3 positions, got {n}")
    mean_x, mean_y = x.mean(0), y.mean(0)
    xc, yc = x - mean_x, y - mean_y
    sigma_x = (xc**2).sum() / n
    if sigma_x <= 1e-24:
        # An estimate that never moves has no shape to align: translate it onto the mean only.
        return np.eye(3), mean_y - mean_x, 1.0
    cov = yc.T @ xc / n
    u, d, vt = np.linalg.svd(cov)
    s = np.eye(3)
    if np.linalg.det(u) * np.linalg.det(vt) < 0:
        s[2, 2] = -1
    R = u @ s @ vt
    c = float(np.trace(np.diag(d) @ s) / sigma_x) if with_scale else 1.0
    t = mean_y - c * R @ mean_x
    return R, t, c


def scale_factor(p_est: np.ndarray, p_gt: np.ndarray) -> float:
    """s minimising sum |p_gt - s p_est|^2: (N, 3), (N, 3) -> float."""
    p_est = np.asarray(p_est, dtype=np.float64)
    p_gt = np.asarray(p_gt, dtype=np.float64)
    denom = float((p_est**2).sum())
    return float((p_gt * p_est).sum() / denom) if denom > 0 else 1.0


def rescale_frames(est: np.ndarray, gt: np.ndarray) -> np.ndarray:
    """`frame_scale`: (M, 4, 4) estimated poses with every consecutive relative translation rescaled
    to the length of (M, 4, 4) ground truth's, integrated again from est[0]; returns a new array."""
    rel_est, rel_gt = relative_poses(est), relative_poses(np.asarray(gt, dtype=np.float64))
    norm_est = np.linalg.norm(rel_est[:, :3, 3], axis=-1)
    norm_gt = np.linalg.norm(rel_gt[:, :3, 3], axis=-1)
    moved = norm_est > 1e-12
    factor = np.divide(norm_gt, norm_est, out=np.zeros_like(norm_est), where=moved)  # gt / estimated
    rel = rel_est.copy()
    rel[:, :3, 3] *= factor[:, None]
    out = np.empty_like(est)
    out[0] = est[0]
    for i, T in enumerate(rel):
        out[i + 1] = compose(out[i], T)
    return out


def align_trajectory(est: np.ndarray, gt: np.ndarray, method: str) -> np.ndarray:
    """Align (M, 4, 4) estimated poses to (M, 4, 4) ground truth of the same frames; returns a copy."""
    if method not in ALIGNMENTS:
        raise ValueError(f"alignment must be one of {', '.join(ALIGNMENTS)}, got {method!r}")
    est = np.array(est, dtype=np.float64, copy=True)
    if method == "none":
        return est
    if method == "frame_scale":
        return rescale_frames(est, gt)
    p_est, p_gt = est[:, :3, 3], np.asarray(gt)[:, :3, 3]
    if method == "scale":
        est[:, :3, 3] *= scale_factor(p_est, p_gt)
        return est
    R, t, s = umeyama(p_est, p_gt, with_scale=method == "sim3")
    est[:, :3, 3] = p_est @ (s * R).T + t
    est[:, :3, :3] = R @ est[:, :3, :3]
    return est
