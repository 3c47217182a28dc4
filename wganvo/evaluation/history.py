"""Training curves for the report, read back from the MLflow runs the training stages logged.

Read-only: the runs are found by id (the finetune runs' `mlflow_run.json`, the pretrain run's id in
`gan.pt`'s meta), and every metric logged at more than one step becomes a curve. Evaluation
metrics (one value, step 0), bookkeeping (`train_seconds`) and system metrics are left out. MLflow is read
through `wganvo.tracking` only.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from pathlib import Path

import numpy as np

from wganvo import layout, tracking

SKIP = ("train_seconds", "iterations_per_s")  # bookkeeping, not learning
SYSTEM = "system/"  # MLflow's system metrics (CPU, memory, disk, network): in the MLflow UI, not the report
QUALITY = "quality/"  # the gan_quality stage's metrics in a pretrain run: the report shows them apart


def run_curves(uri: str, run_id: str) -> dict[str, tuple[np.ndarray, np.ndarray]]:
    """{metric: (steps, values)} of the run's learning curves (bookkeeping and evaluation left out)."""
    curves = tracking.metric_curves(uri, run_id)
    return {k: v for k, v in curves.items() if k not in SKIP and "." not in k and not k.startswith((SYSTEM, QUALITY))}


def fold_curves(uri: str, run_ids: Mapping[str, str | None]) -> dict[str, dict[str, tuple[np.ndarray, np.ndarray]]]:
    """{run name: curves} for the given {run name: MLflow run id}; runs not in the store are skipped."""
    out = {}
    for name, run_id in run_ids.items():
        if not run_id:
            continue
        try:
            curves = run_curves(uri, run_id)
        except Exception:  # not in this store (a model pulled from a DVC remote, a wiped mlflow.db)
            continue
        if curves:
            out[name] = curves
    return out


def pretrain_run_id(gan_path: Path) -> str | None:
    """The MLflow run id recorded in a pretrained GAN's meta, if any."""
    from wganvo.models import load_gan

    if not Path(gan_path).is_file():
        return None
    *_, meta = load_gan(gan_path)
    run_id = meta.get("mlflow_run_id")
    return str(run_id) if run_id else None


def pipeline_curves(uri: str, models: Path, folds: Sequence[str], runs: Sequence[str], seed: int) -> dict[str, dict]:
    """{fold: {run: curves}} of the pipeline's `models/` folder (wganvo.layout) for training seed
    `seed`: the pretrain run of the fold's gan.pt and each finetune run of its mlflow_run.json."""
    out = {}
    for fold in folds:
        ids = {"pretrain": pretrain_run_id(layout.gan(models, fold, seed))}
        for run in runs:
            info = layout.run_info(models, fold, run, seed)
            if info.is_file():
                ids[run] = tracking.read_run_info(info)["run_id"]
        curves = fold_curves(uri, ids)
        if curves:
            out[fold] = curves
    return out


def sample_grids(models: Path, folds: Sequence[str], seed: int) -> dict[str, Path]:
    """{fold: the fold's samples.png} of training seed `seed`, for the folds whose pretraining wrote one."""
    grids = {f: layout.samples(models, f, seed) for f in folds}
    return {f: p for f, p in grids.items() if p.is_file()}


def gan_quality(models: Path, folds: Sequence[str], seeds: Sequence[int]) -> dict[str, dict[int, dict]]:
    """{fold: {seed: quality.json}} of the pretrain runs the gan_quality stage measured (the others left
    out); a quality.json without the numbers the report shows is a DataError naming it."""
    from wganvo.errors import DataError
    from wganvo.fsutil import read_json

    out: dict[str, dict[int, dict]] = {}
    for fold in folds:
        for seed in seeds:
            path = layout.quality(models, fold, seed)
            if not path.is_file():
                continue
            doc = read_json(path)
            good = isinstance(doc, dict) and all(isinstance(doc.get(k), dict) for k in ("last", "snapshots"))
            if not good or "kid" not in doc["last"]:
                raise DataError(f"{path}: expected the gan_quality stage's 'last' and 'snapshots' (run it again)")
            out.setdefault(fold, {})[int(seed)] = doc
    return out
