"""What the pretrain and finetune runs share: data, identity, seeds, tracking, resume.

A run's identity is its resolved config (flattened) minus the keys that may change between a
checkpoint and the run resuming it; the data fingerprint (a hash of the tables' bytes) is part
of it, so a checkpoint of other data is never resumed.

Seeds: `train.seed` initialises the weights (the same on every rank) and the batch sampler; the
training randomness (noise, interpolation weights, dropout, reversed pairs) comes from torch's
generator seeded with seed + 1 + rank. Everything random is restored on resume.
"""

from __future__ import annotations

import hashlib
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import torch

from wganvo.config import (
    TrackingConfig,
    TrainConfig,
    flatten,
    to_dict,
)
from wganvo.data.pairs import PairDataset, training_split
from wganvo.errors import ConfigError
from wganvo.models import Generator
from wganvo.training import loop as loop_mod
from wganvo.training.distributed import DistContext, barrier, init_distributed
from wganvo.training.samples import pairs_to_grid

Notice = Callable[[str], None]

# Keys that may change between a checkpoint and the run resuming it (cadences, the device, and the
# pretrain's length: its lr is constant, so a longer run continues a shorter one exactly);
# everything else in the resolved config must match. A finetune run's own length stays in
# (`schedule.iterations`): its lr warm-up and decay depend on it.
SCHEDULE_KEYS = frozenset(
    {
        "train.device", "train.prefetch", "train.threads", "train.keep_checkpoints", "train.compile",
        "pretrain.iterations", "pretrain.checkpoint_every", "pretrain.log_every",
        "pretrain.sample_every", "pretrain.samples",
        "finetune.iterations", "finetune.checkpoint_every", "finetune.log_every", "finetune.sample_every",
    }
)  # fmt: skip


@dataclass(frozen=True)
class TrainingData:
    """Where a fold's pairs come from."""

    frames_dir: Path
    points_dir: Path | None
    sequences: tuple[str, ...]  # every sequence of the dataset (data.sequences)
    strides: tuple[int, ...] = (1,)  # pairs.strides


@dataclass(frozen=True)
class RunResult:
    step: int  # the final step
    resumed_from: int  # 0 when trained from scratch
    seconds: float
    metrics: dict[str, float]  # the last logged window
    run_id: str | None  # the MLflow run (None off rank 0)
    modules: dict[str, torch.nn.Module] = field(default_factory=dict, repr=False)  # the trained models


def identity(config: Mapping[str, Any]) -> dict[str, Any]:
    """The resolved config less SCHEDULE_KEYS (a key's sub-keys too: finetune.iterations.<run>)."""
    return {k: v for k, v in flatten(config).items() if not _scheduled(k)}


def _scheduled(key: str) -> bool:
    parts = key.split(".")
    return any(".".join(parts[:n]) in SCHEDULE_KEYS for n in range(1, len(parts) + 1))


def train_dict(train: TrainConfig) -> dict[str, Any]:
    d = to_dict(train)
    d.pop("folds")  # the list of all folds is not this run's business; `fold` is
    return d


def setup_run(train: TrainConfig) -> DistContext:
    if train.threads > 0:
        torch.set_num_threads(train.threads)
    return init_distributed(train.device)


def fold_dataset(data: TrainingData, fold: str, train: TrainConfig, with_points: bool) -> PairDataset:
    if fold not in data.sequences:
        raise ConfigError(f"fold {fold!r} is not one of data.sequences ({', '.join(data.sequences)})")
    return training_split(
        data.frames_dir,
        data.points_dir if with_points else None,
        data.sequences,
        fold,
        mirrored=train.mirrored,
        strides=data.strides,
    )


def data_fingerprint(dataset: PairDataset) -> str:
    """A hash of the bytes of every table the run trains on (frames and points).

    Part of a run's identity: a checkpoint of the same config but other data (a re-rendered or
    re-preprocessed sequence) must not be resumed. Reads each file once (~0.5 GB/s).
    """
    digest = hashlib.sha256()
    paths = [t.path for t in dataset.tables] + [t.path for t in dataset.point_tables or ()]
    for path in paths:
        digest.update(Path(path).name.encode())
        with open(path, "rb") as f:
            for chunk in iter(lambda: f.read(1 << 22), b""):
                digest.update(chunk)
    return digest.hexdigest()[:16]


