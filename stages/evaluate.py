"""Evaluate a trained pose model on its held-out sequence: trajectory, KITTI scores, timings, plots.

dvc.yaml runs it once per fold, run and seed (stage evaluate, on data/frames/XX.arrow) and, with
--cross SEQ, once more per sequence of cross.sequences (stage cross_evaluate: --frames is that
sequence of cross.root as the cross_data stage prepared it, data/cross/frames/SEQ.arrow; the output
goes to eval/XX/<run>/sN/cross/SEQ). With --mlflow-run the evaluation is an MLflow run of its own,
a child of the finetune run.
"""

from __future__ import annotations

import contextlib
from pathlib import Path
from typing import Annotated

import typer

from stages._common import ParamsOption, check_ids, check_options, echo, progress_bar, stage


@stage
def main(
    model: Annotated[Path, typer.Option("--model", help="exported pose model (models/finetune/XX/<run>/model.pt)")],
    frames: Annotated[Path, typer.Option("--frames", help="held-out frames table (data/frames/XX.arrow)")],
    out: Annotated[Path, typer.Option("--out", help="output folder, e.g. eval/03/wganvo_L_beta")],
    fold: Annotated[str, typer.Option("--fold", help="held-out sequence id, e.g. 03")],
    run: Annotated[str, typer.Option("--run", help="finetune run name, e.g. wganvo_L_beta")],
    mlflow_run: Annotated[
        Path | None, typer.Option("--mlflow-run", help="mlflow_run.json of the finetune run (the evaluation's parent)")
    ] = None,
    params: ParamsOption = Path("params.yaml"),
    device: Annotated[
        str | None, typer.Option("--device", help="auto, cpu or cuda (default: params train.device)")
    ] = None,
    cross: Annotated[
        str | None, typer.Option("--cross", help="cross evaluation: --frames holds this sequence of another dataset")
    ] = None,
    seed: Annotated[
        int | None, typer.Option("--seed", help="the model's training seed (checked against the model; MLflow tag)")
    ] = None,
) -> None:
    check_ids(fold=fold, run=run, cross=cross)
    check_options(device)
    import time

    from wganvo import runtime
    from wganvo.config import config_hash, flatten, load_params, replace, to_dict
    from wganvo.fsutil import check_output

    check_output(out, folder=True)  # before the model runs over the sequence

    p = load_params(params)
    threads = runtime.prepare(p.train.portable, p.train.threads)  # before torch: the kernels of training
    import torch

    if threads:
        torch.set_num_threads(threads)
    from wganvo.data.identity import table_identity
    from wganvo.device import resolve_device
    from wganvo.errors import DataError
    from wganvo.evaluation import record
    from wganvo.evaluation.evaluate import evaluate_model, open_evaluation, write_outputs

    cfg = p.evaluate
    torch_device = resolve_device(replace(p.train, device=device).device)
    critic, meta, table = open_evaluation(model, frames, fold, torch_device, cross)
    trained_seed = meta.get("seed")
    if seed is not None and trained_seed is not None and int(trained_seed) != seed:
        raise DataError(f"{model}: trained with seed {trained_seed}, but --seed is {seed}")
    seed = seed if seed is not None else (None if trained_seed is None else int(trained_seed))
    handle = None
    if mlflow_run is not None:
        uri, experiment_id = record.store(p.tracking.uri, p.tracking.experiment)
        handle = record.start_evaluation_run(
            mlflow_run,
            uri,
            experiment_id,
            fold=fold,
            run=run,
            params_hash=config_hash(to_dict(cfg)),
            cross=cross,
            seed=seed,
        )
        handle.log_datasets([table_identity(table)], "evaluation")
    start = time.perf_counter()
    scored = fold if cross is None else cross
    with record.tracked(handle) if handle is not None else contextlib.nullcontext():
        with progress_bar(
            f"evaluate {fold} {run}" + (f" on {cross}" if cross else ""), len(table) - 1, "pairs"
        ) as advance:
            ev = evaluate_model(critic, table.images, table.poses, scored, run, cfg, torch_device, progress=advance)
        ids = {"fold": fold, "run": run, "model": str(model)} | ({"cross": cross} if cross else {})
        ids |= {"seed": seed} if seed is not None else {}
        paths = write_outputs(out, ev, extra=ids)
        m = ev.metrics()
        echo(
            f"{scored} {run}: t_rel {_fmt(m['t_rel'])} %, r_rel {_fmt(m['r_rel'])} deg/100m (unaligned); "
            f"Sim(3): t_rel {_fmt(m['sim3']['t_rel'])} %, r_rel {_fmt(m['sim3']['r_rel'])} deg/100m; "
            f"{m['timing']['ms_mean']:.2f} ms/frame, {m['timing']['throughput_fps']:.0f} pairs/s at batch "
            f"{cfg.throughput_batch} on {ev.device} ({time.perf_counter() - start:.0f} s)"
        )
        if handle is not None:
            record.log_evaluation(handle, ev.metrics({"fold": fold}), paths, params=flatten(cfg, "evaluate"))
    if handle is not None:
        echo(f"logged to MLflow run {handle.run_id} ({handle.uri})")


def _fmt(value: float | None) -> str:
    return "n/a" if value is None else f"{value:.2f}"
