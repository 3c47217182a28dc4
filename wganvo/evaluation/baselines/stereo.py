"""Classical stereo feature VO (OpenCV): stereo triangulation, then PnP with RANSAC. Metric scale.

Per consecutive pair (i, i+1):
1. frame i's left and right SIFT features are matched on the same rectified row with positive
   disparity (`match_band` of data/features.py, the baselines' policy) and triangulated with
   `cv2.triangulatePoints` from P0 and P1 of calib.txt; points outside [min_depth, max_depth] are
   dropped. The points are expressed in camera 0's coordinates (P0 = K0 [I | t0]; for KITTI t0 = 0);
2. frame i's left features are matched to frame i+1's left features (ratio test);
3. `cv2.solvePnPRansac` on the 3-D points of frame i and their pixels in frame i+1 gives
   x_(i+1) = R X_i + t, i.e. T_(i+1)_i, refined on the inliers with Levenberg-Marquardt; the
   motion kept is its inverse T_i_(i+1).
The baseline P1[0, 3] = -fx b fixes the metric scale, so this baseline is scored unaligned. A pair
with too few 3-D-to-2-D matches or inliers keeps the previous motion and counts as a failure.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import cv2
import numpy as np

from wganvo.data.features import Features, MatchPolicy, match_band, match_ratio
from wganvo.evaluation.baselines.mono import VOResult, baseline_policy
from wganvo.geometry.se3 import inverse, make_pose


@dataclass(frozen=True)
class StereoOptions:
    ratio: float = 0.8  # Lowe's ratio test
    ransac_threshold: float = 1.0  # px, PnP reprojection threshold
    max_dy: float = 1.0  # px, rectified rows
    min_depth: float = 1.0  # m
    max_depth: float = 80.0  # m
    min_matches: int = 12  # fewer 3-D-to-2-D matches: a failure frame
    min_inliers: int = 10  # fewer PnP inliers: a failure frame

    @property
    def policy(self) -> MatchPolicy:
        """The baselines' matching rules (the package docstring says why)."""
        return baseline_policy(self.ratio)


@dataclass(frozen=True)
class StereoPoints:
    """Triangulated points of one frame: `index` (k,) left-keypoint indices, `points` (k, 3) metres."""

    index: np.ndarray
    points: np.ndarray


def triangulate_frame(
    left: Features, right: Features, P0: np.ndarray, P1: np.ndarray, opts: StereoOptions
) -> StereoPoints:
    """3-D points of one rectified stereo frame in camera-0 coordinates (metres)."""
    pairs = match_band(left, right, opts.policy, opts.max_dy)
    if len(pairs) == 0:
        return StereoPoints(np.zeros(0, np.int64), np.zeros((0, 3)))
    pl = left.points[pairs[:, 0]].T.astype(np.float64)
    pr = right.points[pairs[:, 1]].T.astype(np.float64)
    X = cv2.triangulatePoints(P0, P1, pl, pr)  # (4, k) in the rectified reference frame
    with np.errstate(divide="ignore", invalid="ignore"):
        X = (X[:3] / X[3]).T
    # P0 = K0 [I | t0]: camera-0 coordinates are the reference coordinates shifted by t0.
    K0 = P0[:, :3]
    X = X + np.linalg.solve(K0, P0[:, 3])
    z = X[:, 2]
    ok = np.isfinite(z) & (z >= opts.min_depth) & (z <= opts.max_depth)
    return StereoPoints(pairs[ok, 0].astype(np.int64), X[ok])


def estimate_pair(
    points_a: StereoPoints,
    a: Features,
    b: Features,
    K: np.ndarray,
    opts: StereoOptions,
    pairs: np.ndarray | None = None,
) -> np.ndarray | None:
    """T_b_a (4, 4) from frame a's 3-D points and frame b's features, or None on failure.

    `pairs`: the temporal matches of a and b when already computed."""
    if len(points_a.index) < opts.min_matches:
        return None
    lookup = np.full(len(a), -1, np.int64)
    lookup[points_a.index] = np.arange(len(points_a.index))
    if pairs is None:
        pairs = match_ratio(a, b, opts.policy)
    pairs = pairs[lookup[pairs[:, 0]] >= 0] if len(pairs) else pairs
    if len(pairs) < opts.min_matches:
        return None
    obj = points_a.points[lookup[pairs[:, 0]]].astype(np.float64)
    img = b.points[pairs[:, 1]].astype(np.float64)
    ok, rvec, tvec, inliers = cv2.solvePnPRansac(
        obj,
        img,
        K,
        None,
        iterationsCount=200,
        reprojectionError=opts.ransac_threshold,
        confidence=0.999,
        flags=cv2.SOLVEPNP_EPNP,
    )
    if not ok or inliers is None or len(inliers) < opts.min_inliers:
        return None
    inl = inliers.ravel()
    rvec, tvec = cv2.solvePnPRefineLM(obj[inl], img[inl], K, None, rvec, tvec)
    R, _ = cv2.Rodrigues(rvec)
    return make_pose(R, tvec.ravel())


def run_stereo_vo(
    left: Sequence[Features],
    right: Sequence[Features],
    P0: np.ndarray,
    P1: np.ndarray,
    opts: StereoOptions | None = None,
    progress=None,
    matches: Sequence[np.ndarray] | None = None,
) -> VOResult:
    """Stereo VO over every frame's left and right features (native resolution).

    `matches[i]`: the temporal matches of left frames i and i+1 when already computed."""
    opts = opts or StereoOptions()
    if len(left) != len(right):
        raise ValueError(f"{len(left)} left but {len(right)} right feature sets")
    n = len(left)
    K = P0[:, :3]
    motions = np.empty((max(n - 1, 0), 4, 4))
    failures = np.zeros(max(n - 1, 0), bool)
    last = np.eye(4)
    for i in range(n - 1):
        pts = triangulate_frame(left[i], right[i], P0, P1, opts)
        T_b_a = estimate_pair(pts, left[i], left[i + 1], K, opts, None if matches is None else matches[i])
        if T_b_a is None:
            failures[i] = True
            motions[i] = last
        else:
            motions[i] = inverse(T_b_a)
            last = motions[i]
        if progress is not None:
            progress(1)
    zeros = np.zeros(max(n - 1, 0), bool)
    return VOResult(motions, failures, zeros, zeros.copy())
