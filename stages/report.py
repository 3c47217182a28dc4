"""Write the report (the paper's tables and figures) from every evaluation: report.md, report.html, summary.json."""

from __future__ import annotations

import contextlib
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
    from wganvo import runtime

    runtime.prepare()  # before torch loads (reading the pretrained GANs' run ids)
    from wganvo import layout
    from wganvo.config import load_params
    from wganvo.evaluation import record
    from wganvo.evaluation.collect import collect, collect_cross, collect_seeds
    from wganvo.evaluation.history import gan_quality, pipeline_curves, sample_grids
    from wganvo.evaluation.report import ReportInputs, build_report
    from wganvo.fsutil import check_output

    check_output(out, folder=True)
    p = load_params(params)
    handle = None
    if track:
        uri, experiment_id = record.store(p.tracking.uri, p.tracking.experiment)
        handle = record.start_report_run(uri, experiment_id, folds=p.folds, runs=p.runs, source=p.data.source)
    with record.tracked(handle) if handle is not None else contextlib.nullcontext():
        seed = p.seeds[0]  # the tables', trajectories', samples' and curves' seed; the statistics use every seed
        results = collect(eval_dir, p.folds, p.runs, seed)
        seed_results = collect_seeds(eval_dir, p.folds, p.runs, p.seeds)
        samples = sample_grids(models, p.folds, seed) if models is not None else {}
        quality = gan_quality(models, p.folds, p.seeds) if models is not None else {}
        curves = pipeline_curves(handle.uri, models, p.folds, p.runs, seed) if models is not None and handle else {}
        cross, cross_gt = {}, {}
        if p.cross.sequences:  # the ground truth the cross baselines were scored against
            cross = collect_cross(eval_dir, p.folds, p.runs, p.cross.sequences, seed)
            first = p.folds[0]
            cross_gt = {s: layout.baselines_dir(eval_dir, first, s) / layout.GROUND_TRUTH for s in p.cross.sequences}
        inputs = ReportInputs(
            results,
            gt,
            p.report.title,
            p.data.source,
            samples=samples,
            curves=curves,
            cross=cross,
            cross_gt=cross_gt,
            cross_source=p.cross.root,
            seed=seed,
            seed_results=seed_results,
            quality=quality,
        )
        report = build_report(inputs, out)
        for check in report.learning:
            echo(
                f"learning check {check.fold}: wganvo_L_beta / constant_motion = {check.t_ratio:.2f} (t_rel), "
                f"{check.r_ratio:.2f} (r_rel): {check.verdict}"
            )
        for c in report.claim.get("t_rel", {}).get("comparisons", []):
            d, w = c["difference"], c["wilcoxon"]
            interval = (
                f"[{d['low']:.2f}, {d['high']:.2f}]"
                if d["low"] is not None
                else "no interval (" + str(d["reason"]) + ")"
            )
            p_text = f"Wilcoxon p {w['p']:.2g}" if w["p"] is not None else "no Wilcoxon p"
            mean = "n/a" if d["mean"] is None else f"{d['mean']:+.2f}"
            echo(
                f"{c['a']} - {c['b']}: t_rel {mean} points over {c['n_pairs']} (fold, seed) pairs, {interval}, {p_text}"
            )
        echo(f"{report.paths['report_html']}, {report.paths['report_md']}, {report.paths['summary']}")
        if handle is not None:
            record.log_report(handle, report.summary, list(report.paths.values()), list(report.figures.values()))
    if handle is not None:
        from wganvo import tracking

        url = tracking.ui_url(handle.experiment_id, "tags.scored = 'true'")
        echo(
            f"logged to MLflow run {handle.run_id} ({handle.uri}); compare the runs: "
            f"mlflow ui --backend-store-uri {handle.uri}, then open {url}"
        )
