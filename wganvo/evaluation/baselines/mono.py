"""Classical monocular feature VO (OpenCV): SIFT, essential matrix with RANSAC, recoverPose.

Per consecutive pair (i, i+1) of the left camera:
1. SIFT matches with the ratio test (`MonoOptions.policy`, data/features.py);
2. if the median image motion is below `min_parallax` px the camera is taken to stand still
   (an essential matrix of a zero baseline is meaningless) and the motion is the identity;
3. `cv2.findEssentialMat` (RANSAC, then a least-median refit on its inliers) and
   `cv2.recoverPose` (cheirality) give R and a unit-length t with x_(i+1) = R x_i + t, i.e.
   T_(i+1)_i; the motion we keep is its inverse T_i_(i+1);
4. relative scale: the inlier points are triangulated in frame i's coordinates; points of frame i
   that were also triangulated from the previous pair (i-1, i), already at the running scale, give
   the step's length as the median ratio of their two depths. The first step has length 1.

So the trajectory has one unknown global scale (and drifts in scale), as any monocular method:
score it after Sim(3) alignment, as the paper scores monocular ORB-SLAM2. A pair that cannot be
estimated (too few matches or inliers, a degenerate essential matrix) keeps the previous motion
and is counted as a failure; a step whose scale cannot be propagated keeps the previous length.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import cv2
import numpy as np

from wganvo.data.features import Features, MatchPolicy, match_ratio
from wganvo.geometry.se3 import inverse, make_pose


@dataclass(frozen=True)
class MonoOptions:
    ratio: float = 0.8  # Lowe's ratio test
    ransac_threshold: float = 1.0  # px, essential-matrix RANSAC
    min_matches: int = 20  # fewer matches: a failure frame
    min_inliers: int = 15  # fewer recoverPose inliers: a failure frame
    min_parallax: float = 0.5  # px, median motion below which the camera stands still
    min_common: int = 8  # points shared with the previous pair needed to propagate the scale

    @property
    def policy(self) -> MatchPolicy:
        """The baselines' matching rules (the package docstring says why)."""
        return baseline_policy(self.ratio)


def baseline_policy(ratio: float) -> MatchPolicy:
    """Ratio test, lone candidates accepted, one source per target: the classical VOs' matching."""
    return MatchPolicy(ratio=ratio, lone=True, one_to_one="unique")


@dataclass(frozen=True)
class VOResult:
    """Relative motions of every consecutive pair and what went wrong where."""

    motions: np.ndarray  # (N - 1, 4, 4) T_i_(i+1)
    failures: np.ndarray  # (N - 1,) bool: motion not estimated (previous motion kept)
    stationary: np.ndarray  # (N - 1,) bool: taken as standing still (identity)
    scale_kept: np.ndarray  # (N - 1,) bool: step length not propagated (previous length kept)

    def counts(self) -> dict[str, int]:
        return {
            "pairs": int(len(self.motions)),
            "failures": int(self.failures.sum()),
            "stationary": int(self.stationary.sum()),
            "scale_kept": int(self.scale_kept.sum()),
        }


def _triangulate_depths(K: np.ndarray, R: np.ndarray, t: np.ndarray, p1: np.ndarray, p2: np.ndarray) -> np.ndarray:
    """Depths in camera 1 of points seen at p1 (n, 2) in camera 1 and p2 in camera 2, x2 = R x1 + t.

    Returns (n,) float64, nan where the point is behind either camera or at infinity.
    """
    P1 = K @ np.hstack([np.eye(3), np.zeros((3, 1))])
    P2 = K @ np.hstack([R, t.reshape(3, 1)])
    X = cv2.triangulatePoints(P1, P2, p1.T.astype(np.float64), p2.T.astype(np.float64))  # (4, n)
    w = X[3]
    with np.errstate(divide="ignore", invalid="ignore"):
        X = X[:3] / w
    z1 = X[2]
    z2 = (R @ X + t.reshape(3, 1))[2]
    ok = np.isfinite(z1) & (np.abs(w) > 1e-12) & (z1 > 0) & (z2 > 0)
    return np.where(ok, z1, np.nan)


