"""Evaluations into MLflow: each evaluation, baseline and report is a run of its own.

Every call goes through `wganvo.tracking` (the one module that talks to MLflow). Runs are named
`<fold>/<method>` (tracking.run_name) and tagged stage, fold, variant, loss and method, so the
UI's filters and Group by find them; each is opened when its stage starts and ended when it ends,
so its duration is the stage's real wall time.

- An evaluation (`03/wganvo_L_beta/evaluate`) is a run linked to the finetune run that trained
  the model (named by `models/finetune/XX/<run>/mlflow_run.json`): tagged `training_run_id`, its
  description links to it, and the held-out frames table and the logged model are its inputs. A
  training run is never written by a later stage: a DVC experiment that only changes evaluation
  adds evaluation runs of its own.
- Each baseline of a fold is a run (`03/classical_mono`, ...), tagged `variant=baseline`, opened
  when the baselines stage starts (they run together) and ended when it ends.
- Evaluations and baselines are tagged `scored=true` and are not nested: `tags.scored = 'true'`
  lists every scored method of every fold side by side, ready for Group by fold and Compare.
- The report is a run `report` with the headline metrics of summary.json.
Metric keys: the headline `t_rel`, `r_rel` (% and deg/100m, the method's reported alignment) and
the flattened rest (`unaligned.t_rel`, `sim3.ate`, `timing.ms_mean`, ...).
"""

from __future__ import annotations

import contextlib
from collections.abc import Iterator, Mapping, Sequence
from pathlib import Path
from typing import Any

from wganvo import tracking
from wganvo.config import config_hash
from wganvo.runs import parse_run
from wganvo.timings import process_times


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


@contextlib.contextmanager
def tracked(handle: tracking.TrackedRun) -> Iterator[tracking.TrackedRun]:
    """End the run FINISHED when the block completes, FAILED (KILLED on Ctrl-C) when it raises."""
    try:
        yield handle
    except BaseException as e:
        with contextlib.suppress(Exception):  # never hide the stage's error behind a tracking one
            handle.end("KILLED" if isinstance(e, KeyboardInterrupt) else "FAILED")
        raise
    log_stage_times(handle)
    handle.end("FINISHED")


def log_stage_times(handle: tracking.TrackedRun) -> None:
    """The stage process's wall and CPU time so far (start-up included) as the run's metrics."""
    wall, cpu = process_times()
    handle.log_metrics({"stage.wall_seconds": wall, "stage.cpu_seconds": cpu}, step=0)


def start_evaluation_run(
    run_info: Path,
    uri: str,
    experiment_id: str,
    *,
    fold: str,
    run: str,
    params_hash: str,
    cross: str | None = None,
    seed: int | None = None,
) -> tracking.TrackedRun:
    """A new evaluation run, a child of the finetune run `run_info` (mlflow_run.json) names.

    Where that run is not in the store (a model pulled from a DVC remote onto a machine with
    another store), the evaluation stands alone, still tagged with its training run's id.
    """
    info = tracking.read_run_info(run_info)
    spec = parse_run(run, "--run")
    tags = tracking.run_tags(
        stage="evaluate",
        fold=fold,
        variant=spec.variant,
        loss=spec.loss,
        method=run,
        params_hash=params_hash,
        seed=seed,
    )
    tags["training_run_id"] = info["run_id"]
    if info.get("model_uri"):
        tags["model_uri"] = info["model_uri"]
    tags.update(_cross_tags(cross))
    scored = f"held-out sequence {fold}" if cross is None else f"sequence {cross} of the cross-evaluation folder"
    if tracking.run_exists(uri, info["run_id"]):
        tags["mlflow.note.content"] = (
            f"Evaluation of the model trained by run [{tracking.run_name(fold, run, seed=seed)}]"
            f"(#/experiments/{experiment_id}/runs/{info['run_id']}) on {scored}."
        )
    tracking.finish_stale_runs(uri, experiment_id, {k: tags[k] for k in _STALE_KEYS if k in tags})
    name = tracking.run_name(fold, run, "evaluate" if cross is None else f"cross-{cross}", seed=seed)
    handle = tracking.start_run(uri, experiment_id, name, tags)
    if info.get("model_uri"):
        handle.log_model_input(info["model_uri"])
    return handle


