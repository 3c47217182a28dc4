"""What the pretrain and finetune commands share."""

from __future__ import annotations

import contextlib
import os
from collections.abc import Callable, Iterator

from stages._common import progress_bar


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