def check_batch(train: TrainConfig, n: int, fold: str, ctx: DistContext) -> None:
    if train.batch < 1:
        raise ConfigError(f"train.batch: expected a positive batch size, got {train.batch}")
    if train.batch > n:
        raise ConfigError(f"train.batch = {train.batch} is larger than the training set of fold {fold} ({n} pairs)")
    if train.batch % ctx.world_size:
        raise ConfigError(
            f"train.batch = {train.batch} does not split evenly over {ctx.world_size} processes (torchrun)"
        )


def adam(params, lr: float, betas: tuple[float, float]) -> torch.optim.Adam:
    return torch.optim.Adam(params, lr=lr, betas=(float(betas[0]), float(betas[1])))


def sample_fn(generator: Generator, n: int, seed: int, device: torch.device) -> Callable[[], Any]:
    """A grid of generated pairs from fixed noise (its own generator: the training RNG is untouched)."""
    z = torch.randn(n, generator.cfg.z_dim, generator=torch.Generator().manual_seed(seed)).to(device)

    def sample():
        was_training = generator.training
        generator.eval()
        with torch.no_grad():
            pairs = generator(z).float().cpu().numpy()
        generator.train(was_training)
        return pairs_to_grid(pairs)

    return sample


def real_grid(dataset: PairDataset, n: int, seed: int):
    rng = torch.Generator().manual_seed(seed)
    idx = torch.randperm(len(dataset), generator=rng)[:n].numpy()
    return pairs_to_grid(dataset.batch(idx).images)


def start_tracking(
    tracking: TrackingConfig,
    config: Mapping[str, Any],
    tags: Mapping[str, str],
    run_name: str,
    resume_id: str | None,
    ctx: DistContext,
):
    if not ctx.is_main:
        return loop_mod.NullLogger()
    from wganvo import tracking as tr

    uri = tr.tracking_uri(configured=tracking.uri)
    experiment_id = tr.init_store(uri, tracking.experiment)
    run = tr.start_run(uri, experiment_id, run_name, tags, resume_run_id=resume_id)
    run.log_params(flatten(config))
    return run


def resume_state(
    state: loop_mod.TrainState,
    checkpoint_dir: Path,
    explicit: Path | None,
    fresh: bool,
    ctx: DistContext,
    notice: Notice,
) -> int:
    """Restore the newest compatible checkpoint (or `explicit`); returns the step resumed from."""
    if ctx.is_main and checkpoint_dir.is_dir():
        for tmp in checkpoint_dir.glob(".step_*.tmp*"):  # a save cut short by a kill
            tmp.unlink(missing_ok=True)
    if fresh:
        barrier(ctx)  # every rank past its start before rank 0 touches the folder
        if ctx.is_main and loop_mod.remove_checkpoints(checkpoint_dir):
            notice(f"--fresh: removed the checkpoints in {checkpoint_dir}")
        return 0
    path, found = loop_mod.find_resume(checkpoint_dir, state.identity, explicit)
    if path is None:
        barrier(ctx)  # every rank has read the stale checkpoint before rank 0 removes it
        if found and ctx.is_main:
            n = loop_mod.remove_checkpoints(checkpoint_dir)
            notice(f"{checkpoint_dir}: {n} checkpoint(s) of another config replaced ({found[0]})")
        return 0
    state.restore(path, found, ctx)
    notice(f"resuming from {path} (step {state.step})")
    return state.step


def finish(run, status: str) -> None:
    if hasattr(run, "end"):
        try:
            run.end(status)
        except Exception:  # never hide the training error behind a tracking one
            pass


class LastMetrics:
    """A logger wrapper remembering the last logged window (for the stage's summary line)."""

    def __init__(self, inner):
        self.inner = inner
        self.last: dict[str, float] = {}

    def log_metrics(self, metrics, step):
        self.last = dict(metrics)
        self.inner.log_metrics(metrics, step)

    def log_image(self, image, artifact_file):
        self.inner.log_image(image, artifact_file)

    def flush(self):
        self.inner.flush()


def run_tags_for(stage: str, fold: str, variant: str, loss: str, run: str, params_hash: str) -> dict[str, str]:
    from wganvo.tracking import project_root, run_tags

    return run_tags(
        stage=stage, fold=fold, variant=variant, loss=loss, run=run, params_hash=params_hash,
        root=project_root(),
    )  # fmt: skip