def start_baseline_runs(
    uri: str, experiment_id: str, *, fold: str, methods: Sequence[str], params_hash: str, cross: str | None = None
) -> dict[str, tracking.TrackedRun]:
    """A run per baseline method of a fold, opened when the baselines stage starts; `cross`: the
    sequence of the cross-evaluation folder they score (runs `03/classical_mono/cross-00`)."""
    out = {}
    for method in methods:
        tags = tracking.run_tags(
            stage="baselines", fold=fold, variant="baseline", loss="none", method=method, params_hash=params_hash
        )
        tags.update(_cross_tags(cross))
        tracking.finish_stale_runs(uri, experiment_id, {k: tags[k] for k in _STALE_KEYS if k in tags})
        name = tracking.run_name(fold, method, None if cross is None else f"cross-{cross}")
        out[method] = tracking.start_run(uri, experiment_id, name, tags)
    return out


_STALE_KEYS = ("stage", "fold", "method", "seed", "dvc_exp", "scored_sequence")


def _cross_tags(cross: str | None) -> dict[str, str]:
    """`scored` for the side-by-side view of a fold's methods; a cross evaluation is tagged apart."""
    if cross is None:
        return {"scored": "true", "scored_sequence": "held-out"}
    return {"scored": "cross", "scored_sequence": cross}


SIZE_KEYS = ("frames", "counts.frames")  # logged as params (log_evaluation)


def log_evaluation(
    handle: tracking.TrackedRun,
    metrics: Mapping[str, Any],
    files: Mapping[str, Path],
    artifact_dir: str = "evaluation",
    params: Mapping[str, Any] | None = None,
) -> None:
    """Log `metrics` (step 0), `params` (dotted keys) and every file (under `artifact_dir/`).

    How many frames were scored (`frames`, `counts.frames`) describes the input, not the result: it
    goes with the params, so that the metric MLflow's compare view plots by default (the first one the
    runs share) is a score, not `frames`.
    """
    scores = numeric_metrics(metrics)
    sizes = {k: int(scores.pop(k)) for k in SIZE_KEYS if k in scores}
    if params or sizes:
        handle.log_params({**(params or {}), **sizes})
    handle.log_metrics(scores, step=0)
    for path in files.values():
        sub = artifact_dir if Path(path).parent.name != "plots" else f"{artifact_dir}/plots"
        handle.log_artifact(path, sub)
    handle.flush()


def start_report_run(
    uri: str, experiment_id: str, *, folds: Sequence[str], runs: Sequence[str], source: str
) -> tracking.TrackedRun:
    """The report's own run, opened when the report stage starts."""
    tags = tracking.run_tags(
        stage="report",
        fold="all",
        variant="report",
        loss="none",
        method="report",
        params_hash=config_hash({"folds": list(folds), "runs": list(runs), "source": source}),
    )
    tracking.finish_stale_runs(uri, experiment_id, {k: tags[k] for k in ("stage", "dvc_exp")})
    handle = tracking.start_run(uri, experiment_id, "report", tags)
    handle.log_params({"folds": list(folds), "runs": list(runs), "data.source": source})
    return handle


def log_report(
    handle: tracking.TrackedRun, summary: Mapping[str, Any], files: Sequence[Path], figures: Sequence[Path]
) -> None:
    """The headline metrics of summary.json, the report and its figures."""
    handle.log_metrics(numeric_metrics(summary), step=0)
    for path in files:
        handle.log_artifact(path, "report")
    for path in figures:
        handle.log_artifact(path, "report/figures")
    handle.flush()
