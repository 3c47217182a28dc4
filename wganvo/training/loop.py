"""The training loop: a plain loop over steps with an injected logger, checkpoints and resume.

    for step in start+1 .. total:
        metrics = step_fn(step)                   # one iteration; losses as device tensors
        every log_every steps:        check every loss is finite, log window means
        every sample_every steps:     log an image grid (generated pairs)
        every snapshot_every steps:   keep a snapshot (and at the last step; pretrain: the generator alone)
        every checkpoint_every steps: checkpoint (and always at the last step)

Losses are checked in batches, not every step (no host sync per step), yet a NaN or inf names
the exact step where it first appeared; checking always precedes a checkpoint, so the last
checkpoint on disk is always a good one. Under DDP the checked and logged values are means over
the ranks (a NaN anywhere stops every rank together); only rank 0 logs and writes.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Protocol

import numpy as np
import torch

from wganvo.errors import TrainingError
from wganvo.models.export import load_model_state
from wganvo.progress import ProgressFn
from wganvo.training.checkpoint import Checkpoint, capture_rng, latest_checkpoint, restore_rng, save_checkpoint
from wganvo.training.distributed import DistContext, gather_objects, mean_across_ranks
from wganvo.training.feed import Feed

StepFn = Callable[[int], Mapping[str, torch.Tensor]]  # step number (1-based) -> losses
SampleFn = Callable[[], np.ndarray]
SnapshotFn = Callable[[int], None]  # step -> (writes the snapshot of that step)


class Logger(Protocol):
    """What the loop logs into (tracking.TrackedRun, or a test double)."""

    def log_metrics(self, metrics: Mapping[str, float], step: int) -> None: ...
    def log_image(self, image: np.ndarray, artifact_file: str) -> None: ...
    def flush(self) -> None: ...


class NullLogger:
    """The run of ranks other than 0: it has no MLflow run and logs nothing."""

    run_id: str | None = None

    def end(self, status: str = "FINISHED") -> None:
        pass

    def log_metrics(self, metrics: Mapping[str, float], step: int) -> None:
        pass

    def log_image(self, image: np.ndarray, artifact_file: str) -> None:
        pass

    def flush(self) -> None:
        pass


@dataclass
class MemoryLogger:
    """Keeps what it is given (tests, benchmarks)."""

    metrics: list[tuple[int, dict[str, float]]] = field(default_factory=list)
    images: list[tuple[str, np.ndarray]] = field(default_factory=list)

    def log_metrics(self, metrics: Mapping[str, float], step: int) -> None:
        self.metrics.append((step, dict(metrics)))

    def log_image(self, image: np.ndarray, artifact_file: str) -> None:
        self.images.append((artifact_file, image))

    def flush(self) -> None:
        pass

    def series(self, key: str) -> list[float]:
        return [m[key] for _, m in self.metrics if key in m]


@dataclass(frozen=True)
class Schedule:
    total: int  # the last step
    log_every: int
    checkpoint_every: int
    sample_every: int = 0  # 0: no samples
    keep_checkpoints: int = 2
    snapshot_every: int = 0  # 0: no snapshots


@dataclass
class TrainState:
    """Everything a checkpoint holds, in live form."""

    modules: dict[str, torch.nn.Module]  # plain modules (not DDP-wrapped)
    optimizers: dict[str, torch.optim.Optimizer]
    feed: Feed
    config: dict[str, Any]  # the resolved config, nested
    identity: dict[str, Any]  # the resume keys (resume.resume_keys): flattened keys a resumed run must share
    extra: dict[str, Any] = field(default_factory=dict)
    step: int = 0

    def checkpoint(self, ctx: DistContext) -> Checkpoint:
        """The state as a Checkpoint (collective under DDP: every rank's RNG state is gathered)."""
        rngs = gather_objects(capture_rng(), ctx)
        return Checkpoint(
            step=self.step,
            models={k: {n: v.detach().cpu() for n, v in m.state_dict().items()} for k, m in self.modules.items()},
            optimizers={k: o.state_dict() for k, o in self.optimizers.items()},
            rng={"ranks": rngs},
            sampler=self.feed.state_dict(),
            config=self.config,
            identity=self.identity,
            extra=dict(self.extra),
        )

    def restore(self, path: Path, ckpt: Checkpoint, ctx: DistContext) -> None:
        """Continue from `ckpt` (already checked compatible)."""
        for name, module in self.modules.items():
            if name not in ckpt.models:
                raise TrainingError(f"{path}: checkpoint has no {name} weights")
            load_model_state(path, name, module, ckpt.models[name], TrainingError)
        for name, opt in self.optimizers.items():
            if name not in ckpt.optimizers:
                raise TrainingError(f"{path}: checkpoint has no {name} optimiser state")
            try:
                opt.load_state_dict(ckpt.optimizers[name])
            except Exception as e:  # a crafted or edited file: wrong inner types, torch raises anything
                raise TrainingError(f"{path}: {name} optimiser state does not fit ({type(e).__name__})") from None
        try:
            self.feed.load_state_dict(ckpt.sampler)
        except Exception as e:
            raise TrainingError(f"{path}: sampler state does not fit ({type(e).__name__}: {e})") from None
        try:
            ranks = ckpt.rng["ranks"]
            restore_rng(ranks[ctx.rank] if len(ranks) == ctx.world_size else ranks[0])
        except Exception as e:
            raise TrainingError(f"{path}: random-generator state does not fit ({type(e).__name__})") from None
        self.extra.update(ckpt.extra)
        self.step = ckpt.step


def _stack(pending: list[Mapping[str, torch.Tensor]], keys: list[str], device: torch.device) -> torch.Tensor:
    zero = torch.zeros((), device=device)
    return torch.stack([torch.stack([m.get(k, zero).float() for k in keys]) for m in pending])


def _check(
    pending: list[tuple[int, Mapping[str, torch.Tensor]]],
    ctx: DistContext,
    stage: str,
    last_good: Callable[[], str],
) -> dict[str, tuple[float, int]]:
    """(sum, count) per key of the pending losses; a TrainingError at the first non-finite one."""
    keys = sorted({k for _, m in pending for k in m})
    values = mean_across_ranks(_stack([m for _, m in pending], keys, ctx.device), ctx).cpu()
    present = torch.tensor([[k in m for k in keys] for _, m in pending])
    bad = present & ~torch.isfinite(values)
    if bad.any():
        row, col = (int(i) for i in bad.nonzero()[0])
        step = pending[row][0]
        raise TrainingError(
            f"{stage}: {keys[col]} is {values[row, col].item()} at step {step}; training stopped ({last_good()})"
        )
    sums = torch.where(present, values, torch.zeros_like(values)).sum(0)
    counts = present.sum(0)
    return {k: (float(sums[i]), int(counts[i])) for i, k in enumerate(keys) if counts[i] > 0}


def run_loop(
    step_fn: StepFn,
    state: TrainState,
    schedule: Schedule,
    ctx: DistContext,
    checkpoint_dir: Path,
    logger: Logger,
    stage: str,
    progress: ProgressFn | None = None,
    sample_fn: SampleFn | None = None,
    snapshot_fn: SnapshotFn | None = None,
) -> None:
    """Train from `state.step` to `schedule.total`, logging, sampling, snapshotting and checkpointing (above).

    A snapshot is taken after its step's losses are checked (never of weights a NaN reached) and
    before that step's checkpoint, so a run resumed from a checkpoint has every snapshot up to it."""
    if progress is not None and state.step:
        progress(min(state.step, schedule.total))
    saved: list[Path] = []

    def last_good() -> str:
        if saved:
            return f"the last good checkpoint is {saved[-1]}"
        found = latest_checkpoint(checkpoint_dir)
        return f"the last good checkpoint is {found}" if found else "no checkpoint was written yet"

    pending: list[tuple[int, Mapping[str, torch.Tensor]]] = []  # not yet checked
    window: dict[str, tuple[float, int]] = {}  # checked, not yet logged: key -> (sum, count)
    window_start, window_steps = time.perf_counter(), 0
    for step in range(state.step + 1, schedule.total + 1):
        pending.append((step, step_fn(step)))
        state.step = step
        window_steps += 1
        last = step == schedule.total
        log_now = step % schedule.log_every == 0 or last
        ckpt_now = step % schedule.checkpoint_every == 0 or last
        every = schedule.snapshot_every if snapshot_fn is not None else 0
        snap_now = every > 0 and (step % every == 0 or last)
        if log_now or ckpt_now or snap_now:
            for key, (total, count) in _check(pending, ctx, stage, last_good).items():
                s0, c0 = window.get(key, (0.0, 0))
                window[key] = (s0 + total, c0 + count)
            pending.clear()
        if log_now:
            means = {k: total / count for k, (total, count) in window.items()}
            elapsed = time.perf_counter() - window_start
            means["iterations_per_s"] = window_steps / elapsed if elapsed > 0 else math.nan
            logger.log_metrics(means, step)
            window.clear()
            window_start, window_steps = time.perf_counter(), 0
        sample_now = schedule.sample_every and (step % schedule.sample_every == 0 or last)
        if sample_fn is not None and sample_now and ctx.is_main:  # no collectives: rank 0 alone
            logger.log_image(sample_fn(), f"samples/step_{step:07d}.png")
        if snap_now and snapshot_fn is not None and ctx.is_main:  # no collectives: rank 0 alone
            snapshot_fn(step)
        if ckpt_now:
            ckpt = state.checkpoint(ctx)  # collective: every rank takes part
            if ctx.is_main:
                saved.append(save_checkpoint(checkpoint_dir, ckpt, keep=schedule.keep_checkpoints))
                logger.flush()
        if progress is not None:
            progress(1)
