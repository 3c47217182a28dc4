"""Evaluations into MLflow: metrics, plots and trajectories logged to the run of a fold and method.

Every call goes through `wganvo.tracking` (the one module that talks to MLflow).
- A WGANVO variant's evaluation is logged into its finetune run (one run holds training and
  evaluation), reopened by the id in `models/finetune/XX/<run>/mlflow_run.json`. Where that run
  is not in the store (a model pulled from a DVC remote onto a machine with another store), a
  new run is created with the same fold/variant/loss/run tags and `training_run_id`, so the MLflow
  UI still filters and groups them together.
- Each baseline of each fold gets a run of its own, tagged `variant=baseline`, `stage=baselines`.
Metric keys: the headline `t_rel`, `r_rel` (% and deg/100m, the method's reported alignment) and
the flattened rest (`unaligned.t_rel`, `sim3.ate`, `timing.ms_mean`, ...).
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

from wganvo import tracking
from wganvo.config import config_hash
from wganvo.runs import parse_run


def numeric_metrics(metrics: Mapping[str, Any], prefix: str = "") -> dict[str, float]:
    """Flatten a metrics dict to `a.b` keys, keeping finite numbers only (MLflow metrics are floats)."""
    out: dict[str, float] = {}
    for key, value in metrics.items():
        name = f"{prefix}{key}"
        if isinstance(value, Mapping):
            out.update(numeric_metrics(value, name + "."))
        elif isinstance(value, bool):
            continue
        elif isinstance(value, int | float) and value == value and abs(value) != float("inf"):
            out[name] = float(value)
    return out


def store(configured_uri: str, experiment: str) -> tuple[str, str]:
    """(tracking URI, experiment id) of the project's store, created if needed."""
    uri = tracking.tracking_uri(configured=configured_uri)
    return uri, tracking.init_store(uri, experiment)


def open_training_run(
    run_info: Path, uri: str, experiment_id: str, *, fold: str, run: str, params_hash: str
) -> tracking.TrackedRun:
    """The finetune run named by `run_info` (mlflow_run.json), or a new run linked to it by tags."""
    info = tracking.read_run_info(run_info)
    spec = parse_run(run, "--run")
    variant, loss = spec.variant, spec.loss
    identity = {"fold": fold, "run": run, "variant": variant, "loss": loss, "evaluated": "true"}
    handle = tracking.start_run(uri, experiment_id, f"{run} fold {fold}", identity, resume_run_id=info["run_id"])
    if handle.run_id != info["run_id"]:
        tags = tracking.run_tags(
            stage="evaluate", fold=fold, variant=variant, loss=loss, run=run, params_hash=params_hash
        )
        handle.set_tags({**tags, "training_run_id": info["run_id"], "evaluated": "true"})
    return handle


def start_baseline_run(
    uri: str, experiment_id: str, *, fold: str, method: str, params_hash: str
) -> tracking.TrackedRun:
    tags = tracking.run_tags(
        stage="baselines", fold=fold, variant="baseline", loss="none", run=method, params_hash=params_hash
    )
    return tracking.start_run(uri, experiment_id, f"{method} fold {fold}", {**tags, "evaluated": "true"})


def log_evaluation(
    handle: tracking.TrackedRun,
    metrics: Mapping[str, Any],
    files: Mapping[str, Path],
    artifact_dir: str = "evaluation",
    params: Mapping[str, Any] | None = None,
) -> None:
    """Log `metrics` (step 0), `params` (dotted keys) and every file (under `artifact_dir/`); end the run."""
    if params:
        handle.log_params(params)
    handle.log_metrics(numeric_metrics(metrics), step=0)
    for path in files.values():
        sub = artifact_dir if Path(path).parent.name != "plots" else f"{artifact_dir}/plots"
        handle.log_artifact(path, sub)
    handle.end()


def log_report(
    uri: str, experiment_id: str, summary: Mapping[str, Any], files: Sequence[Path], figures: Sequence[Path],
    *, folds: Sequence[str], runs: Sequence[str], source: str,
) -> tracking.TrackedRun:  # fmt: skip
    """The report's own run: the headline metrics of summary.json, the report and its figures."""
    tags = tracking.run_tags(
        stage="report", fold="all", variant="report", loss="none", run="report",
        params_hash=config_hash({"folds": list(folds), "runs": list(runs), "source": source}),
    )  # fmt: skip
    handle = tracking.start_run(uri, experiment_id, "report", tags)
    handle.log_params({"folds": list(folds), "runs": list(runs), "data.source": source})
    handle.log_metrics(numeric_metrics(summary), step=0)
    for path in files:
        handle.log_artifact(path, "report")
    for path in figures:
        handle.log_artifact(path, "report/figures")
    handle.end()
    return handle
