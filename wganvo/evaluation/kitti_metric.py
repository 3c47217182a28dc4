"""The KITTI odometry metric, exactly as the devkit computes it, vectorised.

Devkit algorithm (evaluate_odometry.cpp), reproduced step by step:
- path distances along the ground truth: dist[0] = 0, dist[i] = dist[i-1] + |p_i - p_(i-1)|;
- segments start every 10 frames (`STEP`) and have lengths 100, 200, ..., 800 m (`LENGTHS`); the last
  frame of a segment is the first frame whose distance exceeds dist[first] + length (segments that
  run past the end are skipped);
- the error of a segment is E = inv(inv(Test_f) Test_l) (inv(Tgt_f) Tgt_l), t_err = |E.t| / length,
  r_err = angle(E.R) / length with angle = acos(clip((trace(R) - 1) / 2, -1, 1));
- a sequence's score is the mean over its segments; several sequences pool all their segments
  together (a mean over segments, not a mean of per-sequence means).
Scores are reported as t_rel in % and r_rel in deg/100m.

Estimates may skip frames (the 13-number pose form). Then, as the common Python port
(kitti-odom-eval) does and as its published numbers assume: both trajectories are re-anchored at
the first estimated frame, alignment uses the estimated frames, and a segment counts only where both
its ends were estimated. (The port re-anchors only the ground-truth frames that were estimated;
re-anchoring all of them, as here, is a rigid motion and leaves every distance unchanged.)

Also computed: absolute trajectory error (RMSE of positions after alignment, m) and relative pose
error (per consecutive estimated pair, mean translation m and rotation deg).
"""

from __future__ import annotations

from collections.abc import Iterable, Sequence
from dataclasses import dataclass

import numpy as np

from wganvo.errors import DataError
from wganvo.evaluation.alignment import ALIGNMENTS, align_trajectory
from wganvo.geometry.se3 import rotation_angle

LENGTHS: tuple[float, ...] = (100.0, 200.0, 300.0, 400.0, 500.0, 600.0, 700.0, 800.0)  # metres (devkit)
STEP = 10  # frames between segment starts (devkit)
FRAME_RATE = 10.0  # Hz, used only for the segment speed (devkit: speed = len / (0.1 * num_frames))


@dataclass(frozen=True)
class SegmentErrors:
    """One entry per scored segment, in the devkit's order (by first frame, then length)."""

    first: np.ndarray  # (S,) int64 first frame
    last: np.ndarray  # (S,) int64 last frame
    length: np.ndarray  # (S,) float64 metres
    t_err: np.ndarray  # (S,) float64 translation error / length (a fraction)
    r_err: np.ndarray  # (S,) float64 rotation error / length, rad/m

    def __len__(self) -> int:
        return len(self.first)

    @property
    def speed(self) -> np.ndarray:
        """(S,) m/s, as the devkit defines it."""
        return self.length / ((self.last - self.first + 1) / FRAME_RATE)

    @staticmethod
    def concatenate(parts: Iterable[SegmentErrors]) -> SegmentErrors:
        parts = list(parts)
        if not parts:
            return SegmentErrors(*(np.zeros(0, dt) for dt in (np.int64, np.int64, float, float, float)))
        return SegmentErrors(
            first=np.concatenate([p.first for p in parts]),
            last=np.concatenate([p.last for p in parts]),
            length=np.concatenate([p.length for p in parts]),
            t_err=np.concatenate([p.t_err for p in parts]),
            r_err=np.concatenate([p.r_err for p in parts]),
        )

    def t_rel(self) -> float:
        """Mean translation error in % (nan without segments)."""
        return float(self.t_err.mean() * 100) if len(self) else float("nan")

    def r_rel(self) -> float:
        """Mean rotation error in deg/100m (nan without segments)."""
        return float(np.degrees(self.r_err.mean()) * 100) if len(self) else float("nan")

    def by_length(self) -> dict[float, tuple[float, float, int]]:
        """{length: (t_rel %, r_rel deg/100m, segments)} for each segment length present."""
        out = {}
        for length in LENGTHS:
            sel = self.length == length
            if sel.any():
                out[length] = (
                    float(self.t_err[sel].mean() * 100),
                    float(np.degrees(self.r_err[sel].mean()) * 100),
                    int(sel.sum()),
                )
        return out


