"""The tiny world's training jobs: small configs and a TrainJob of fold 03 writing under a folder."""

from __future__ import annotations

import dataclasses
from pathlib import Path

from wganvo.config import FinetuneConfig, ModelConfig, PretrainConfig, TrackingConfig, TrainConfig
from wganvo.training.job import PRETRAIN, Outputs, TrainData, TrainJob

SEQUENCES = ("00", "01", "02", "03")


def tiny_configs(**overrides):
    """Small, fast model/train/pretrain/finetune/tracking configs for the tiny world."""
    model = ModelConfig(width=0.125, dropout=0.0)
    train = TrainConfig(batch=8, device="cpu", seed=0)
    pretrain = PretrainConfig(iterations=4, checkpoint_every=2, log_every=1, sample_every=2, samples=4)
    finetune = FinetuneConfig(
        iterations={"wganvo_L_beta": 12, "only_vo_L_beta": 12, "simultaneous_L_beta": 6, "wganvo_L_p": 12},
        checkpoint_every=4,
        log_every=2,
        sample_every=3,
        lr=3e-4,
        reverse_pairs=0.0,
        lr_decay=False,
    )
    tracking = TrackingConfig()
    out = {"model": model, "train": train, "pretrain": pretrain, "finetune": finetune, "tracking": tracking}
    out.update(overrides)
    return out


def with_steps(finetune, **steps: int):
    """`finetune` with some runs' step counts changed: with_steps(ft, only_vo_L_beta=40)."""
    return dataclasses.replace(finetune, iterations={**finetune.iterations, **steps})


def tiny_job(
    world: tuple[Path, Path | None],
    out: Path,
    run: str = PRETRAIN,
    *,
    points: bool = True,
    pretrained: Path | None = None,
    resume: Path | None = None,
    fresh: bool = False,
    fold: str = "03",
    **overrides,
) -> TrainJob:
    """A job of fold 03 of the tiny world writing under `out` (the tiny configs, with `overrides`)."""
    frames, pts = world
    cfg = tiny_configs(**overrides)
    outputs = Outputs(
        model=out / ("gan.pt" if run == PRETRAIN else "model.pt"),
        checkpoints=out / "checkpoints",
        samples=out / "samples.png" if run == PRETRAIN else None,
        run_info=None if run == PRETRAIN else out / "mlflow_run.json",
        curves=out / "curves",
    )
    return TrainJob(
        fold=fold,
        run=run,
        data=TrainData(frames, pts if points else None, SEQUENCES),
        out=outputs,
        model=cfg["model"],
        train=cfg["train"],
        pretrain=cfg["pretrain"],
        finetune=cfg["finetune"],
        tracking=cfg["tracking"],
        pretrained=pretrained,
        resume=resume,
        fresh=fresh,
    )
