"""Pretrain the WGAN-GP of one held-out fold (WGANVO's first phase): GAN weights, checkpoints, samples.

Trains on every sequence of `data.sequences`, `real.sequences` and `real.unlabelled` (as rXX) but the
fold (and its mirror), refusing a table that holds a frame of the fold's. Resumes from the
newest checkpoint in --checkpoints written with the same config. Runs unchanged under
`torchrun --nproc-per-node N -m stages.cli pretrain ...` (DDP; rank 0 logs and writes). Keeps the
generator of every `pretrain.snapshot_every`-th step and of the last in --snapshots (the gan_quality
stage measures them) and names its MLflow run in --run-info.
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
    frames: FramesOption,
    model: Annotated[Path, typer.Option("--model", help="output: the GAN (critic + generator), e.g. gan.pt")],
    checkpoints: CheckpointsOption,
    samples: Annotated[Path | None, typer.Option("--samples", help="output: PNG grid of generated pairs")] = None,
    curves: CurvesOption = None,
    snapshots: Annotated[
        Path | None,
        typer.Option("--snapshots", help="output: folder of generator snapshots, every pretrain.snapshot_every steps"),
    ] = None,
    run_info: Annotated[
        Path | None, typer.Option("--run-info", help="output: mlflow_run.json naming the run (read by gan-quality)")
    ] = None,
    params: ParamsOption = Path("params.yaml"),
    iterations: Annotated[
        int | None, typer.Option("--iterations", help="generator steps (default: params pretrain.iterations)")
    ] = None,
    seed: SeedOption = None,
    device: DeviceOption = None,
    resume: ResumeOption = None,
    fresh: FreshOption = False,
) -> None:
    check_ids(fold=fold)
    check_options(device, iterations=iterations)
    result = train_run(
        params,
        fold=fold,
        run="pretrain",
        frames=frames,
        description=f"pretrain {fold}",
        outputs={
            "model": model,
            "checkpoints": checkpoints,
            "samples": samples,
            "curves": curves,
            "snapshots": snapshots,
            "run_info": run_info,
        },
        iterations=iterations,
        seed=seed,
        device=device,
        resume=resume,
        fresh=fresh,
    )
    if is_main_rank():
        m = result.metrics
        trained, it_s = rate(result)
        echo(
            f"pretrain {fold}: {result.step} iterations ({trained} now, {it_s:.2f} it/s); "
            f"W estimate {m.get('wasserstein_estimate', float('nan')):.3f}, "
            f"GP {m.get('gradient_penalty', float('nan')):.3f}; {model} (MLflow run {result.run_id})"
        )
