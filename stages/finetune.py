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

from stages._common import DeviceOption, ParamsOption, check_ids, check_options, echo, stage
from stages._training import (
    CheckpointsOption,
    CurvesOption,
    FoldOption,
    FramesOption,
    FreshOption,
    ResumeOption,
    SeedOption,
    is_main_rank,
    rate,
    train_run,
)


@stage
def main(
    fold: FoldOption,
    run: Annotated[str, typer.Option("--run", help="<variant>_<loss>, e.g. wganvo_L_beta")],
    frames: FramesOption,
    model: Annotated[Path, typer.Option("--model", help="output: the exported pose model, e.g. model.pt")],
    run_info: Annotated[Path, typer.Option("--run-info", help="output: mlflow_run.json (the MLflow run)")],
    checkpoints: CheckpointsOption,
    points: Annotated[
        Path | None, typer.Option("--points", help="folder of points tables (needed by L_p runs)")
    ] = None,
    pretrained: Annotated[
        Path | None, typer.Option("--pretrained", help="the pretrain stage's gan.pt (needed by wganvo runs)")
    ] = None,
    curves: CurvesOption = None,
    params: ParamsOption = Path("params.yaml"),
    iterations: Annotated[
        int | None, typer.Option("--iterations", help="steps of this run (default: params finetune.iterations.<run>)")
    ] = None,
    seed: SeedOption = None,
    device: DeviceOption = None,
    resume: ResumeOption = None,
    fresh: FreshOption = False,
) -> None:
    check_ids(fold=fold, run=run)
    check_options(device, iterations=iterations)
    result = train_run(
        params,
        fold=fold,
        run=run,
        frames=frames,
        points=points,
        pretrained=pretrained,
        description=f"finetune {fold} {run}",
        outputs={"model": model, "checkpoints": checkpoints, "run_info": run_info, "curves": curves},
        iterations=iterations,
        seed=seed,
        device=device,
        resume=resume,
        fresh=fresh,
    )
    if is_main_rank():
        m = result.metrics
        trained, it_s = rate(result)
        nan = float("nan")
        echo(
            f"finetune {fold} {run}: {result.step} iterations ({trained} now, {it_s:.1f} it/s); "
            f"pose loss {m.get('pose_loss', nan):.3f} (|t - t_hat| {m.get('translation_error', nan):.3f} m, "
            f"|q - q_hat| {m.get('rotation_error', nan):.4f}); {model} (MLflow run {result.run_id})"
        )
