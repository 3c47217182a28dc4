"""The speed reading: how a method's frame-to-frame translation length follows the true one.

A monocular pose network claims metric scale: its unaligned t_rel is mostly how well it reads each
frame pair's length from the pixels. `speed_reading` sets that against the truth on every fold's
held-out sequence: its pairs (i, i+1) are cut into quarters by their true length, and per quarter the
mean true length, each method's mean estimated length (over the seeds) and their ratio are given.
Beside it, `training_lengths` gives the range of the pair lengths every fold's pose training saw, per
domain (the data source's sequences, the real folder's): a quarter of the held-out sequence slower
or faster than any pair of its domain in training asks the network to extrapolate. So does a turn
tighter than any the training saw: the held-out pairs are also split into straight ones (turning by
at most TURNING degrees), turns within the training pairs' curvature (degrees per metre, the inverse
of the radius; a pair at stride 2 turns twice as far over twice the length, so its curvature is that
of the road) and turns tighter than every training pair, per method with the ratio of its lengths.

Lengths are those of T_i_(i+1) = inv(T_w_i) T_w_(i+1) (geometry/se3.relative_poses), the distance
between the two camera centres, read from the evaluate stage's trajectory.txt and the baselines
stage's ground_truth.txt; constant motion (one learnt step, repeated) is the reference that reads
nothing from the pixels.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from wganvo.config import load_params
from wganvo.data.domains import is_real
from wganvo.data.frames import open_frames
from wganvo.data.kitti import read_poses
from wganvo.data.pairs import training_tables
from wganvo.errors import DataError
from wganvo.geometry.se3 import relative_poses, rotation_angle
from wganvo.layout import EVAL, FRAMES, GROUND_TRUTH, TRAJECTORY, baseline_trajectory, baselines_dir, evaluation_dir

QUARTERS = 4
REFERENCE = "constant_motion"  # the baseline that repeats one learnt step
DOMAINS = ("synthetic", "real")  # is_real's two sides; "synthetic" stands for whatever data.source gives
TURNING = 1.0  # deg: a pair that turns by more has a curvature; one that turns less counts as straight


def step_lengths(poses: np.ndarray) -> np.ndarray:
    """(N, 4, 4) T_w_i -> (N - 1,) |t| of every T_i_(i+1), in the poses' unit."""
    return np.linalg.norm(relative_poses(np.asarray(poses, np.float64))[:, :3, 3], axis=-1)


def step_motion(poses: np.ndarray, stride: int = 1) -> tuple[np.ndarray, np.ndarray]:
    """(N, 4, 4) T_w_i -> (lengths, rotations in degrees) of every T_i_(i+stride)."""
    rel = relative_poses(np.asarray(poses, np.float64), stride)
    return np.linalg.norm(rel[:, :3, 3], axis=-1), np.degrees(rotation_angle(rel[:, :3, :3]))


def curvatures(lengths: np.ndarray, rotations: np.ndarray) -> np.ndarray:
    """deg per unit length of the pairs that turn by more than TURNING degrees (the others left out)."""
    turning = rotations > TURNING
    return rotations[turning] / np.maximum(lengths[turning], 1e-9)


@dataclass(frozen=True)
class Group:
    """Held-out pairs of one kind of motion (straight, a turn within the training's, a tighter one)."""

    name: str
    pairs: int
    true_mean: float  # m
    estimated: dict[str, float]  # method -> mean estimated length of these pairs (mean over its seeds)


@dataclass(frozen=True)
class Quarter(Group):
    """The held-out pairs whose true length lies in [low, high] (named 'low-high')."""

    low: float
    high: float


def _summary(name: str, idx: np.ndarray, true: np.ndarray, estimated: dict[str, list[np.ndarray]]) -> Group:
    """The pairs `idx` (indices or a mask) of `true` and of every method's seeds."""
    est = {m: float(np.mean([a[idx].mean() for a in arrays])) for m, arrays in estimated.items()}
    return Group(name, int(len(true[idx])), float(true[idx].mean()), est)


