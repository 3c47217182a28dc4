"""Generator snapshots of a pretrain run: the generator alone at every `pretrain.snapshot_every`-th step.

A pretrain run keeps only its newest checkpoints (`train.keep_checkpoints`); its snapshots folder keeps
the generator (small: no critic, no optimiser state) at steps k, 2k, ... of the run and at its last
step (gan.pt's generator), so that the gan_quality stage can measure how the samples changed along a
long schedule afterwards:

    models/pretrain/XX/sN/snapshots/generator_0000010.pt     (save_generator / load_generator)

The name carries the generator step. Writing one draws no random numbers, so a run with snapshots
trains bit for bit as one without. A resumed run keeps the snapshots up to the step it resumes from
and writes the later ones again (`prune_snapshots`): its folder ends as an uninterrupted run's; a run
that starts over (a fresh start, another config) removes them all.
"""

from __future__ import annotations

import os
import re
from pathlib import Path
from typing import Any

import torch

from wganvo.config import ModelConfig
from wganvo.errors import DataError
from wganvo.models.export import save_generator

_NAME_RE = re.compile(r"^generator_(\d+)\.pt$")


def snapshot_name(step: int) -> str:
    return f"generator_{step:07d}.pt"


def list_snapshots(folder: str | os.PathLike[str]) -> list[tuple[int, Path]]:
    """(step, path) of every snapshot in `folder`, by step ([] when the folder does not exist)."""
    folder = Path(folder)
    if not folder.is_dir():
        return []
    found = [(int(m.group(1)), p) for p in folder.iterdir() if (m := _NAME_RE.match(p.name)) and p.is_file()]
    return sorted(found)


def read_snapshots(folder: str | os.PathLike[str]) -> list[tuple[int, Path]]:
    """`list_snapshots` of a folder that must hold some and nothing else (the gan_quality stage's input)."""
    folder = Path(folder)
    if not folder.is_dir():
        what = "a file, not a folder" if folder.exists() else "no such folder"
        raise DataError(f"{folder}: {what} (the pretrain stage's snapshots; pretrain.snapshot_every > 0)")
    found = list_snapshots(folder)
    others = sorted(p.name for p in folder.iterdir() if not p.name.startswith(".") and not _NAME_RE.match(p.name))
    if others:
        raise DataError(f"{folder}: {others[0]} is not a generator snapshot (expected generator_<step>.pt files)")
    if not found:
        raise DataError(f"{folder}: no generator snapshots (pretrain.snapshot_every is 0, or the run is shorter)")
    return found


def save_snapshot(
    folder: str | os.PathLike[str],
    step: int,
    generator: torch.nn.Module,
    model_cfg: ModelConfig,
    meta: dict[str, Any],
) -> Path:
    """Write `folder/generator_<step>.pt` atomically (the generator of step `step`, meta and step)."""
    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    path = folder / snapshot_name(step)
    save_generator(path, generator, model_cfg, {**meta, "step": int(step)})
    return path


def prune_snapshots(folder: str | os.PathLike[str], after: int) -> list[Path]:
    """Remove the snapshots of steps > `after` and what an interrupted write left; returns the removed."""
    removed = [p for step, p in list_snapshots(folder) if step > after]
    for p in removed:
        p.unlink(missing_ok=True)
    folder = Path(folder)
    if folder.is_dir():
        for p in folder.glob(".generator_*.tmp*"):  # a save cut short by a kill (fsutil.atomic_path)
            p.unlink(missing_ok=True)
            removed.append(p)
    return removed
