"""The speed reading: how a method's frame-to-frame translation length follows the true one.

A monocular pose network claims metric scale: its unaligned t_rel is mostly how well it reads each
frame pair's length from the pixels. `speed_reading` sets that against the truth on every fold's
held-out sequence: its pairs (i, i+1) are cut into quarters by their true length, and per quarter the
mean true length, each method's mean estimated length (over the seeds) and their ratio are given.
Beside it, `training_lengths` gives the range of the pair lengths every fold's pose training saw, per
domain (the data source's sequences, the real folder's): a quarter of the held-out sequence slower
or faster than any pair of its domain in training asks the network to extrapolate.

Lengths are those of T_i_(i+1) = inv(T_w_i) T_w_(i+1) (geometry/se3.relative_poses), the distance
between the two camera centres, read from the evaluate stage's trajectory.txt and the baselines
stage's ground_truth.txt; constant motion (one learnt step, repeated) is the reference that reads
nothing from the pixels.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from wganvo.config import load_params
from wganvo.data.domains import is_real
from wganvo.data.frames import open_frames
from wganvo.data.kitti import read_poses
from wganvo.data.pairs import training_tables
from wganvo.errors import DataError
from wganvo.geometry.se3 import relative_poses
from wganvo.layout import EVAL, FRAMES, GROUND_TRUTH, TRAJECTORY, baseline_trajectory, baselines_dir, evaluation_dir

QUARTERS = 4
REFERENCE = "constant_motion"  # the baseline that repeats one learnt step
DOMAINS = ("synthetic", "real")  # is_real's two sides; "synthetic" stands for whatever data.source gives


def step_lengths(poses: np.ndarray) -> np.ndarray:
    """(N, 4, 4) T_w_i -> (N - 1,) |t| of every T_i_(i+1), in the poses' unit."""
    return np.linalg.norm(relative_poses(np.asarray(poses, np.float64))[:, :3, 3], axis=-1)


@dataclass(frozen=True)
class Quarter:
    """The held-out pairs whose true length lies in [low, high]."""

    low: float
    high: float
    pairs: int
    true_mean: float
    estimated: dict[str, float]  # method -> mean estimated length of these pairs (mean over its seeds)


@dataclass(frozen=True)
class FoldReading:
    fold: str
    quarters: list[Quarter]
    overall: dict[str, float]  # method -> mean estimated / mean true length over every pair
    true: np.ndarray  # (M,) the held-out pairs' true lengths
    estimated: dict[str, list[np.ndarray]]  # method -> one (M,) array per seed


def quarters(true: np.ndarray, estimated: dict[str, list[np.ndarray]], n: int = QUARTERS) -> list[Quarter]:
    """`true` (M,) lengths cut at their quantiles into `n` groups of (nearly) equal count, in order of
    true length; `estimated`: method -> one (M,) array per seed, of the same pairs."""
    true = np.asarray(true, np.float64)
    for method, arrays in estimated.items():
        for a in arrays:
            if a.shape != true.shape:
                raise DataError(f"{method}: {a.shape[0]} pair lengths, the ground truth has {true.shape[0]}")
    order = np.argsort(true, kind="stable")
    out = []
    for idx in np.array_split(order, n):
        if not len(idx):
            continue
        est = {m: float(np.mean([a[idx].mean() for a in arrays])) for m, arrays in estimated.items()}
        out.append(Quarter(float(true[idx].min()), float(true[idx].max()), len(idx), float(true[idx].mean()), est))
    return out


def _lengths_of(path: Path, what: str) -> np.ndarray:
    if not path.is_file():
        raise DataError(f"{path}: no such {what} (run the project's evaluate and baselines stages first)")
    return step_lengths(read_poses(path))


def speed_reading(project: Path) -> list[FoldReading]:
    """Per fold of `project`'s params.yaml, its held-out pairs by true length against every run's (module
    docstring), from the evaluate and baselines stages' outputs."""
    p = load_params(Path(project) / "params.yaml")
    eval_dir = Path(project) / EVAL
    out = []
    for fold in p.folds:
        base = baselines_dir(eval_dir, fold)
        true = _lengths_of(base / GROUND_TRUTH, "ground truth")
        estimated: dict[str, list[np.ndarray]] = {}
        for run in p.runs:
            estimated[run] = [
                _lengths_of(evaluation_dir(eval_dir, fold, run, seed) / TRAJECTORY, "trajectory") for seed in p.seeds
            ]
        estimated[REFERENCE] = [_lengths_of(baseline_trajectory(base, REFERENCE), "trajectory")]
        overall = {m: float(np.mean([a.mean() for a in arrays]) / true.mean()) for m, arrays in estimated.items()}
        out.append(FoldReading(fold, quarters(true, estimated), overall, true, estimated))
    return out


@dataclass(frozen=True)
class DomainLengths:
    fold: str
    domain: str  # synthetic | real
    tables: int
    pairs: int
    low: float  # the shortest
    p5: float
    median: float
    p95: float
    high: float  # the longest