@dataclass(frozen=True)
class FoldReading:
    fold: str
    quarters: list[Quarter]
    turns: list[Group]
    overall: dict[str, float]  # method -> mean estimated / mean true length over every pair
    true: np.ndarray  # (M,) the held-out pairs' true lengths
    estimated: dict[str, list[np.ndarray]]  # method -> one (M,) array per seed


def turn_groups(
    true: np.ndarray, rotations: np.ndarray, estimated: dict[str, list[np.ndarray]], tightest: float | None
) -> list[Group]:
    """The pairs that turn by at most TURNING degrees, then those that turn within `tightest` (deg per unit
    length, the training pairs' tightest curvature) and those that turn tighter; without `tightest`, the
    turning pairs as one group. Groups without a pair are left out."""
    turning = rotations > TURNING
    curvature = np.zeros_like(true)
    curvature[turning] = curvatures(true, rotations)
    masks = [("straight (turns <= 1 deg)", ~turning)]
    if tightest is None or not math.isfinite(tightest):
        masks.append(("turning", turning))
    else:
        masks.append(
            (f"turning within the training's turns (<= {tightest:.2f} deg/m)", turning & (curvature <= tightest))
        )
        masks.append((f"turning tighter than every training pair (> {tightest:.2f} deg/m)", curvature > tightest))
    return [_summary(name, mask, true, estimated) for name, mask in masks if mask.any()]


def quarters(true: np.ndarray, estimated: dict[str, list[np.ndarray]], n: int = QUARTERS) -> list[Quarter]:
    """`true` (M,) lengths cut at their quantiles into `n` groups of (nearly) equal count, in order of
    true length; `estimated`: method -> one (M,) array per seed, of the same pairs."""
    true = np.asarray(true, np.float64)
    for method, arrays in estimated.items():
        for a in arrays:
            if a.shape != true.shape:
                raise DataError(f"{method}: {a.shape[0]} pair lengths, the ground truth has {true.shape[0]}")
    out = []
    for idx in np.array_split(np.argsort(true, kind="stable"), n):
        if len(idx):
            low, high = float(true[idx].min()), float(true[idx].max())
            g = _summary(f"{low:.2f}-{high:.2f}", idx, true, estimated)
            out.append(Quarter(g.name, g.pairs, g.true_mean, g.estimated, low, high))
    return out


def _poses_of(path: Path, what: str) -> np.ndarray:
    if not path.is_file():
        raise DataError(f"{path}: no such {what} (run the project's evaluate and baselines stages first)")
    return read_poses(path)


def _lengths_of(path: Path, what: str) -> np.ndarray:
    return step_lengths(_poses_of(path, what))


def speed_reading(project: Path, tightest: Mapping[str, float] | None = None) -> list[FoldReading]:
    """Per fold of `project`'s params.yaml, its held-out pairs by true length and by turn against every run's
    (module docstring), from the evaluate and baselines stages' outputs; `tightest`: per fold, the training
    pairs' tightest curvature (deg/m, DomainLengths.tightest), which splits the turns."""
    p = load_params(Path(project) / "params.yaml")
    eval_dir = Path(project) / EVAL
    out = []
    for fold in p.folds:
        base = baselines_dir(eval_dir, fold)
        true, rotations = step_motion(_poses_of(base / GROUND_TRUTH, "ground truth"))
        estimated: dict[str, list[np.ndarray]] = {}
        for run in p.runs:
            estimated[run] = [
                _lengths_of(evaluation_dir(eval_dir, fold, run, seed) / TRAJECTORY, "trajectory") for seed in p.seeds
            ]
        estimated[REFERENCE] = [_lengths_of(baseline_trajectory(base, REFERENCE), "trajectory")]
        overall = {m: float(np.mean([a.mean() for a in arrays]) / true.mean()) for m, arrays in estimated.items()}
        turns = turn_groups(true, rotations, estimated, (tightest or {}).get(fold))
        out.append(FoldReading(fold, quarters(true, estimated), turns, overall, true, estimated))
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
    tightest: float  # deg/m, the largest curvature of its pairs that turn by more than TURNING degrees (nan: none)


