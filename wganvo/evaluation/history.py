"""Training curves for the report, read back from the MLflow runs the training stages logged.

Read-only: the runs are found by id (the finetune runs' `mlflow_run.json`, the pretrain run's id in
`gan.pt`'s meta), and every metric logged at more than one step becomes a curve. Evaluation
metrics (one value, step 0) and bookkeeping (`train_seconds`) are left out. This is the one place
outside `wganvo.tracking` that reads MLflow, and only through `tracking`'s client.
"""

from __future__ import annotations

from collections.abc import Mapping
from pathlib import Path

import numpy as np

from wganvo import tracking

SKIP = ("train_seconds", "iterations_per_s")  # bookkeeping, not learning


def run_curves(uri: str, run_id: str) -> dict[str, tuple[np.ndarray, np.ndarray]]:
    """{metric: (steps, values)} of every metric of the run logged at two or more steps."""
    client = tracking._client(uri)
    run = client.get_run(run_id)
    out = {}
    for key in sorted(run.data.metrics):
        if key in SKIP or "." in key:
            continue
        history = client.get_metric_history(run_id, key)
        if len(history) < 2:
            continue
        history = sorted(history, key=lambda m: (m.step, m.timestamp))
        steps = np.array([m.step for m in history], np.int64)
        values = np.array([m.value for m in history], np.float64)
        out[key] = (steps, values)
    return out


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
