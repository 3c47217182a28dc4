"""Sample quality along a pretrain run: KID and pose plausibility of every generator snapshot (issue 22).

The gan_quality stage measures each snapshot of a pretrain run (models/snapshots.py) with
`plausibility.sample_quality`: the KID of its generated pairs against the fold's real training
pairs (the GAN's own data, the held-out sequence never among them) on the frozen critic trunk of
the Only-VO model of the same fold and seed (the yardstick, `kid.load_yardstick`), and the motion
that model's pose head reads from the generated pairs beside the training labels. Every snapshot
sees the same noise and the same real pairs (both seeded by the run's seed), so the numbers of one
run are comparable along it.

    quality.json   numbers only (DVC metrics): the last snapshot's (`last`), the labels' motion
                   summary (`labels`) and every snapshot's flat metrics (`snapshots`, by step)
    quality/       <metric>.csv (step, value) per metric, for `dvc plots`
    quality.png    KID +- its standard deviation over subsets vs the generator step

`quality_document` builds the JSON from the measurements, `write_quality` writes the three outputs
as a set (the JSON last: its presence says the others are complete).
"""

from __future__ import annotations

import os
from collections.abc import Callable, Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np
import torch

from wganvo.data.pairs import PairDataset
from wganvo.errors import DataError
from wganvo.evaluation.kid import FEATURE_LAYER
from wganvo.evaluation.plausibility import quality_metrics, sample_quality
from wganvo.fsutil import atomic_dir, atomic_paths, write_csv, write_json
from wganvo.models.critic import Critic
from wganvo.models.export import load_generator
from wganvo.models.generator import Generator

# The plausibility numbers the report shows beside the KID (quality_metrics' names).
SUMMARY = ("gen_t_norm_median", "gen_forward_fraction", "gen_rotation_deg_median", "vs_labels_ks_t_norm")
LABEL_KEYS = ("t_norm_median", "forward_fraction", "rotation_deg_median")
METRIC_PREFIX = "quality/"  # the metrics' names in the pretrain's MLflow run: quality/kid, ...


def open_snapshots(snapshots: Sequence[tuple[int, Path]], fold: str, seed: int) -> list[tuple[int, Generator]]:
    """(step, generator) of every snapshot, each file checked before any is measured: a snapshot that
    is not one, or of another fold or seed, or renamed, is one DataError line."""
    out = []
    for step, path in snapshots:
        generator, _, meta = load_generator(path)
        if meta.get("fold") != fold or (meta.get("seed") is not None and int(meta["seed"]) != seed):
            raise DataError(
                f"{path}: a snapshot of fold {meta.get('fold')!r} seed {meta.get('seed')!r}, expected fold "
                f"{fold!r} seed {seed}"
            )
        if meta.get("step") != step:
            raise DataError(f"{path}: its name says step {step}, the file step {meta.get('step')!r} (renamed?)")
        out.append((step, generator))
    return out


def measure_snapshots(
    generators: Sequence[tuple[int, Generator]],
    trunk: torch.nn.Module,
    pose_model: Critic,
    dataset: PairDataset,
    *,
    seed: int,
    pairs: int,
    subsets: int,
    subset_size: int,
    progress: Callable[[int], None] | None = None,
) -> list[dict[str, Any]]:
    """[{"step", "kid": KIDResult dict, "plausibility": ..., "metrics": quality_metrics}] per snapshot
    (`open_snapshots`), by step. The measurement's seed is the run's `seed`: every snapshot sees the
    same noise and the same real pairs."""
    out = []
    for step, generator in generators:
        q = sample_quality(generator, trunk, pose_model, dataset, pairs, seed, subsets, subset_size)
        out.append({"step": step, **q, "metrics": quality_metrics(q)})
        if progress is not None:
            progress(1)
    return out


def quality_document(measured: Sequence[Mapping[str, Any]]) -> dict[str, Any]:
    """quality.json (numbers only) of `measure_snapshots`' result (at least one snapshot)."""
    if not measured:
        raise ValueError("quality_document needs at least one measured snapshot")
    last = measured[-1]
    labels = last["plausibility"]["labels"]
    k = last["kid"]
    return {
        "last": {"step": last["step"], **last["metrics"], "kid_subset_mean": k["subset_mean"]},
        "labels": {key: labels[key] for key in LABEL_KEYS if key in labels},
        "sizes": {"generated": k["n_generated"], "real": k["n_real"], "features": k["features"]},
        "snapshots": {str(m["step"]): m["metrics"] for m in measured},
    }


