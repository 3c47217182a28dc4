"""A training job: what one pretrain or finetune run reads, writes and is configured with.

A stage builds one `TrainJob` from its command line and params.yaml (`TrainJob.from_params`),
and `scaffold.train` runs it. The job knows its fold's training data (`dataset`), and the
resolved config every checkpoint, MLflow run and exported model records (`config`).
"""

from __future__ import annotations

import os
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from wganvo.config import (
    FinetuneConfig,
    ModelConfig,
    Params,
    PretrainConfig,
    RealConfig,
    TrackingConfig,
    TrainConfig,
    load_params,
    replace,
    to_dict,
    validate,
)
from wganvo.data.identity import check_held_out, fingerprint
from wganvo.data.pairs import PairDataset, training_split
from wganvo.errors import ConfigError, DataError
from wganvo.models.critic import IMAGE_SIZE
from wganvo.runs import RunSpec, parse_run

PRETRAIN = "pretrain"  # the run name of a fold's GAN pretraining


@dataclass(frozen=True)
class TrainData:
    """Where a fold's pairs come from."""

    frames_dir: Path
    points_dir: Path | None
    sequences: tuple[str, ...]  # every labelled sequence: data.sequences, then the real ones ('r00')
    strides: tuple[int, ...] = (1,)  # pairs.strides
    unlabelled: tuple[str, ...] = ()  # sequences only the adversarial training sees (real.unlabelled, 'r02')


@dataclass(frozen=True)
class Outputs:
    """What a run writes."""

    model: Path  # gan.pt (pretrain) or the pose model, model.pt (finetune)
    checkpoints: Path  # the run's checkpoint folder
    samples: Path | None = None  # pretrain: a PNG grid of generated pairs
    run_info: Path | None = None  # mlflow_run.json, read by the evaluate (finetune) and gan_quality (pretrain) stages
    curves: Path | None = None  # a folder of training curves as data, <metric>.csv (step, value), for `dvc plots`
    snapshots: Path | None = None  # pretrain: a folder of generator snapshots (models/snapshots.py)


