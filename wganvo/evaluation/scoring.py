"""Scoring one estimated trajectory the same way for every method, and the metrics JSON it writes.

Every method (the WGANVO runs and the baselines) is scored three times with the project's KITTI
metric: unaligned (`none`, for methods that claim metric scale), after Sim(3) Umeyama alignment
(`sim3`, as the paper scores monocular ORB-SLAM2) and with every frame's translation rescaled to the
ground truth's length (`frame_scale`, as TartanVO and other sim-to-real methods score; alignment.py).
Which of the first two is the method's headline figure is its `reported` alignment: `none` for
everything but the monocular baseline; `frame_scale` is never a headline, it stands beside them.

The metrics of one method (`null` where a value is undefined, e.g. t_rel of a trajectory
shorter than 100 m) are written as two files (`split_numbers`): metrics.json, the DVC metric,
holds the numbers and info.json the identifiers:

    metrics.json  {"frames": 150, "t_rel": 9.1, "r_rel": 3.2,   # % and deg/100m, reported alignment
                   "unaligned": {"t_rel", "r_rel", "ate", "rpe_t", "rpe_r", "segments"},
                   "sim3": {...same keys...}, "frame_scale": {...same keys...},
                   ...numeric extras (timing, failure counts)}
    info.json     {"sequence": "03", "method": "wganvo_L_beta", "reported": "none", ...}
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

import numpy as np

from wganvo.evaluation.kitti_metric import TrajectoryScore, score_trajectory
from wganvo.fsutil import finite_or_none

ALIGNED_KEYS = {"none": "unaligned", "sim3": "sim3"}


@dataclass(frozen=True)
class MethodScore:
    """The three scores of one method on one sequence."""

    method: str
    reported: str  # "none" or "sim3"
    unaligned: TrajectoryScore
    sim3: TrajectoryScore
    frame_scale: TrajectoryScore  # every frame's translation at the ground truth's length (TartanVO)

    @property
    def headline(self) -> TrajectoryScore:
        return self.unaligned if self.reported == "none" else self.sim3


def score_method(gt: np.ndarray, est: np.ndarray, method: str, reported: str = "none") -> MethodScore:
    """Score (N, 4, 4) est against (N, 4, 4) gt: unaligned, after Sim(3) alignment and at per-frame gt scale."""
    if reported not in ALIGNED_KEYS:
        raise ValueError(f"reported alignment must be one of {', '.join(ALIGNED_KEYS)}, got {reported!r}")
    gt = np.asarray(gt, np.float64)
    est = np.asarray(est, np.float64)
    if len(est) != len(gt):
        raise ValueError(f"{method}: {len(est)} estimated poses for {len(gt)} ground-truth frames")
    return MethodScore(
        method=method,
        reported=reported,
        unaligned=score_trajectory(gt, est, align="none", name=method),
        sim3=score_trajectory(gt, est, align="sim3", name=method),
        frame_scale=score_trajectory(gt, est, align="frame_scale", name=method),
    )


def metrics_dict(score: MethodScore, sequence: str, extra: dict[str, Any] | None = None) -> dict[str, Any]:
    """The metrics JSON content of one method (see the module docstring)."""
    head = score.headline
    out: dict[str, Any] = {
        "sequence": sequence,
        "method": score.method,
        "frames": int(len(score.unaligned.gt_anchored)),
        "reported": score.reported,
        "t_rel": head.t_rel,
        "r_rel": head.r_rel,
        "unaligned": score.unaligned.summary(),
        "sim3": score.sim3.summary(),
        "frame_scale": score.frame_scale.summary(),
    }
    if extra:
        out.update(extra)
    return finite_or_none(out)


def split_numbers(data: Mapping[str, Any]) -> tuple[dict[str, Any], dict[str, Any]]:
    """(numbers, identifiers): a nested dict split into its numeric leaves and everything else.

    DVC metrics files hold numbers only (`dvc exp show` makes a column of every key, and a string
    column says nothing a diff could compare); the identifiers (sequence, method, alignment,
    device, file names) go to an `info.json` beside them.
    """
    numbers: dict[str, Any] = {}
    rest: dict[str, Any] = {}
    for key, value in data.items():
        if isinstance(value, Mapping):
            n, r = split_numbers(value)
            if n:
                numbers[key] = n
            if r:
                rest[key] = r
        elif value is None or (isinstance(value, int | float) and not isinstance(value, bool)):
            numbers[key] = value  # None: a number that is undefined (no 100 m segment), JSON null
        else:
            rest[key] = value
    return numbers, rest


def timing_summary(seconds: np.ndarray) -> dict[str, float]:
    """Per-frame times (s) -> mean/median/p90 in ms and frames per second."""
    s = np.asarray(seconds, np.float64)
    if s.size == 0:
        return {"ms_mean": float("nan"), "ms_median": float("nan"), "ms_p90": float("nan"), "fps": float("nan")}
    mean = float(s.mean())
    return {
        "ms_mean": mean * 1e3,
        "ms_median": float(np.median(s)) * 1e3,
        "ms_p90": float(np.percentile(s, 90)) * 1e3,
        "fps": 1.0 / mean if mean > 0 else float("inf"),
    }
