"""Write the report (the paper's tables and figures) from every evaluation: report.md, report.html, summary.json."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated

import typer

from stages._common import ParamsOption, echo, stage


@stage
def main(
    eval_dir: Annotated[Path, typer.Option("--eval", help="evaluations folder (eval/XX/<run>, eval/XX/baselines)")],
    gt: Annotated[Path, typer.Option("--gt", help="ground-truth poses folder (data/raw/poses)")],
    out: Annotated[Path, typer.Option("--out", help="output folder (reports)")],
    models: Annotated[
        Path | None, typer.Option("--models", help="models folder: sample grids and training runs (models)")
    ] = None,
    params: ParamsOption = Path("params.yaml"),
    track: Annotated[bool, typer.Option("--track/--no-track", help="log to a summary MLflow run")] = True,
) -> None:
    from wganvo.config import load_section
    from wganvo.evaluation.collect import collect
    from wganvo.evaluation.report import ReportInputs, build_report

    folds = load_section("train", params).folds
    runs = load_section("finetune", params).runs
    data = load_section("data", params)
    report_cfg = load_section("report", params)
    tracking_cfg = load_section("tracking", params)
    results = collect(eval_dir, folds, runs)

    samples, curves = {}, {}
    uri = experiment_id = None
    if track:
        from wganvo.evaluation import record

        uri, experiment_id = record.store(tracking_cfg.uri, tracking_cfg.experiment)
    if models is not None:
        samples = {f: models / "pretrain" / f / "samples.png" for f in folds}
        samples = {f: p for f, p in samples.items() if p.is_file()}
        if uri is not None:
            curves = _curves(uri, models, folds, runs)
    inputs = ReportInputs(results, gt, report_cfg.title, data.source, samples, curves)
    report = build_report(inputs, out)
    for check in report.learning:
        echo(
            f"learning check {check.fold}: wganvo_L_beta / constant_motion = {check.t_ratio:.2f} (t_rel), "
            f"{check.r_ratio:.2f} (r_rel): {check.verdict}"
        )
    echo(f"{report.paths['report_html']}, {report.paths['report_md']}, {report.paths['summary']}")
    if uri is None:
        return
    from wganvo import tracking
    from wganvo.config import config_hash
    from wganvo.evaluation.record import numeric_metrics

    tags = tracking.run_tags(
        stage="report", fold="all", variant="report", loss="none", run="report",
        params_hash=config_hash({"folds": list(folds), "runs": list(runs), "source": data.source}),
    )  # fmt: skip
    handle = tracking.start_run(uri, experiment_id, "report", tags)
    handle.log_params({"folds": list(folds), "runs": list(runs), "data.source": data.source})
    handle.log_metrics(numeric_metrics(report.summary), step=0)
    for path in report.paths.values():
        handle.log_artifact(path, "report")
    for path in report.figures.values():
        handle.log_artifact(path, "report/figures")
    handle.end()
    echo(f"logged to MLflow run {handle.run_id} ({uri})")


def _curves(uri: str, models: Path, folds, runs) -> dict:
    from wganvo import tracking
    from wganvo.evaluation.history import fold_curves, pretrain_run_id

    out = {}
    for fold in folds:
        ids = {"pretrain": pretrain_run_id(models / "pretrain" / fold / "gan.pt")}
        for run in runs:
            info = models / "finetune" / fold / run / "mlflow_run.json"
            if info.is_file():
                ids[run] = tracking.read_run_info(info)["run_id"]
        curves = fold_curves(uri, ids)
        if curves:
            out[fold] = curves
    return out