@dataclass(frozen=True)
class TrainJob:
    fold: str  # the held-out sequence
    run: str  # 'pretrain' or a finetune run '<variant>_<loss>'
    data: TrainData
    out: Outputs
    model: ModelConfig
    train: TrainConfig
    pretrain: PretrainConfig
    finetune: FinetuneConfig
    tracking: TrackingConfig
    real: RealConfig = RealConfig()  # its share: of every batch's pairs drawn from real tables (training/mixing.py)
    pretrained: Path | None = None  # wganvo runs: the fold's gan.pt
    resume: Path | None = None  # continue from this checkpoint (refused if its config differs)
    fresh: bool = False  # ignore and remove existing checkpoints

    def __post_init__(self) -> None:
        for name in ("model", "train", "pretrain", "finetune", "tracking", "real"):
            validate(getattr(self, name), name)

    @classmethod
    def from_params(
        cls,
        params: Params | str | os.PathLike[str],
        *,
        fold: str,
        run: str,
        frames: Path,
        out: Outputs,
        points: Path | None = None,
        pretrained: Path | None = None,
        iterations: int | None = None,
        seed: int | None = None,
        device: str | None = None,
        resume: Path | None = None,
        fresh: bool = False,
    ) -> TrainJob:
        """The job of a stage: params.yaml (validated whole) with the command line's overrides; `seed`
        (one of `seeds`, the pipeline passes it per stage) is the run's train.seed."""
        p = params if isinstance(params, Params) else load_params(params)
        pretrain, finetune = p.pretrain, p.finetune
        # the adversarial training sees the unlabelled sequences: the GAN's, a simultaneous L_beta run's
        # critic (L_p runs need points, which unlabelled frames do not have)
        spec = None if run == PRETRAIN else parse_run(run, "--run")
        adversarial = spec is None or (spec.adversarial and not spec.needs_points)
        if iterations is not None and run == PRETRAIN:
            pretrain = replace(pretrain, iterations=iterations)
        elif iterations is not None:
            finetune = replace(finetune, iterations={**finetune.iterations, parse_run(run, "--run").name: iterations})
        return cls(
            fold=fold,
            run=run,
            data=training_data(p, frames, points, adversarial),
            out=out,
            model=p.model,
            train=replace(p.train, device=device, seed=seed),
            pretrain=pretrain,
            finetune=finetune,
            tracking=p.tracking,
            real=p.real,
            pretrained=pretrained,
            resume=resume,
            fresh=fresh,
        )

    @property
    def spec(self) -> RunSpec | None:
        """The finetune run's variant and loss (None for the pretraining)."""
        return None if self.run == PRETRAIN else parse_run(self.run, "--run")

    @property
    def stage(self) -> str:
        return PRETRAIN if self.run == PRETRAIN else "finetune"

    def dataset(self, with_points: bool) -> PairDataset:
        """The fold's training pairs (`fold_dataset`); with points for an L_p run."""
        return fold_dataset(self.data, self.fold, self.train.mirrored, with_points)

    def config(self, dataset: PairDataset, tables: Sequence[Mapping[str, Any]]) -> dict[str, Any]:
        """The resolved config of the run, as its checkpoints, MLflow run and exported model record it.

        A finetune run records its own length as `schedule.iterations` (resuming compares that, not
        the other runs' lengths), and the WGAN-GP keys when it trains adversarially.
        """
        data = {
            "train_tables": dataset.names,
            "strides": list(self.data.strides),
            "pairs": len(dataset),
            "fingerprint": fingerprint(tables),  # the tables' identities (data/identity.py)
        }
        spec = self.spec
        if spec is None:
            return {
                "stage": PRETRAIN,
                "fold": self.fold,
                "run": PRETRAIN,
                "data": data,
                "model": to_dict(self.model),
                "train": to_dict(self.train),
                "pretrain": to_dict(self.pretrain),
            }
        config = {
            "stage": "finetune",
            "fold": self.fold,
            "run": spec.name,
            "variant": spec.variant,
            "loss": spec.loss,
            "data": data,
            "model": to_dict(self.model),
            "train": to_dict(self.train),
            "finetune": to_dict(self.finetune),
            "schedule": {"iterations": self.finetune.iterations[spec.name]},
        }
        if spec.adversarial:
            config["pretrain"] = {k: to_dict(self.pretrain)[k] for k in ("n_critic", "gp_lambda", "lr", "betas")}
        return config


def training_data(p: Params, frames: Path, points: Path | None = None, adversarial: bool = True) -> TrainData:
    """Where the pairs of a run come from under params `p`: every labelled sequence (either domain), and
    for an adversarial run (the GAN, simultaneous L_beta) the unlabelled ones too."""
    return TrainData(frames, points, p.labelled, p.pairs.strides, p.real.unlabelled_ids if adversarial else ())


def fold_dataset(data: TrainData, fold: str, mirrored: bool, with_points: bool = False) -> PairDataset:
    """The fold's training pairs: every labelled sequence but the held-out one (and its mirror), of
    either domain; an adversarial run's (the GAN, simultaneous L_beta) also the unlabelled sequences'.
    The gan_quality stage reads the GAN's real pairs through here, as pretrain does."""
    if fold not in data.sequences:
        raise ConfigError(
            f"fold {fold!r} is not one of the labelled sequences ({', '.join(data.sequences)}: "
            "data.sequences and real.sequences)"
        )
    dataset = training_split(
        data.frames_dir,
        data.points_dir if with_points else None,
        data.sequences,
        fold,
        mirrored=mirrored,
        strides=data.strides,
        unlabelled=() if with_points else data.unlabelled,  # set for adversarial runs only
    )
    # by content, before the first step: no table of the pool (GAN's included) holds a held-out frame
    check_held_out(dataset.tables, Path(data.frames_dir) / f"{fold}.arrow", fold)
    w, h = dataset.tables[0].image_size
    if (h, w) != IMAGE_SIZE:
        raise DataError(
            f"{dataset.tables[0].path}: images are {w}x{h}, the network takes {IMAGE_SIZE[1]}x{IMAGE_SIZE[0]} "
            f"(preprocess.size)"
        )
    return dataset
