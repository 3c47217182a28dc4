"""The baselines of one held-out fold: run, score and write them (the `baselines` stage).

Outputs under `out` (e.g. `eval/03/baselines/`), each written atomically:

    trajectories/<method>.txt   KITTI format, N lines for N frames, the first the identity (the stereo
                                baseline: M lines, the frames with both images, with frame indices)
    ground_truth.txt            the ground-truth poses of the scored sequence (KITTI format)
    metrics.json                {<method>: numbers (scoring.py) + "counts"}   (DVC metric);
                                counts["frames"]: how many frames the method covered
    info.json                   {<method>: identifiers: "reported", the training tables, ...}
    timings.json                {<method>: {"ms_per_frame": [...]}}  (classical methods)
    plots/trajectory.png        ground truth and every baseline, top-down
    plots/errors_<method>.png   error by segment length, in the method's reported alignment
    series/<method>.csv         the trajectories as data (frame, x, y, z; ground_truth.csv too), for `dvc plots`

The constant-motion baseline's mean motion comes from the fold's training data: the frames tables
of every sequence but the held-out one (and, with `mirrored`, their mirrors), exactly the tables
the fold's networks were trained on.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from wganvo import layout
from wganvo.config import BaselinesConfig, validate
from wganvo.data.features import DetectOptions
from wganvo.data.frames import open_frames
from wganvo.data.kitti import list_frames, read_sequence, sequence_dir, write_poses
from wganvo.data.pairs import check_names, training_tables
from wganvo.errors import DataError
from wganvo.evaluation.baselines.constant_motion import mean_relative_motion
from wganvo.evaluation.baselines.mono import MonoOptions
from wganvo.evaluation.baselines.sequence import (
    METHODS,
    REPORTED_ALIGNMENT,
    BaselineResult,
    detect_features,
    read_features,
    run_baselines,
)
from wganvo.evaluation.baselines.stereo import StereoOptions
from wganvo.evaluation.plots import plot_errors_by_length, plot_trajectories_topdown, trajectory_columns
from wganvo.evaluation.scoring import MethodScore, metrics_dict, score_method, split_numbers, timing_summary
from wganvo.fsutil import write_csv, write_json
from wganvo.progress import ProgressFn


@dataclass(frozen=True)
class FoldBaselines:
    sequence: str
    gt: np.ndarray  # (N, 4, 4)
    results: dict[str, BaselineResult]
    scores: dict[str, MethodScore]
    training_motion: np.ndarray  # (4, 4) the constant-motion baseline's step
    training_tables: list[str]  # names of the frames tables it was averaged over

    def metrics(self) -> dict[str, dict]:
        out = {}
        for name in METHODS:
            res = self.results[name]
            extra: dict[str, Any] = {"counts": res.counts}
            if len(res.seconds):
                extra["timing"] = timing_summary(res.seconds)
            if name == "constant_motion":
                extra["training_tables"] = self.training_tables
                extra["step_m"] = float(np.linalg.norm(self.training_motion[:3, 3]))
            out[name] = metrics_dict(self.scores[name], self.sequence, extra)
        return out


def training_motion(tables: Sequence[Path]) -> np.ndarray:
    """Mean relative motion (4, 4) of the ground-truth poses in the given frames tables."""
    trajectories = []
    for path in tables:
        table = open_frames(path)
        check_names([table], [Path(path).stem])  # by content: a renamed copy of the held-out table is refused
        if table.poses is None:
            raise DataError(f"{path}: no poses (a sequence without ground truth cannot train constant motion)")
        trajectories.append(table.poses)
    return mean_relative_motion(trajectories)


def progress_units(raw: Path, sequence: str) -> int | None:
    """The progress units `run_fold_baselines` reports on `sequence` of `raw`, counted from its image
    files before anything is read: one per image (left, and right of the M stereo frames), then one
    per pair of each VO, 2 N + 2 M - 2 (run_baselines). None when it has no left images."""
    n_left, n_right = (
        len(list_frames(cams)) if cams.is_dir() else 0
        for cams in (sequence_dir(raw, sequence) / c for c in ("image_0", "image_1"))
    )
    if not n_left:
        return None
    n, m = n_left, min(n_left, n_right)
    return 2 * n + 2 * m - 2


def run_fold_baselines(
    raw: Path,
    frames_dir: Path,
    sequences: Sequence[str],
    held_out: str,
    cfg: BaselinesConfig,
    features: Path | DetectOptions,
    progress: ProgressFn | None = None,
    scored: str | None = None,
) -> FoldBaselines:
    """Run and score every baseline on the held-out sequence `held_out` of `raw` (KITTI layout), or,
    for a cross evaluation, on sequence `scored` of `raw` (another dataset); constant motion always
    averages the fold's training tables. `features`: the folder of the scored sequence's features
    tables (data/features/XX), or, for a sequence without them, the options to detect SIFT with."""
    validate(cfg, "baselines")
    tables = [Path(frames_dir) / f"{n}.arrow" for n in training_tables(sequences, held_out, cfg.mirrored)]
    motion = training_motion(tables)
    scored = held_out if scored is None else scored
    seq = read_sequence(raw, scored, cameras=("image_0", "image_1"), require_poses=True)
    gt = seq.poses()
    assert gt is not None  # read with require_poses
    mono = MonoOptions(ratio=cfg.ratio, ransac_threshold=cfg.ransac_threshold)
    stereo = StereoOptions(
        ratio=cfg.ratio,
        ransac_threshold=cfg.ransac_threshold,
        max_dy=cfg.max_dy,
        min_depth=cfg.min_depth,
        max_depth=cfg.max_depth,
    )
    if isinstance(features, DetectOptions):
        feats = detect_features(seq, features, progress)
    else:
        feats = read_features(features, seq, progress)
    results = run_baselines(seq, motion, feats, mono, stereo, progress)
    # The stereo baseline may cover only the first frames (a right camera shorter than the left).
    scores = {
        name: score_method(gt[: len(res.poses)], res.poses, name, REPORTED_ALIGNMENT[name])
        for name, res in results.items()
    }  # scored on its frames (0..M-1); its trajectory file says which (frame indices)
    return FoldBaselines(scored, gt, results, scores, motion, [p.stem for p in tables])


def write_fold_outputs(out: Path, fold: FoldBaselines) -> dict[str, Path]:
    """Write the files listed in the module docstring; returns their paths by name."""
    out = Path(out)
    paths: dict[str, Path] = {}
    for name, res in fold.results.items():
        paths[f"trajectory_{name}"] = layout.baseline_trajectory(out, name)
        partial = len(res.poses) != len(fold.gt)  # a shorter trajectory carries its frame indices
        write_poses(paths[f"trajectory_{name}"], res.poses, np.arange(len(res.poses)) if partial else None)
    paths["ground_truth"] = out / layout.GROUND_TRUTH  # what they were scored against (the report draws it)
    write_poses(paths["ground_truth"], fold.gt)
    numbers, identifiers = {}, {}
    for name, m in fold.metrics().items():
        numbers[name], identifiers[name] = split_numbers(m)
    paths["metrics"] = out / layout.METRICS
    write_json(paths["metrics"], numbers)
    paths["info"] = out / layout.INFO
    write_json(paths["info"], identifiers)
    paths["timings"] = out / layout.TIMINGS
    write_json(
        paths["timings"],
        {
            name: {"ms_per_frame": (res.seconds * 1e3).tolist()}
            for name, res in fold.results.items()
            if len(res.seconds)
        },
    )
    paths["trajectory_plot"] = out / "plots" / "trajectory.png"
    # Monocular VO is drawn as scored: after Sim(3) alignment (it has no scale of its own).
    shown = {
        name: fold.scores[name].headline.est_aligned if REPORTED_ALIGNMENT[name] == "sim3" else fold.results[name].poses
        for name in METHODS
    }
    anchored_gt = fold.scores[METHODS[0]].unaligned.gt_anchored
    title = f"sequence {fold.sequence}: baselines (classical_mono Sim(3)-aligned)"
    plot_trajectories_topdown(paths["trajectory_plot"], anchored_gt, shown, title=title)
    for name, poses in {"ground_truth": anchored_gt, **shown}.items():  # the same as data, for `dvc plots`
        paths[f"series_{name}"] = out / "series" / f"{name}.csv"
        write_csv(paths[f"series_{name}"], trajectory_columns(poses))
    for name in METHODS:
        score = fold.scores[name]
        key = f"errors_plot_{name}"
        paths[key] = out / "plots" / f"errors_{name}.png"
        alignment = "Sim(3) aligned" if score.reported == "sim3" else "unaligned"
        plot_errors_by_length(paths[key], score.headline.errors, title=f"sequence {fold.sequence}: {name}, {alignment}")
    return paths
