"""Pretrain the WGAN-GP of one held-out fold (WGANVO's first phase): GAN weights, checkpoints, samples.

Trains on every sequence of `data.sequences` but the fold (and its mirror). Resumes from the
newest checkpoint in --checkpoints written with the same config. Runs unchanged under
`torchrun --nproc-per-node N -m stages.cli pretrain ...` (DDP; rank 0 logs and writes).
"""

from __future__ import annotations

from pathlib import Path
from typing import Annotated

import typer

from stages._common import ParamsOption, echo, stage
from stages._training import is_main_rank, lazy_progress


@stage
def main(
    fold: Annotated[str, typer.Option("--fold", help="held-out sequence id, e.g. 03")],
    frames: Annotated[Path, typer.Option("--frames", help="folder of frames tables (XX.arrow, XXm.arrow)")],
    model: Annotated[Path, typer.Option("--model", help="output: the GAN (critic + generator), e.g. gan.pt")],
    checkpoints: Annotated[Path, typer.Option("--checkpoints", help="folder of this run's checkpoints")],
    samples: Annotated[
        Path | None, typer.Option("--samples", help="output: PNG grid of generated pairs")
    ] = None,
    params: ParamsOption = Path("params.yaml"),
    iterations: Annotated[
        int | None, typer.Option("--iterations", help="generator steps (overrides pretrain.iterations)")
    ] = None,
    device: Annotated[str | None, typer.Option("--device", help="auto, cpu or cuda (overrides train.device)")] = None,
    resume: Annotated[
        Path | None, typer.Option("--resume", help="resume from this checkpoint (refused if its config differs)")
    ] = None,
    fresh: Annotated[bool, typer.Option("--fresh", help="ignore and remove existing checkpoints")] = False,
) -> None:
    from wganvo.config import load_section, replace
    from wganvo.training.runner import TrainingData, run_pretrain

    data_cfg = load_section("data", params)
    pretrain_cfg = replace(load_section("pretrain", params), iterations=iterations)
    train_cfg = replace(load_section("train", params), device=device)
    main_rank = is_main_rank()
    data = TrainingData(frames, None, data_cfg.sequences, load_section("pairs", params).strides)
    with lazy_progress(f"pretrain {fold}", pretrain_cfg.iterations) as advance:
        result = run_pretrain(
            data=data,
            fold=fold,
            model_path=model,
            checkpoint_dir=checkpoints,
            samples_path=samples,
            model=load_section("model", params),
            train=train_cfg,
            pretrain=pretrain_cfg,
            tracking=load_section("tracking", params),
            progress=advance,
            notice=echo if main_rank else None,
            resume=resume,
            fresh=fresh,
        )
    if main_rank:
        m = result.metrics
        trained = result.step - result.resumed_from
        rate = trained / result.seconds if result.seconds > 0 else float("nan")
        echo(
            f"pretrain {fold}: {result.step} iterations ({trained} now, {rate:.2f} it/s); "
            f"W estimate {m.get('wasserstein_estimate', float('nan')):.3f}, "
            f"GP {m.get('gradient_penalty', float('nan')):.3f}; {model} (MLflow run {result.run_id})"
        )