def training_lengths(project: Path) -> list[DomainLengths]:
    """Per fold and domain, the true lengths of the pose training's pairs (every stride of pairs.strides,
    mirrors included where train.mirrored is on) and their tightest turn, from the frames tables' poses."""
    p = load_params(Path(project) / "params.yaml")
    frames_dir = Path(project) / FRAMES
    out = []
    for fold in p.folds:
        per_domain: dict[str, list[np.ndarray]] = {d: [] for d in DOMAINS}
        bends: dict[str, list[np.ndarray]] = {d: [] for d in DOMAINS}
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
                    lengths, rotations = step_motion(poses, stride)
                    per_domain[domain].append(lengths)
                    bends[domain].append(curvatures(lengths, rotations))
        for domain in DOMAINS:
            if not per_domain[domain]:
                continue
            lengths = np.concatenate(per_domain[domain])
            low, p5, median, p95, high = (float(v) for v in np.percentile(lengths, [0, 5, 50, 95, 100]))
            bend = np.concatenate(bends[domain])
            tightest = float(bend.max()) if len(bend) else math.nan
            out.append(DomainLengths(fold, domain, counts[domain], len(lengths), low, p5, median, p95, high, tightest))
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


def _groups_table(readings: Sequence[FoldReading], kind: str, total: bool) -> tuple[list[str], list[list[str]]]:
    """Per fold, a row per group (its name under `kind`): its pairs, their mean true length, per method its
    mean estimated length and the ratio to the true mean; with `total`, a last row per fold with every
    method's overall ratio."""
    methods = list(dict.fromkeys(m for r in readings for m in r.overall))
    header = ["Fold", kind, "pairs", "true mean (m)"] + [f"{m} (m, x true)" for m in methods]
    rows = []
    for r in readings:
        groups: list[Group] = list(r.quarters) if total else r.turns
        for g in groups:
            cells = [
                f"{g.estimated[m]:.2f} ({g.estimated[m] / g.true_mean:.2f}x)" if m in g.estimated else "–"
                for m in methods
            ]
            rows.append([r.fold, g.name, str(g.pairs), f"{g.true_mean:.2f}", *cells])
        if total:
            overall = [f"{r.overall[m]:.2f}x" if m in r.overall else "–" for m in methods]
            rows.append([r.fold, "all", str(sum(g.pairs for g in groups)), "", *overall])
    return header, rows


def reading_rows(readings: Sequence[FoldReading]) -> tuple[list[str], list[list[str]]]:
    """Per fold and quarter: the true length range and mean, then per method its mean estimated length and
    the ratio to the true mean; a last row per fold with every method's overall ratio."""
    return _groups_table(readings, "true length (m)", total=True)


def turns_rows(readings: Sequence[FoldReading]) -> tuple[list[str], list[list[str]]]:
    """Per fold and turn group: its pairs, their mean true length, per method its mean estimated length and
    the ratio to the true mean."""
    return _groups_table(readings, "pairs that are", total=False)


def tightest_turns(lengths: Sequence[DomainLengths]) -> dict[str, float]:
    """Per fold, the tightest curvature of any of its training pairs, every domain (nan: none turns)."""
    out: dict[str, float] = {}
    for d in lengths:
        if math.isfinite(d.tightest):
            out[d.fold] = max(out.get(d.fold, -math.inf), d.tightest)
    return out


def lengths_rows(lengths: Sequence[DomainLengths]) -> tuple[list[str], list[list[str]]]:
    header = [
        "Fold",
        "domain",
        "tables",
        "pairs",
        "shortest (m)",
        "p5 (m)",
        "median (m)",
        "p95 (m)",
        "longest (m)",
        "tightest turn (deg/m)",
    ]
    rows = [
        [d.fold, d.domain, str(d.tables), str(d.pairs)]
        + [f"{v:.2f}" for v in (d.low, d.p5, d.median, d.p95, d.high)]
        + [f"{d.tightest:.2f}" if math.isfinite(d.tightest) else "–"]
        for d in lengths
    ]
    return header, rows