@dataclass(frozen=True)
class TrajectoryScore:
    """The KITTI metric of one sequence, and the trajectories it was computed on."""

    t_rel: float  # % (mean over segments)
    r_rel: float  # deg/100m
    ate: float  # m, RMSE of positions
    rpe_t: float  # m, mean per consecutive pair
    rpe_r: float  # deg, mean per consecutive pair
    segments: int
    errors: SegmentErrors
    frames: np.ndarray  # (M,) estimated frame indices
    est_aligned: np.ndarray  # (M, 4, 4) the estimate, re-anchored and aligned
    gt_anchored: np.ndarray  # (N, 4, 4) ground truth re-anchored at the first estimated frame

    def summary(self) -> dict[str, float | int]:
        return {
            "t_rel": self.t_rel,
            "r_rel": self.r_rel,
            "ate": self.ate,
            "rpe_t": self.rpe_t,
            "rpe_r": self.rpe_r,
            "segments": self.segments,
        }


def trajectory_distances(poses: np.ndarray) -> np.ndarray:
    """Cumulative path length (N,) of (N, 4, 4) poses, accumulated in order as the devkit does."""
    p = np.asarray(poses)[:, :3, 3]
    step = np.sqrt(((p[1:] - p[:-1]) ** 2).sum(-1))
    return np.concatenate([[0.0], np.cumsum(step)])


def _segment_ends(dist: np.ndarray, lengths: Sequence[float], step: int) -> tuple[np.ndarray, ...]:
    """All (first, last, length) candidates in the devkit's order; last = -1 where too short."""
    n = len(dist)
    firsts = np.arange(0, n, step)
    lengths_arr = np.asarray(lengths, dtype=np.float64)
    first = np.repeat(firsts, len(lengths_arr))  # (F * L,) devkit order: first frame, then length
    length = np.tile(lengths_arr, len(firsts))
    # First index whose distance exceeds dist[first] + length (dist is non-decreasing).
    last = np.searchsorted(dist, dist[first] + length, side="right")
    last = np.where(last < n, last, -1)
    return first, last, length


def segment_errors(
    gt: np.ndarray,
    est: np.ndarray,
    estimated: np.ndarray | None = None,
    lengths: Sequence[float] = LENGTHS,
    step: int = STEP,
) -> SegmentErrors:
    """Devkit segment errors, vectorised: (N, 4, 4) gt and est over the same frames -> SegmentErrors.

    `estimated` (N,) bool marks the frames the estimate has (all by default); a segment counts only
    where both its ends were estimated. Poses of frames not estimated are ignored.
    """
    gt = np.asarray(gt, dtype=np.float64)
    est = np.asarray(est, dtype=np.float64)
    if estimated is None:
        estimated = np.ones(len(gt), dtype=bool)
    first, last, length = _segment_ends(trajectory_distances(gt), lengths, step)
    keep = (last >= 0) & estimated[first] & estimated[np.maximum(last, 0)]
    first, last, length = first[keep], last[keep], length[keep]
    # General 4x4 inverses, as the devkit and the port use: estimated rotations are often slightly
    # non-orthonormal, and at small angles the trace-based angle is sensitive to the difference
    # between inv(R) and R^T.
    inv = np.linalg.inv
    delta_gt = inv(gt[first]) @ gt[last]
    delta_est = inv(est[first]) @ est[last]
    E = inv(delta_est) @ delta_gt
    return SegmentErrors(
        first=first.astype(np.int64),
        last=last.astype(np.int64),
        length=length,
        t_err=np.linalg.norm(E[:, :3, 3], axis=-1) / length,
        r_err=rotation_angle(E) / length,
    )


def segment_errors_naive(
    gt: np.ndarray,
    est: np.ndarray,
    estimated: np.ndarray | None = None,
    lengths: Sequence[float] = LENGTHS,
    step: int = STEP,
) -> SegmentErrors:
    """Reference: the devkit's per-segment loop, line by line. Slow; kept for tests and the benchmark."""
    n = len(gt)
    if estimated is None:
        estimated = np.ones(n, dtype=bool)
    dist = [0.0]
    for i in range(1, n):
        d = gt[i, :3, 3] - gt[i - 1, :3, 3]
        dist.append(dist[-1] + float(np.sqrt(d[0] ** 2 + d[1] ** 2 + d[2] ** 2)))
    rows = []
    for first in range(0, n, step):
        for length in lengths:
            last = -1
            for i in range(first, n):
                if dist[i] > dist[first] + length:
                    last = i
                    break
            if last == -1 or not estimated[first] or not estimated[last]:
                continue
            delta_gt = np.linalg.inv(gt[first]) @ gt[last]
            delta_est = np.linalg.inv(est[first]) @ est[last]
            E = np.linalg.inv(delta_est) @ delta_gt
            a = 0.5 * (E[0, 0] + E[1, 1] + E[2, 2] - 1.0)
            r = float(np.arccos(max(min(a, 1.0), -1.0)))
            t = float(np.linalg.norm(E[:3, 3]))
            rows.append((first, last, length, t / length, r / length))
    if not rows:
        return SegmentErrors.concatenate([])
    cols = list(zip(*rows, strict=True))
    return SegmentErrors(
        first=np.asarray(cols[0], dtype=np.int64),
        last=np.asarray(cols[1], dtype=np.int64),
        length=np.asarray(cols[2], dtype=np.float64),
        t_err=np.asarray(cols[3], dtype=np.float64),
        r_err=np.asarray(cols[4], dtype=np.float64),
    )