def training_lengths(project: Path) -> list[DomainLengths]:
    """Per fold and domain, the true lengths of the pose training's pairs (every stride of pairs.strides,
    mirrors included where train.mirrored is on), from the frames tables' poses."""
    p = load_params(Path(project) / "params.yaml")
    frames_dir = Path(project) / FRAMES
    out = []
    for fold in p.folds:
        per_domain: dict[str, list[np.ndarray]] = {d: [] for d in DOMAINS}
        counts = dict.fromkeys(DOMAINS, 0)
        for name in training_tables(p.labelled, fold, p.train.mirrored):
            path = frames_dir / f"{name}.arrow"
            if not path.is_file():
                raise DataError(f"{path}: no such frames table (run the project's preprocess and mirror stages)")
            poses = open_frames(path).poses
            if poses is None:
                raise DataError(f"{path}: no poses, but {name} is a labelled training sequence")
            domain = DOMAINS[is_real(name)]
            counts[domain] += 1
            for stride in p.pairs.strides:
                if len(poses) > stride:
                    per_domain[domain].append(np.linalg.norm(relative_poses(poses, stride)[:, :3, 3], axis=-1))
        for domain in DOMAINS:
            if not per_domain[domain]:
                continue
            lengths = np.concatenate(per_domain[domain])
            low, p5, median, p95, high = (float(v) for v in np.percentile(lengths, [0, 5, 50, 95, 100]))
            out.append(DomainLengths(fold, domain, counts[domain], len(lengths), low, p5, median, p95, high))
    return out


def plot_speed_reading(path: Path, reading: FoldReading, lengths: Sequence[DomainLengths]) -> Path:
    """Estimated against true length of every held-out pair (each method, every seed), the line of a right
    scale, and the p5-p95 band of the fold's training lengths per domain."""
    from wganvo.evaluation.plots import COLOURS, pyplot, save

    plt = pyplot()
    fig, ax = plt.subplots(figsize=(6.4, 5.2))
    top = max([float(reading.true.max())] + [float(a.max()) for arrays in reading.estimated.values() for a in arrays])
    top *= 1.05
    strips = {"synthetic": ("tab:olive", 0.955), "real": ("tab:pink", 0.91)}  # colour, bottom of its strip
    for d in lengths:
        if d.fold == reading.fold:
            colour, bottom = strips[d.domain]
            label = f"{d.domain} training pairs, p5-p95 of their lengths"
            ax.axvspan(d.p5, d.p95, ymin=bottom, ymax=bottom + 0.04, color=colour, alpha=0.6, lw=0, label=label)
    for method, arrays in reading.estimated.items():
        colour = COLOURS.get(method, "black")
        for a in arrays:
            ax.scatter(reading.true, a, s=5, alpha=0.25, color=colour, lw=0)
        means = [(q.true_mean, q.estimated[method]) for q in reading.quarters]
        ax.plot(*zip(*means, strict=True), "o-", color=colour, ms=5, lw=1.5, label=f"{method} (quarter means)")
    ax.plot([0, top], [0, top], color="black", lw=1, label="estimated = true")
    ax.set(xlim=(0, top), ylim=(0, top), xlabel="true length of the pair (m)", ylabel="estimated length (m)")
    ax.set_title(f"Speed reading on held-out {reading.fold} (every seed)", fontsize=10)
    ax.legend(fontsize=7, loc="lower right", markerscale=2)
    return save(fig, path)


# --------------------------------------------------------------------------------------------
# As text (the results page)


def reading_rows(readings: Sequence[FoldReading]) -> tuple[list[str], list[list[str]]]:
    """Per fold and quarter: the true length range and mean, then per method its mean estimated length and
    the ratio to the true mean; a last row per fold with every method's overall ratio."""
    methods = list(dict.fromkeys(m for r in readings for m in r.overall))
    header = ["Fold", "true length (m)", "pairs", "true mean (m)"] + [f"{m} (m, x true)" for m in methods]
    rows = []
    for r in readings:
        for q in r.quarters:
            cells = [
                f"{q.estimated[m]:.2f} ({q.estimated[m] / q.true_mean:.2f}x)" if m in q.estimated else "–"
                for m in methods
            ]
            rows.append([r.fold, f"{q.low:.2f}-{q.high:.2f}", str(q.pairs), f"{q.true_mean:.2f}", *cells])
        total = sum(q.pairs for q in r.quarters)
        overall = [f"{r.overall[m]:.2f}x" if m in r.overall else "–" for m in methods]
        rows.append([r.fold, "all", str(total), "", *overall])
    return header, rows


def lengths_rows(lengths: Sequence[DomainLengths]) -> tuple[list[str], list[list[str]]]:
    header = ["Fold", "domain", "tables", "pairs", "shortest (m)", "p5 (m)", "median (m)", "p95 (m)", "longest (m)"]
    rows = [
        [d.fold, d.domain, str(d.tables), str(d.pairs)] + [f"{v:.2f}" for v in (d.low, d.p5, d.median, d.p95, d.high)]
        for d in lengths
    ]
    return header, rows
