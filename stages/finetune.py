"""Train one <variant>_<loss> pose run of a held-out fold: the pose model and its MLflow run record.

Runs: wganvo_L_beta / wganvo_L_p (from the pretrained critic), only_vo_L_beta (from scratch, no
adversarial training), simultaneous_L_beta (adversarial and pose losses in the same step).
Resumes from the newest checkpoint in --checkpoints written with the same config. Runs unchanged
under `torchrun --nproc-per-node N -m stages.cli finetune ...` (DDP; rank 0 logs and writes).
"""

from __future__ import annotations

from pathlib import Path
from typing import Annotated

import typer

from stages._common import ParamsOption, check_ids, echo, stage
from stages._training import DeviceOption, FreshOption, ResumeOption, SeedOption, is_main_rank, lazy_progress


@stage
def main(
    fold: Annotated[str, typer.Option("--fold", help="held-out sequence id, e.g. 03")],
    run: Annotated[str, typer.Option("--run", help="<variant>_<loss>, e.g. wganvo_L_beta")],
    frames: Annotated[Path, typer.Option("--frames", help="folder of frames tables (XX.arrow, XXm.arrow)")],
    model: Annotated[Path, typer.Option("--model", help="output: the exported pose model, e.g. model.pt")],
    run_info: Annotated[Path, typer.Option("--run-info", help="output: mlflow_run.json (the MLflow run)")],
    checkpoints: Annotated[Path, typer.Option("--checkpoints", help="folder of this run's checkpoints")],
    points: Annotated[
        Path | None, typer.Option("--points", help="folder of points tables (needed by L_p runs)")
    ] = None,
    pretrained: Annotated[
        Path | None, typer.Option("--pretrained", help="the pretrain stage's gan.pt (needed by wganvo runs)")
    ] = None,
    curves: Annotated[
        Path | None, typer.Option("--curves", help="output: folder of training curves, <metric>.csv (DVC plots)")
    ] = None,
    params: ParamsOption = Path("params.yaml"),
    iterations: Annotated[
        int | None, typer.Option("--iterations", help="steps of this run (overrides finetune.iterations.<run>)")
    ] = None,
    seed: SeedOption = None,
    device: DeviceOption = None,
    resume: ResumeOption = None,
    fresh: FreshOption = False,
) -> None:
    check_ids(fold=fold, run=run)
    from wganvo.config import load_params, replace
    from wganvo.numerics import pin

    p = load_params(params)
    p = replace(p, train=replace(p.train, threads=pin(p.train.portable, p.train.threads)))  # before torch loads
    from wganvo.training.job import Outputs, TrainJob
    from wganvo.training.scaffold import train

    job = TrainJob.from_params(
        p, fold=fold, run=run, frames=frames, points=points, pretrained=pretrained,
        out=Outputs(model, checkpoints, run_info=run_info, curves=curves), iterations=iterations, seed=seed,
        device=device, resume=resume, fresh=fresh,
    )  # fmt: skip
    main_rank = is_main_rank()
    with lazy_progress(f"finetune {fold} {job.run}", job.finetune.iterations.get(job.run)) as advance:
        result = train(job, progress=advance, notice=echo if main_rank else None)
    if main_rank:
        m = result.metrics
        trained = result.step - result.resumed_from
        rate = trained / result.seconds if result.seconds > 0 else float("nan")
        nan = float("nan")
        echo(
            f"finetune {fold} {run}: {result.step} iterations ({trained} now, {rate:.1f} it/s); "
            f"pose loss {m.get('pose_loss', nan):.3f} (|t - t_hat| {m.get('translation_error', nan):.3f} m, "
            f"|q - q_hat| {m.get('rotation_error', nan):.4f}); {model} (MLflow run {result.run_id})"
        )
