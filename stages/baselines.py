"""Run the baselines (constant motion, classical mono and stereo VO) on a held-out sequence and score them.

dvc.yaml runs it once per fold (stage baselines) and, with --sequence SEQ, once per fold and sequence
of cross.sequences (stage cross_baselines: --raw is the cross_data stage's data/cross/raw/SEQ; constant
motion comes from the fold's training tables, classical VO runs on that folder's own images, SIFT
detected there).
"""

from __future__ import annotations

import contextlib
from pathlib import Path
from typing import Annotated

import typer

from stages._common import ParamsOption, check_ids, echo, progress_bar, stage


@stage
def main(
    raw: Annotated[Path, typer.Option("--raw", help="KITTI odometry folder (sequences/, poses/)")],
    frames: Annotated[Path, typer.Option("--frames", help="folder of the frames tables (XX.arrow, XXm.arrow)")],
    fold: Annotated[str, typer.Option("--fold", help="held-out sequence id, e.g. 03")],
    out: Annotated[Path, typer.Option("--out", help="output folder, e.g. eval/03/baselines")],
    features: Annotated[
        Path | None,
        typer.Option("--features", help="the scored sequence's features tables (data/features/XX); none: detect"),
    ] = None,
    params: ParamsOption = Path("params.yaml"),
    track: Annotated[bool, typer.Option("--track/--no-track", help="log to MLflow")] = True,
    sequence: Annotated[
        str | None,
        typer.Option("--sequence", help="cross evaluation: score this sequence of --raw (default: the fold)"),
    ] = None,
) -> None:
    check_ids(fold=fold, sequence=sequence)
    import time

    from wganvo.config import config_hash, flatten, load_params, to_dict
    from wganvo.data.features import DetectOptions
    from wganvo.evaluation import record
    from wganvo.evaluation.baselines.fold import progress_units, run_fold_baselines, write_fold_outputs
    from wganvo.fsutil import check_output

    check_output(out, folder=True)  # before the baselines run over the sequence
    p = load_params(params)
    cfg = p.baselines
    scored = fold if sequence is None else sequence
    steps = progress_units(raw, scored)
    handles = {}
    params_hash = config_hash(
        {"sequences": list(p.labelled), "features": to_dict(p.features), "baselines": to_dict(cfg)}
    )
    if track:
        from wganvo.evaluation.baselines.sequence import METHODS

        uri, experiment_id = record.store(p.tracking.uri, p.tracking.experiment)
        handles = record.start_baseline_runs(
            uri, experiment_id, fold=fold, methods=METHODS, params_hash=params_hash, cross=sequence
        )
    start = time.perf_counter()
    with contextlib.ExitStack() as stack:
        for handle in handles.values():  # each ended FINISHED, or FAILED if the stage fails
            stack.enter_context(record.tracked(handle))
        label = f"baselines {fold}" + (f" on {sequence}" if sequence else "")
        with progress_bar(label, steps, "steps") as advance:
            found = features or DetectOptions(p.features.features, p.features.precise_upscale)
            result = run_fold_baselines(raw, frames, p.labelled, fold, cfg, found, advance, scored=sequence)
        paths = write_fold_outputs(out, result)
        metrics = result.metrics()
        for name, m in metrics.items():
            counts = m["counts"]
            fails = f", {counts['failures']} failure frames" if "failures" in counts else ""
            echo(
                f"{scored} {name} ({m['reported']}): t_rel {_fmt(m['t_rel'])} %, r_rel {_fmt(m['r_rel'])} deg/100m"
                f"{fails}, {counts['frames']} frames"
            )
        echo(f"{out}: baselines of sequence {scored} in {time.perf_counter() - start:.0f} s")
        for name, handle in handles.items():
            files = {k: f for k, f in paths.items() if k.endswith(name) or k in ("trajectory_plot", "metrics")}
            record.log_evaluation(handle, metrics[name], files, params=flatten(cfg, "baselines"))


def _fmt(value: float | None) -> str:
    return "n/a" if value is None else f"{value:.2f}"
