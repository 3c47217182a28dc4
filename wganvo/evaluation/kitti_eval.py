"""Score folders of KITTI-format trajectories: what `wganvo kitti-eval` runs.

GT_DIR and EST_DIR hold `XX.txt` pose files (12 numbers a line, or 13 with a leading frame index).
"""

from __future__ import annotations

import math
import re
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

from wganvo.data.kitti import read_pose_file, read_poses
from wganvo.errors import DataError
from wganvo.evaluation.kitti_metric import TrajectoryScore, pool_scores, score_trajectory

_SEQ_FILE = re.compile(r"^(\d{2})\.txt$")


@dataclass(frozen=True)
class KittiEvalResult:
    align: str
    scores: dict[str, TrajectoryScore]  # sequence id -> score, in the order evaluated
    pooled: dict[str, float | int]

    def to_json(self) -> dict:
        """The JSON document of `kitti-eval --json` (t_rel %, r_rel deg/100m, ate m, rpe_t m, rpe_r deg)."""
        return {
            "align": self.align,
            "sequences": {seq: _finite(s.summary()) for seq, s in self.scores.items()},
            "pooled": _finite(self.pooled),
        }


def _finite(d: dict) -> dict:
    # JSON has no NaN: a score without segments (a sequence shorter than 100 m) is null.
    return {k: (None if isinstance(v, float) and not math.isfinite(v) else v) for k, v in d.items()}


def list_sequences(folder: str | Path) -> list[str]:
    """Sequence ids of the XX.txt files in `folder`, sorted."""
    folder = Path(folder)
    if not folder.is_dir():
        raise DataError(f"{folder}: no such folder")
    return sorted(m.group(1) for p in folder.iterdir() if (m := _SEQ_FILE.match(p.name)))


def evaluate_directories(
    gt_dir: str | Path,
    est_dir: str | Path,
    sequences: Sequence[str] | None = None,
    align: str = "none",
) -> KittiEvalResult:
    """Score EST_DIR/XX.txt against GT_DIR/XX.txt for each sequence (default: all in EST_DIR)."""
    gt_dir, est_dir = Path(gt_dir), Path(est_dir)
    if not gt_dir.is_dir():
        raise DataError(f"{gt_dir}: no such ground-truth folder")
    seqs = list(sequences) if sequences else list_sequences(est_dir)
    if not seqs:
        raise DataError(f"{est_dir}: no XX.txt trajectories to evaluate")
    scores: dict[str, TrajectoryScore] = {}
    for seq in seqs:
        est_path, gt_path = est_dir / f"{seq}.txt", gt_dir / f"{seq}.txt"
        if not est_path.is_file():
            raise DataError(f"{est_path}: no such trajectory (sequence {seq} was asked for)")
        if not gt_path.is_file():
            raise DataError(f"{gt_path}: no ground truth for sequence {seq}")
        est = read_pose_file(est_path)
        gt = read_poses(gt_path)
        frames = est.frames if est.indexed else None  # without indices the counts must agree (devkit)
        scores[seq] = score_trajectory(gt, est.poses, frames, align=align, name=str(est_path))
    return KittiEvalResult(align=align, scores=scores, pooled=pool_scores(scores.values()))
