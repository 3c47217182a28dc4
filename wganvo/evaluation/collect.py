"""Gather what the evaluate and baselines stages wrote, for the report.

It reads the evaluation and baselines folders of `wganvo.layout` (eval/XX/<run>/sN, eval/XX/baselines
and their cross/YY folders). The tables of the report are of one training seed (`collect`); the
statistics over seeds read every seed's evaluations (`collect_seeds`, `observations`).

Every method of every fold becomes a `MethodResult`: its metrics JSON (scoring.py shape), its
trajectory and its per-frame times. A missing file is a DataError naming it: the report never
silently leaves out a method it was asked for.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from wganvo.data.kitti import read_poses
from wganvo.errors import DataError
from wganvo.evaluation.baselines.sequence import METHODS as BASELINES
from wganvo.evaluation.stats import Observation
from wganvo.fsutil import read_json
from wganvo.layout import INFO, METRICS, TIMINGS, TRAJECTORY, baseline_trajectory, baselines_dir, evaluation_dir


@dataclass(frozen=True)
class MethodResult:
    method: str
    metrics: dict[str, Any]  # the metrics JSON of this method on this fold (numbers)
    trajectory_path: Path
    ms_per_frame: np.ndarray  # (F,) per-frame times; empty where the method has none
    info: dict[str, Any] = field(default_factory=dict)  # its info.json: sequence, reported alignment, ...

    @property
    def t_rel(self) -> float:
        """Headline t_rel in % (the method's reported alignment); nan when undefined."""
        return _number(self.metrics.get("t_rel"))

    @property
    def r_rel(self) -> float:
        return _number(self.metrics.get("r_rel"))

    @property
    def reported(self) -> str:
        return str(self.info.get("reported", "none"))

    def aligned(self, alignment: str) -> tuple[float, float]:
        """(t_rel, r_rel) of `unaligned`, `sim3` or `frame_scale` (nan where the metrics have no such block)."""
        block = self.metrics.get(alignment) or {}
        return _number(block.get("t_rel")), _number(block.get("r_rel"))

    def poses(self) -> np.ndarray:
        return read_poses(self.trajectory_path)


@dataclass(frozen=True)
class FoldResults:
    sequence: str
    methods: dict[str, MethodResult] = field(default_factory=dict)


def _number(value: Any) -> float:
    return float(value) if isinstance(value, int | float) and not isinstance(value, bool) else math.nan


def _ms(timings: dict[str, Any] | None) -> np.ndarray:
    if not timings:
        return np.zeros(0)
    return np.asarray(timings.get("ms_per_frame", []), np.float64)


def load_run(eval_dir: Path, fold: str, run: str, seed: int, cross: str | None = None) -> MethodResult:
    folder = evaluation_dir(eval_dir, fold, run, seed, cross)
    metrics = read_json(folder / METRICS)
    info = read_json(folder / INFO)
    timings = read_json(folder / TIMINGS) if (folder / TIMINGS).is_file() else None
    trajectory = folder / TRAJECTORY
    if not trajectory.is_file():
        raise DataError(f"{trajectory}: no such trajectory (run the evaluate stage of fold {fold}, {run}, seed {seed})")
    return MethodResult(run, metrics, trajectory, _ms(timings), info)


def load_baselines(eval_dir: Path, fold: str, cross: str | None = None) -> dict[str, MethodResult]:
    folder = baselines_dir(eval_dir, fold, cross)
    metrics = read_json(folder / METRICS)
    info = read_json(folder / INFO)
    timings = read_json(folder / TIMINGS) if (folder / TIMINGS).is_file() else {}
    out = {}
    for name in BASELINES:
        if name not in metrics:
            raise DataError(f"{folder / METRICS}: no {name} entry")
        trajectory = baseline_trajectory(folder, name)
        if not trajectory.is_file():
            raise DataError(f"{trajectory}: no such trajectory (run the baselines stage of fold {fold})")
        out[name] = MethodResult(name, metrics[name], trajectory, _ms(timings.get(name)), info.get(name, {}))
    return out


def collect(
    eval_dir: Path, folds: Sequence[str], runs: Sequence[str], seed: int, baselines: bool = True
) -> dict[str, FoldResults]:
    """{fold: FoldResults} with every run of training seed `seed` and (optionally) every baseline of every fold."""
    out = {}
    for fold in folds:
        methods = {run: load_run(eval_dir, fold, run, seed) for run in runs}
        if baselines:
            methods.update(load_baselines(eval_dir, fold))
        out[fold] = FoldResults(fold, methods)
    return out


def collect_seeds(
    eval_dir: Path, folds: Sequence[str], runs: Sequence[str], seeds: Sequence[int]
) -> dict[int, dict[str, FoldResults]]:
    """{seed: {fold: FoldResults}} of every training run of every seed (no baselines: they have no seed)."""
    return {int(seed): collect(eval_dir, folds, runs, int(seed), baselines=False) for seed in seeds}


def observations(seed_results: Mapping[int, Mapping[str, FoldResults]], metric: str = "t_rel") -> list[Observation]:
    """The headline `metric` (t_rel or r_rel) of every (fold, method, seed), for evaluation/stats.py;
    a value that is not finite stays in (stats leaves it out and counts it)."""
    out = []
    for seed, results in seed_results.items():
        for fold, res in results.items():
            for name, m in res.methods.items():
                out.append(Observation(fold, name, int(seed), getattr(m, metric)))
    return out


def collect_cross(
    eval_dir: Path, folds: Sequence[str], runs: Sequence[str], sequences: Sequence[str], seed: int
) -> dict[tuple[str, str], FoldResults]:
    """{(fold, cross sequence): FoldResults}: every model (of training seed `seed`) and baseline of every
    fold scored on every sequence of the cross-evaluation folder (eval/XX/<run>/sN/cross/YY,
    eval/XX/baselines/cross/YY)."""
    out = {}
    for fold in folds:
        for seq in sequences:
            methods = {run: load_run(eval_dir, fold, run, seed, seq) for run in runs}
            methods.update(load_baselines(eval_dir, fold, seq))
            out[(fold, seq)] = FoldResults(seq, methods)
    return out


def cross_summary(results: Mapping[tuple[str, str], FoldResults]) -> dict[str, Any]:
    """summary.json's "cross" entry: {fold: {cross sequence: {method: {"t_rel", "r_rel"}}}}."""
    out: dict[str, Any] = {}
    for (fold, seq), res in results.items():
        out.setdefault(fold, {})[seq] = {
            name: {"t_rel": _finite(m.t_rel), "r_rel": _finite(m.r_rel)} for name, m in res.methods.items()
        }
    return out


def summary(results: dict[str, FoldResults]) -> dict[str, Any]:
    """`reports/summary.json`: per fold and method the headline t_rel (%) and r_rel (deg/100m),
    unaligned except classical_mono (Sim(3)), and their arithmetic mean over the folds (null
    where any fold has none).

    {"folds": {"03": {"wganvo_L_beta": {"t_rel": 9.1, "r_rel": 3.2}, ...}}, "mean": {...}}
    """
    folds: dict[str, dict[str, dict[str, float | None]]] = {}
    for fold, res in results.items():
        folds[fold] = {name: {"t_rel": _finite(m.t_rel), "r_rel": _finite(m.r_rel)} for name, m in res.methods.items()}
    methods: list[str] = []
    for res in results.values():
        methods.extend(name for name in res.methods if name not in methods)
    mean = {}
    for name in methods:
        values = [res.methods[name] for res in results.values() if name in res.methods]
        mean[name] = {
            "t_rel": _finite(_mean([m.t_rel for m in values])),
            "r_rel": _finite(_mean([m.r_rel for m in values])),
        }
    return {"folds": folds, "mean": mean}


def _mean(values: list[float]) -> float:
    """The mean, or nan when a fold has no value (a mean over some folds would not compare)."""
    return float(np.mean(values)) if values and all(math.isfinite(v) for v in values) else math.nan


def _finite(value: float) -> float | None:
    return float(value) if math.isfinite(value) else None
