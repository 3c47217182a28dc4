"""Baselines scored beside WGANVO on the same held-out sequences, at native resolution.

- `constant_motion`: the training set's mean relative motion at every frame (constant_motion.py);
- `classical_mono`: OpenCV monocular feature VO, scale-free, reported after Sim(3) alignment (mono.py);
- `classical_stereo`: OpenCV stereo feature VO with PnP, metric, reported unaligned (stereo.py).

Features: the SIFT keypoints of data/features.py, read from the features stage's tables (detected
once per frame, with the precise upscale, and shared with triangulation). Matching (`baseline_policy`,
a `MatchPolicy` of data/features.py): Lowe's ratio test, a lone stereo candidate accepted, and one
source per target ("unique"), not triangulation's stricter rules (lone candidates dropped, mutual
best): both VOs reject outliers afterwards with RANSAC (essential matrix, PnP), so they gain from
the extra matches, where a wrong triangulated point would go straight into the training data.
"""

from wganvo.evaluation.baselines.constant_motion import constant_motion_trajectory, mean_relative_motion
from wganvo.evaluation.baselines.mono import MonoOptions, VOResult, run_mono_vo
from wganvo.evaluation.baselines.sequence import METHODS, REPORTED_ALIGNMENT, BaselineResult, run_baselines
from wganvo.evaluation.baselines.stereo import StereoOptions, run_stereo_vo

__all__ = [
    "METHODS",
    "REPORTED_ALIGNMENT",
    "BaselineResult",
    "MonoOptions",
    "StereoOptions",
    "VOResult",
    "constant_motion_trajectory",
    "mean_relative_motion",
    "run_baselines",
    "run_mono_vo",
    "run_stereo_vo",
]
