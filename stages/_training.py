"""What the pretrain and finetune commands share: their common options and a rank-0 progress bar."""

from __future__ import annotations

import contextlib
import os
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import Annotated

import typer

from stages._common import progress_bar

DeviceOption = Annotated[str | None, typer.Option("--device", help="auto, cpu or cuda (overrides train.device)")]
ResumeOption = Annotated[
    Path | None, typer.Option("--resume", help="resume from this checkpoint (refused if its config differs)")
]
FreshOption = Annotated[bool, typer.Option("--fresh", help="ignore and remove existing checkpoints")]
SeedOption = Annotated[int | None, typer.Option("--seed", help="training seed, one of `seeds` (overrides train.seed)")]


def is_main_rank() -> bool:
    """True outside torchrun and on its rank 0 (the one that prints)."""
    return int(os.environ.get("RANK", "0")) == 0


@contextlib.contextmanager
def lazy_progress(description: str, total: int | None) -> Iterator[Callable[[int], None] | None]:
    """A progress callback whose bar appears at the first step (so an input error prints alone);
    None off rank 0."""
    if not is_main_rank():
        yield None
        return
    with contextlib.ExitStack() as stack:
        bar: list[Callable[[int], None]] = []

        def advance(n: int = 1) -> None:
            if not bar:
                bar.append(stack.enter_context(progress_bar(description, total, "it")))
            bar[0](n)

        yield advance
