"""Training checkpoints: everything a run needs to continue exactly where it stopped.

A checkpoint is one file `step_XXXXXXX.pt` in a run's checkpoint folder, written atomically (temp
name, then rename), holding plain data only, so it loads with `torch.load(weights_only=True)`:

    format, version, step,
    models      {name: state_dict}            critic, generator (unwrapped from DDP)
    optimizers  {name: state_dict}            critic, generator, pose
    rng         torch CPU (+ CUDA) generator states and Python's `random` state
    sampler     the batch sampler's state_dict (so a resumed run draws the very same batches)
    config      the resolved config (nested), and `identity`: its resume keys (resume.resume_keys),
                the flattened keys that must match
    extra       anything small the stage wants back (the MLflow run id, ...)

On the CPU a run resumed from a checkpoint reaches bitwise the same weights as one that never
stopped: the order of random draws is the same because every generator's state is restored.
A checkpoint whose resume keys (architecture, data, losses, seeds) differ from the current
config is refused with one line naming the keys; schedule keys (iteration counts, logging and
checkpoint cadence, the device) may change, so a finished run can be extended.
"""

from __future__ import annotations

import os
import random
import re
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import torch

from wganvo.errors import TrainingError
from wganvo.fsutil import atomic_path
from wganvo.models.export import check_layout, safe_load, tensor_digest, verify_digest

FORMAT = "wganvo-checkpoint"
VERSION = 1
LAYOUT = {
    "step": "int",
    "models": "states",
    "optimizers": "dict",
    "rng": "dict",
    "sampler": "dict",
    "config": "dict",
    "identity": "dict",
    "checksum": "str",
}
_NAME_RE = re.compile(r"^step_(\d+)\.pt$")


@dataclass
class Checkpoint:
    step: int
    models: dict[str, dict[str, torch.Tensor]]
    optimizers: dict[str, dict[str, Any]]
    rng: dict[str, Any]
    sampler: dict[str, Any]
    config: dict[str, Any]
    identity: dict[str, Any]
    extra: dict[str, Any] = field(default_factory=dict)


def checkpoint_name(step: int) -> str:
    return f"step_{step:07d}.pt"


def list_checkpoints(folder: str | os.PathLike[str]) -> list[tuple[int, Path]]:
    """(step, path) of every checkpoint in `folder`, by step."""
    folder = Path(folder)
    if not folder.is_dir():
        return []
    found = []
    for p in folder.iterdir():
        m = _NAME_RE.match(p.name)
        if m and p.is_file():
            found.append((int(m.group(1)), p))
    return sorted(found)


def latest_checkpoint(folder: str | os.PathLike[str]) -> Path | None:
    found = list_checkpoints(folder)
    return found[-1][1] if found else None


# --------------------------------------------------------------------------------------------
# Random number generators


def capture_rng() -> dict[str, Any]:
    """The states of torch's CPU and CUDA generators and of Python's `random`."""
    state: dict[str, Any] = {"torch": torch.get_rng_state(), "python": random.getstate()}
    if torch.cuda.is_available() and torch.cuda.is_initialized():
        state["cuda"] = torch.cuda.get_rng_state_all()
    return state


def restore_rng(state: Mapping[str, Any]) -> None:
    torch.set_rng_state(state["torch"])
    py = state["python"]
    random.setstate((py[0], tuple(py[1]), py[2]))
    if "cuda" in state and torch.cuda.is_available():
        cuda = list(state["cuda"])
        if len(cuda) == torch.cuda.device_count():
            torch.cuda.set_rng_state_all(cuda)


# --------------------------------------------------------------------------------------------
# Save and load


def save_checkpoint(folder: str | os.PathLike[str], ckpt: Checkpoint, keep: int = 2) -> Path:
    """Write `ckpt` as `folder/step_XXXXXXX.pt` atomically; keep only the newest `keep` checkpoints."""
    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    path = folder / checkpoint_name(ckpt.step)
    blob = {
        "format": FORMAT,
        "version": VERSION,
        "step": int(ckpt.step),
        "models": ckpt.models,
        "optimizers": ckpt.optimizers,
        "rng": ckpt.rng,
        "sampler": ckpt.sampler,
        "config": ckpt.config,
        "identity": ckpt.identity,
        "extra": ckpt.extra,
    }
    blob["checksum"] = tensor_digest({"models": blob["models"], "optimizers": blob["optimizers"]})
    with atomic_path(path) as tmp:
        torch.save(blob, tmp)
    if keep > 0:
        for _, old in list_checkpoints(folder)[:-keep]:
            old.unlink(missing_ok=True)
    return path


def load_checkpoint(path: str | os.PathLike[str], map_location: str | torch.device = "cpu") -> Checkpoint:
    """Read a checkpoint (weights_only: plain data and tensors, never arbitrary objects)."""
    path = Path(path)
    blob = safe_load(path, "checkpoint", TrainingError, map_location)
    if not isinstance(blob, dict) or blob.get("format") != FORMAT:
        raise TrainingError(f"{path}: not a wganvo training checkpoint")
    if blob.get("version") != VERSION:
        raise TrainingError(f"{path}: checkpoint version {blob.get('version')}, this code reads {VERSION}")
    check_layout(path, blob, LAYOUT, TrainingError)
    if blob["step"] < 0:
        raise TrainingError(f"{path}: step {blob['step']} (edited?)")
    tensors = {"models": blob.get("models"), "optimizers": blob.get("optimizers")}
    verify_digest(path, tensors, blob.get("checksum"), TrainingError)
    return Checkpoint(
        step=int(blob["step"]),
        models=blob["models"],
        optimizers=blob["optimizers"],
        rng=blob["rng"],
        sampler=blob["sampler"],
        config=blob["config"],
        identity=blob["identity"],
        extra=blob["extra"] if isinstance(blob.get("extra"), dict) else {},
    )


def config_differences(saved: Mapping[str, Any], current: Mapping[str, Any]) -> list[str]:
    """'key (saved -> current)' for every flattened key whose value differs or exists on one side only."""
    out = []
    for key in sorted(set(saved) | set(current)):
        a, b = saved.get(key, "<absent>"), current.get(key, "<absent>")
        if _normal(a) != _normal(b):
            out.append(f"{key} ({a!r} -> {b!r})")
    return out


def _normal(v: Any) -> Any:
    return list(v) if isinstance(v, tuple) else v


def check_compatible(path: str | os.PathLike[str], ckpt: Checkpoint, identity: Mapping[str, Any]) -> None:
    """Refuse a checkpoint from a different architecture or config, naming the keys that differ."""
    diffs = config_differences(ckpt.identity, identity)
    if diffs:
        raise TrainingError(f"{path}: checkpoint from a different config: {', '.join(diffs)}")
