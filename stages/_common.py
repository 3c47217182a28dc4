"""What every stage shares: error handling, params loading, progress bars."""

from __future__ import annotations

import contextlib
import functools
import sys
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import Annotated, Any, TypeVar

import typer

F = TypeVar("F", bound=Callable[..., Any])

ParamsOption = Annotated[
    Path, typer.Option("--params", help="params file (YAML 1.2, as DVC reads it)", show_default=True)
]
DeviceOption = Annotated[str | None, typer.Option("--device", help="auto, cpu or cuda (default: params train.device)")]


def fail(message: str, code: int = 2) -> typer.Exit:
    """Print one line to stderr and return the Exit to raise."""
    print(f"error: {message}", file=sys.stderr)
    return typer.Exit(code)


def check_ids(**options: str | list[str] | None) -> None:
    """Validate command-line ids before they become paths: fold= / sequence= as pipeline ids ('03', or a
    real sequence's 'r00'), cross= / seq= as sequence ids ('03'; a repeatable option's every value), run= as a
    run name ('wganvo_L_beta'); one ConfigError line naming the option otherwise."""
    from wganvo.config import pipeline_id, sequence_id
    from wganvo.runs import parse_run

    for name, value in options.items():
        for one in value if isinstance(value, list | tuple) else [value]:
            if one is None:
                continue
            if name == "run":
                parse_run(one, "--run")
            elif name in ("fold", "sequence"):
                pipeline_id(one, f"--{name}")
            else:
                sequence_id(one, f"--{name}")


DEVICES = ("auto", "cpu", "cuda")


def check_options(device: str | None = None, **counts: int | None) -> None:
    """Command-line numbers and the device, checked before torch loads (seconds) so that a bad value is
    refused at once: every count >= 1 (`iterations=...`, named `--iterations`), the device one of DEVICES."""
    from wganvo.errors import ConfigError

    for name, value in counts.items():
        if value is not None and value < 1:
            raise ConfigError(f"--{name.replace('_', '-')}: {value}, expected a whole number >= 1")
    if device is not None and device not in DEVICES:
        raise ConfigError(f"--device: {device!r}, expected one of {', '.join(DEVICES)}")


def stage(fn: F) -> F:
    """Run a command body; the project's own errors become one line on stderr and a non-zero exit.

    Bad input and bad config exit with 2; other project errors (a NaN loss, say) with 1. Anything
    else keeps its traceback: that is a bug, and the traceback is what a bug report needs. Every
    run appends its wall and CPU time to the project's timing log (wganvo.timings).
    """

    @functools.wraps(fn)
    def wrapper(*args: Any, **kwargs: Any) -> Any:
        from wganvo.errors import ConfigError, DataError, WganvoError
        from wganvo.timings import record_stage

        ok = False
        try:
            out = fn(*args, **kwargs)
            ok = True
            return out
        except (ConfigError, DataError) as e:
            raise fail(str(e), 2) from None
        except WganvoError as e:
            raise fail(str(e), 1) from None
        except KeyboardInterrupt:
            raise fail("interrupted", 130) from None
        except OSError as e:  # a path that cannot be used (a file where a folder must be, no permission...)
            from wganvo.fsutil import PATH_ERRNOS

            if not e.filename or e.errno not in PATH_ERRNOS:
                raise
            raise fail(f"{e.filename}: {e.strerror}", 2) from None
        finally:
            with contextlib.suppress(Exception):  # the timing log never fails a stage
                record_stage(fn.__module__.rsplit(".", 1)[-1], ok)

    return wrapper  # type: ignore[return-value]


def _rate_column_class():
    from rich.progress import ProgressColumn
    from rich.text import Text

    class RateColumn(ProgressColumn):
        def __init__(self, unit: str):
            super().__init__()
            self.unit = unit

        def render(self, task) -> Text:
            speed = task.finished_speed or task.speed
            return Text("" if speed is None else f"{speed:.1f} {self.unit}/s")

    return RateColumn


@contextlib.contextmanager
def progress_bar(description: str, total: int | None, unit: str = "it") -> Iterator[Callable[[int], None]]:
    """A rich progress bar (count, rate, ETA) on stderr; yields the callback the library calls."""
    from rich.console import Console
    from rich.progress import (
        BarColumn,
        MofNCompleteColumn,
        Progress,
        TaskProgressColumn,
        TextColumn,
        TimeElapsedColumn,
        TimeRemainingColumn,
    )

    _RateColumn = _rate_column_class()
    columns = [
        TextColumn("[bold]{task.description}"),
        BarColumn(),
        MofNCompleteColumn(),
        TaskProgressColumn(),
        _RateColumn(unit),
        TimeElapsedColumn(),
        TextColumn("eta"),
        TimeRemainingColumn(),
    ]
    with Progress(*columns, console=Console(stderr=True), transient=False) as bar:
        task = bar.add_task(description, total=total)

        def advance(n: int = 1) -> None:
            bar.advance(task, n)

        yield advance


def echo(message: str) -> None:
    """A line of stage output on stderr (stdout stays free for data), as written: no rich markup, so
    a unit in brackets or a path's `[...]` stays."""
    from rich.console import Console

    Console(stderr=True).print(message, highlight=False, markup=False)
