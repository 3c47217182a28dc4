"""Resuming a run: which checkpoint continues it, and which config keys must match.

A run's resume keys are its resolved config (flattened) minus the keys that may change between a
checkpoint and the run resuming it (`SCHEDULE_KEYS`); the data fingerprint is one of them, so a
checkpoint of other data is never resumed. (A checkpoint stores them as its `identity`, the name
its file format keeps; a table's identity is another thing, data/identity.py.) At start, `resume`:

- removes temporaries of a checkpoint save cut short by a kill;
- with `fresh`, removes every checkpoint and starts over;
- with an explicit checkpoint, continues from it or refuses it (one line naming the keys that differ);
- else continues from the newest checkpoint in the run's folder when compatible, and replaces
  the folder's checkpoints when they were written with another config (saying which keys differ).

On the CPU a resumed run reaches bitwise the same weights as one that never stopped: the
checkpoint holds every RNG state and the batch sampler's position (checkpoint.py, loop.TrainState).
"""

from __future__ import annotations

from collections.abc import Callable, Mapping
from pathlib import Path
from typing import Any, cast

from wganvo.config import flatten
from wganvo.errors import TrainingError
from wganvo.training.checkpoint import (
    Checkpoint,
    check_compatible,
    latest_checkpoint,
    list_checkpoints,
    load_checkpoint,
)
from wganvo.training.distributed import DistContext, barrier
from wganvo.training.loop import TrainState

Notice = Callable[[str], None]

# Keys that may change between a checkpoint and the run resuming it (cadences, the device, and the
# pretrain's length: its lr is constant, so a longer run continues a shorter one exactly);
# everything else in the resolved config must match. A finetune run's own length stays in
# (`schedule.iterations`): its lr warm-up and decay depend on it.
SCHEDULE_KEYS = frozenset(
    {
        "train.device",
        "train.prefetch",
        "train.threads",
        "train.processes",
        "train.keep_checkpoints",
        "train.compile",
        "pretrain.iterations",
        "pretrain.checkpoint_every",
        "pretrain.log_every",
        "pretrain.sample_every",
        "pretrain.samples",
        "pretrain.snapshot_every",
        "finetune.iterations",
        "finetune.checkpoint_every",
        "finetune.log_every",
        "finetune.sample_every",
    }
)


def resume_keys(config: Mapping[str, Any]) -> dict[str, Any]:
    """The resolved config less SCHEDULE_KEYS (a key's sub-keys too: finetune.iterations.<run>)."""
    return {k: v for k, v in flatten(config).items() if not _scheduled(k)}


def _scheduled(key: str) -> bool:
    parts = key.split(".")
    return any(".".join(parts[:n]) in SCHEDULE_KEYS for n in range(1, len(parts) + 1))


def find_resume(
    folder: Path, identity: Mapping[str, Any], explicit: Path | None = None
) -> tuple[Path, Checkpoint] | tuple[None, list[str]]:
    """The checkpoint to continue from: `explicit` (refused with an error when incompatible), else
    the newest in `folder` when compatible. Returns (path, checkpoint), or (None, differences)
    where differences name the config keys of stale checkpoints in `folder` (empty if none)."""
    if explicit is not None:
        ckpt = load_checkpoint(explicit)
        check_compatible(explicit, ckpt, identity)
        return explicit, ckpt
    path = latest_checkpoint(folder)
    if path is None:
        return None, []
    ckpt = load_checkpoint(path)
    try:
        check_compatible(path, ckpt, identity)
    except TrainingError as e:
        return None, [str(e).split(": ", 2)[-1]]
    return path, ckpt


def remove_checkpoints(folder: Path) -> int:
    """Delete the checkpoint files of `folder` (stale ones of another config); returns how many."""
    found = list_checkpoints(folder)
    for _, p in found:
        p.unlink(missing_ok=True)
    return len(found)


def resume(
    state: TrainState, checkpoint_dir: Path, explicit: Path | None, fresh: bool, ctx: DistContext, notice: Notice
) -> int:
    """Restore the newest compatible checkpoint (or `explicit`) into `state`; returns the step resumed from."""
    if ctx.is_main and checkpoint_dir.is_dir():
        for tmp in checkpoint_dir.glob(".step_*.tmp*"):  # a save cut short by a kill
            tmp.unlink(missing_ok=True)
    if fresh:
        barrier(ctx)  # every rank past its start before rank 0 touches the folder
        if ctx.is_main and remove_checkpoints(checkpoint_dir):
            notice(f"--fresh: removed the checkpoints in {checkpoint_dir}")
        return 0
    path, found = find_resume(checkpoint_dir, state.identity, explicit)
    if path is None:
        barrier(ctx)  # every rank has read the stale checkpoint before rank 0 removes it
        if found and ctx.is_main:
            n = remove_checkpoints(checkpoint_dir)
            notice(f"{checkpoint_dir}: {n} checkpoint(s) of another config replaced ({cast(list[str], found)[0]})")
        return 0
    state.restore(path, cast(Checkpoint, found), ctx)  # found goes with path (find_resume's return type)
    notice(f"resuming from {path} (step {state.step})")
    return state.step
