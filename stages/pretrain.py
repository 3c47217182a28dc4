"""Pretrain the WGAN-GP of one held-out fold (WGANVO's first phase): GAN weights, checkpoints, samples.

Trains on every sequence of `data.sequences` but the fold (and its mirror). Resumes from the
newest checkpoint in --checkpoints written with the same config. Runs unchanged under
`torchrun --nproc-per-node N -m stages.cli pretrain ...` (DDP; rank 0 logs and writes).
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
    frames: Annotated[Path, typer.Option("--frames", help="folder of frames tables (XX.arrow, XXm.arrow)")],
    model: Annotated[Path, typer.Option("--model", help="output: the GAN (critic + generator), e.g. gan.pt")],
    checkpoints: Annotated[Path, typer.Option("--checkpoints", help="folder of this run's checkpoints")],
    samples: Annotated[
        Path | None, typer.Option("--samples", help="output: PNG grid of generated pairs")
    ] = None,
    curves: Annotated[
        Path | None, typer.Option("--curves", help="output: folder of training curves, <metric>.csv (DVC plots)")
    ] = None,
    params: ParamsOption = Path("params.yaml"),
    iterations: Annotated[
        int | None, typer.Option("--iterations", help="generator steps (overrides pretrain.iterations)")
    ] = None,
    seed: SeedOption = None,
    device: DeviceOption = None,
    resume: ResumeOption = None,
    fresh: FreshOption = False,
) -> None:
    check_ids(fold=fold)
    from wganvo.config import load_params, replace
    from wganvo.numerics import pin

    p = load_params(params)
    p = replace(p, train=replace(p.train, threads=pin(p.train.portable, p.train.threads)))  # before torch loads
    from wganvo.training.job import PRETRAIN, Outputs, TrainJob
    from wganvo.training.scaffold import train

    job = TrainJob.from_params(
        p, fold=fold, run=PRETRAIN, frames=frames, out=Outputs(model, checkpoints, samples=samples, curves=curves),
        iterations=iterations, seed=seed, device=device, resume=resume, fresh=fresh,
    )  # fmt: skip
    main_rank = is_main_rank()
    with lazy_progress(f"pretrain {fold}", job.pretrain.iterations) as advance:
        result = train(job, progress=advance, notice=echo if main_rank else None)
    if main_rank:
        m = result.metrics
        trained = result.step - result.resumed_from
        rate = trained / result.seconds if result.seconds > 0 else float("nan")
        echo(
            f"pretrain {fold}: {result.step} iterations ({trained} now, {rate:.2f} it/s); "
            f"W estimate {m.get('wasserstein_estimate', float('nan')):.3f}, "
            f"GP {m.get('gradient_penalty', float('nan')):.3f}; {model} (MLflow run {result.run_id})"
        )