def estimate_pair(
    a: Features, b: Features, K: np.ndarray, opts: MonoOptions, pairs: np.ndarray | None = None
) -> tuple[str, np.ndarray | None, np.ndarray, np.ndarray]:
    """One pair: ('ok' | 'stationary' | 'failure', T_b_a with unit t or None, matches, depths).

    `matches` (k, 2) are the recoverPose inliers (indices into a and b) and `depths` (k,) their
    depths in camera a at unit baseline (nan where not triangulated). `pairs`: the matches of a
    and b when already computed (`match_ratio` with `opts.policy`).
    """
    empty = np.zeros((0, 2), np.int64)
    if pairs is None:
        pairs = match_ratio(a, b, opts.policy)
    if len(pairs) < opts.min_matches:
        return "failure", None, empty, np.zeros(0)
    p1 = a.points[pairs[:, 0]].astype(np.float64)
    p2 = b.points[pairs[:, 1]].astype(np.float64)
    if np.median(np.linalg.norm(p2 - p1, axis=1)) < opts.min_parallax:
        return "stationary", np.eye(4), empty, np.zeros(0)
    # RANSAC finds the inliers; least-median on the inliers alone then refits E to all of them
    # (OpenCV's RANSAC keeps the best minimal-sample model, which is noticeably less accurate).
    E, mask = cv2.findEssentialMat(p1, p2, K, method=cv2.RANSAC, prob=0.999, threshold=opts.ransac_threshold)
    if E is None or E.shape[0] < 3 or mask is None or int(mask.sum()) < opts.min_inliers:
        return "failure", None, empty, np.zeros(0)
    ransac_inl = np.flatnonzero(mask.ravel())
    p1, p2, pairs = p1[ransac_inl], p2[ransac_inl], pairs[ransac_inl]
    E, mask = cv2.findEssentialMat(p1, p2, K, method=cv2.LMEDS, prob=0.999)
    if E is None or E.shape[0] < 3 or mask is None:
        return "failure", None, empty, np.zeros(0)
    E = E[:3]  # several solutions come stacked; the first is the best
    n_inliers, R, t, pose_mask = cv2.recoverPose(E, p1, p2, K, mask=mask.copy())
    if n_inliers < opts.min_inliers:
        return "failure", None, empty, np.zeros(0)
    inl = pose_mask.ravel() > 0
    t_unit = t.ravel() / max(float(np.linalg.norm(t)), 1e-12)
    depths = _triangulate_depths(K, R, t_unit, p1[inl], p2[inl])
    return "ok", make_pose(R, t_unit), pairs[inl], depths


def run_mono_vo(
    features: Sequence[Features],
    K: np.ndarray,
    opts: MonoOptions | None = None,
    progress=None,
    matches: Sequence[np.ndarray] | None = None,
) -> VOResult:
    """Monocular VO over the features of every frame (left camera, native resolution, K 3x3).

    `matches[i]`: the temporal matches of frames i and i+1 when already computed."""
    opts = opts or MonoOptions()
    n = len(features)
    motions = np.empty((max(n - 1, 0), 4, 4))
    failures = np.zeros(max(n - 1, 0), bool)
    stationary = np.zeros(max(n - 1, 0), bool)
    scale_kept = np.zeros(max(n - 1, 0), bool)
    last = np.eye(4)
    length = 1.0  # the running step length (the arbitrary unit of a monocular trajectory)
    prev_depth: dict[int, float] = {}  # keypoint index in the current frame -> depth at running scale
    for i in range(n - 1):
        status, T_b_a, inliers, depths = estimate_pair(
            features[i], features[i + 1], K, opts, None if matches is None else matches[i]
        )
        next_depth: dict[int, float] = {}
        if status == "failure":
            failures[i] = True
            motions[i] = last
        elif status == "stationary":
            stationary[i] = True
            motions[i] = np.eye(4)
        else:
            valid = np.isfinite(depths)
            common = [k for k, ia in enumerate(inliers[:, 0]) if valid[k] and int(ia) in prev_depth]
            if len(common) >= opts.min_common:
                before = np.array([prev_depth[int(inliers[k, 0])] for k in common])
                length = float(np.median(before / depths[common]))
            elif i > 0:
                scale_kept[i] = True
            assert T_b_a is not None  # an "ok" pair has its motion
            T = T_b_a.copy()
            T[:3, 3] *= length
            motions[i] = inverse(T)
            last = motions[i]
            # depths of these points in frame i+1, at the running scale, for the next step's scale
            p_a = np.linalg.inv(K) @ np.vstack([features[i].points[inliers[:, 0]].T, np.ones(len(inliers))])
            X_a = p_a * (depths * length)  # (3, k) in frame i
            X_b = T[:3, :3] @ X_a + T[:3, 3:4]
            for k, ib in enumerate(inliers[:, 1]):
                if valid[k] and X_b[2, k] > 0:
                    next_depth[int(ib)] = float(X_b[2, k])
        prev_depth = next_depth
        if progress is not None:
            progress(1)
    return VOResult(motions, failures, stationary, scale_kept)