def score_trajectory(
    gt: np.ndarray,
    est: np.ndarray,
    est_frames: np.ndarray | None = None,
    align: str = "none",
    name: str = "estimate",
) -> TrajectoryScore:
    """Score (M, 4, 4) estimated poses against (N, 4, 4) ground truth.

    `est_frames` (M,) are the frame indices of the estimate (strictly increasing, < N); by default
    0..M-1. `align` is one of none, se3, sim3, scale, frame_scale (see alignment.py). `name` is used in errors.
    """
    if align not in ALIGNMENTS:
        raise ValueError(f"align must be one of {', '.join(ALIGNMENTS)}, got {align!r}")
    gt = np.asarray(gt, dtype=np.float64)
    est = np.asarray(est, dtype=np.float64)
    n = len(gt)
    if est_frames is None and len(est) != n:
        raise DataError(
            f"{name}: {len(est)} poses for {n} ground-truth frames; a trajectory of another length must say which "
            "frames it holds (13 numbers a line: the frame index, then the pose), as the KITTI devkit requires"
        )
    frames = np.arange(len(est)) if est_frames is None else np.asarray(est_frames, dtype=np.int64)
    if len(frames) != len(est):
        raise ValueError(f"{len(frames)} frame indices for {len(est)} poses")
    if len(frames) == 0:
        raise DataError(f"{name}: no poses")
    if frames[-1] >= n:
        raise DataError(f"{name}: has frame {int(frames[-1])} but the ground truth has only {n} frames (0..{n - 1})")
    if np.any(np.diff(frames) <= 0) or frames[0] < 0:
        raise DataError(f"{name}: frame indices must be increasing and >= 0")

    # Re-anchor both at the first estimated frame.
    f0 = int(frames[0])
    gt_a = np.linalg.inv(gt[f0]) @ gt
    est_a = np.linalg.inv(est[0]) @ est
    est_al = align_trajectory(est_a, gt_a[frames], align)

    est_full = np.broadcast_to(np.eye(4), gt.shape).copy()
    est_full[frames] = est_al
    estimated = np.zeros(n, dtype=bool)
    estimated[frames] = True
    errs = segment_errors(gt_a, est_full, estimated)

    ate = float(np.sqrt(np.mean(np.sum((gt_a[frames, :3, 3] - est_al[:, :3, 3]) ** 2, axis=-1))))
    consecutive = np.flatnonzero(np.diff(frames) == 1)
    if consecutive.size:
        i, j = frames[consecutive], frames[consecutive + 1]
        inv = np.linalg.inv
        gt_rel = inv(gt_a[i]) @ gt_a[j]
        est_rel = inv(est_al[consecutive]) @ est_al[consecutive + 1]
        rel_err = inv(gt_rel) @ est_rel
        rpe_t = float(np.linalg.norm(rel_err[:, :3, 3], axis=-1).mean())
        rpe_r = float(np.degrees(rotation_angle(rel_err)).mean())
    else:
        rpe_t = rpe_r = float("nan")
    return TrajectoryScore(
        t_rel=errs.t_rel(),
        r_rel=errs.r_rel(),
        ate=ate,
        rpe_t=rpe_t,
        rpe_r=rpe_r,
        segments=len(errs),
        errors=errs,
        frames=frames,
        est_aligned=est_al,
        gt_anchored=gt_a,
    )


def pool_scores(scores: Iterable[TrajectoryScore]) -> dict[str, float | int]:
    """Pooled KITTI score of several sequences: the mean over all their segments together."""
    errs = SegmentErrors.concatenate(s.errors for s in scores)
    return {"t_rel": errs.t_rel(), "r_rel": errs.r_rel(), "segments": len(errs)}
