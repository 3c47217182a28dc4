"""Baselines scored beside WGANVO on the same held-out sequences, at native resolution.

- `constant_motion`: the training set's mean relative motion at every frame (constant_motion.py);
- `classical_mono`: OpenCV monocular feature VO, scale-free, reported after Sim(3) alignment (mono.py);
- `classical_stereo`: OpenCV stereo feature VO with PnP, metric, reported unaligned (stereo.py).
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