def write_quality(
    json_path: str | os.PathLike[str],
    figure: str | os.PathLike[str] | None,
    curves: str | os.PathLike[str] | None,
    document: Mapping[str, Any],
    title: str = "",
) -> None:
    """The stage's outputs (module docstring), the curves folder first and quality.json last."""
    steps = sorted(int(s) for s in document["snapshots"])
    rows = [document["snapshots"][str(s)] for s in steps]
    if curves is not None:
        with atomic_dir(curves) as tmp:
            for key in sorted({k for r in rows for k in r}):
                have = [(s, r[key]) for s, r in zip(steps, rows, strict=True) if key in r]
                write_csv(tmp / f"{key}.csv", {"step": [s for s, _ in have], "value": [v for _, v in have]})
    targets: list[str | os.PathLike[str]] = [json_path] + ([figure] if figure is not None else [])
    with atomic_paths(targets) as temps:
        if figure is not None:
            plot_kid(temps[1], steps, [r["kid"] for r in rows], [r["kid_std"] for r in rows], title)
        write_json(temps[0], dict(document))


def plot_kid(path: Path, steps: Sequence[int], kid: Sequence[float], std: Sequence[float], title: str = "") -> Path:
    """KID +- its spread over subsets vs the generator step, as a PNG at `path`."""
    from wganvo.evaluation.plots import pyplot, save

    plt = pyplot()
    fig, ax = plt.subplots(figsize=(6.4, 3.8), dpi=110)
    x, y, e = np.asarray(steps), np.asarray(kid, float), np.asarray(std, float)
    ax.errorbar(x, y, yerr=e, marker="o", ms=4, lw=1.4, capsize=3, color="tab:blue", label="KID (+- sd over subsets)")
    ax.axhline(0.0, color="black", lw=0.8, ls="--", label="same distribution (0)")
    ax.set_xlabel("generator step")
    ax.set_ylabel("KID (standardised features)")
    ax.set_title(title or "KID of generated vs real training pairs, Only-VO trunk features", fontsize=9)
    ax.grid(True, alpha=0.3)
    ax.legend(loc="best", fontsize=8)
    fig.tight_layout()
    return save(fig, path)


def mlflow_metrics(measured: Sequence[Mapping[str, Any]]) -> list[tuple[int, dict[str, float]]]:
    """(generator step, {quality/<metric>: value}) per snapshot: what the pretrain's MLflow run gets."""
    return [(int(m["step"]), {METRIC_PREFIX + k: float(v) for k, v in m["metrics"].items()}) for m in measured]


def yardstick_tags(path: str | os.PathLike[str], meta: Mapping[str, Any]) -> dict[str, str]:
    """The tags naming the network that measured the KID (set on the pretrain's MLflow run)."""
    return {
        "quality.yardstick": str(path),
        "quality.yardstick_run": str(meta.get("run")),
        "quality.yardstick_run_id": str(meta.get("mlflow_run_id")),
        "quality.yardstick_step": str(meta.get("step")),
        "quality.feature_layer": FEATURE_LAYER,
    }


class RunMetrics:
    """A finished pretrain's MLflow run, given the quality metrics of its snapshots afterwards.

    The run keeps its status (the training's record); only metrics at the snapshots' steps and the
    yardstick's tags are added. A value already logged at that step (the stage run again on the same
    snapshots and yardstick: the same numbers) is not logged twice, so every metric's history holds one
    entry per snapshot; a different value (another yardstick) is added beside it, and the tags name
    the latest yardstick.
    """

    def __init__(self, uri: str, run_id: str, experiment_id: str):
        from wganvo.tracking import TrackedRun

        self.run = TrackedRun(uri, run_id, experiment_id)
        self._client = self.run._client

    def log_new(self, per_step: Sequence[tuple[int, Mapping[str, float]]], tags: Mapping[str, str]) -> int:
        """Log the (step, metrics) not yet in the run, set `tags`; returns how many values were logged."""
        from wganvo.tracking import mlflow_key

        keys = {k for _, metrics in per_step for k in metrics}
        have = {
            k: {(m.step, m.value) for m in self._client.get_metric_history(self.run.run_id, mlflow_key(k))}
            for k in keys
        }
        n = 0
        for step, metrics in per_step:
            new = {k: v for k, v in metrics.items() if (step, float(v)) not in have[k]}
            if new:
                self.run.log_metrics(new, step)
                n += len(new)
        self.run.flush()
        self.run.set_tags(tags)
        return n
