"""Build the raw dataset in KITTI layout from data.source: synthetic, kitti (range-request download) or local.

Without options everything comes from the params file's `data` section; options override it.
"""

from __future__ import annotations

import contextlib
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import Annotated

import typer

from stages._common import echo, progress_bar, stage


@contextlib.contextmanager
def _bytes_bar(description: str, total: int) -> Iterator[Callable[[int], None]]:
    """A rich bar in bytes: size done/total, transfer rate, ETA."""
    from rich.console import Console
    from rich.progress import (
        BarColumn,
        DownloadColumn,
        Progress,
        TextColumn,
        TimeRemainingColumn,
        TransferSpeedColumn,
    )

    columns = [
        TextColumn("[bold]{task.description}"),
        BarColumn(),
        DownloadColumn(),
        TransferSpeedColumn(),
        TextColumn("eta"),
        TimeRemainingColumn(),
    ]
    with Progress(*columns, console=Console(stderr=True)) as bar:
        task = bar.add_task(description, total=total)
        yield lambda n: bar.advance(task, n)


def _override(cfg, option: str, **change):
    """`config.replace`, with a bad value blamed on the command-line option."""
    from wganvo.config import replace
    from wganvo.errors import ConfigError

    try:
        return replace(cfg, **change)
    except ConfigError as e:
        raise ConfigError(f"{option}: {str(e).split(': ', 1)[-1]}") from None


def _say(notes: list[str]) -> None:
    """Each note as exactly one line on stderr (rich would wrap it at the terminal's width)."""
    import sys

    for note in notes:
        print(note, file=sys.stderr)


@stage
def main(
    out: Annotated[Path, typer.Option("--out", help="output folder (KITTI layout), replaced atomically")],
    source: Annotated[str | None, typer.Option("--source", help="synthetic | kitti | local")] = None,
    sequence: Annotated[list[str] | None, typer.Option("--sequence", help="sequence id, e.g. 08 (repeatable)")] = None,
    camera: Annotated[list[str] | None, typer.Option("--camera", help="image_0..image_3 (repeatable)")] = None,
    frames: Annotated[int | None, typer.Option("--frames", help="synthetic: frames per sequence")] = None,
    max_frames: Annotated[
        int | None, typer.Option("--max-frames", help="only the first N frames of every sequence (0: all)")
    ] = None,
    seed: Annotated[int | None, typer.Option("--seed", help="synthetic: random seed")] = None,
    root: Annotated[str | None, typer.Option("--root", help="local: the KITTI odometry folder")] = None,
    base_url: Annotated[str | None, typer.Option("--base-url", help="kitti: archive host or mirror")] = None,
    cache: Annotated[
        Path, typer.Option("--cache", help="kitti: download cache (partial and verified members), kept for resume")
    ] = Path("data/.download-cache"),
    params: Annotated[
        Path | None, typer.Option("--params", help="params file (default: params.yaml if present, else defaults)")
    ] = None,
) -> None:
    import dataclasses

    from wganvo.config import DataConfig, RealConfig, load_section
    from wganvo.data.sources import plan_raw
    from wganvo.errors import ConfigError

    if params is not None or Path("params.yaml").is_file():
        cfg = load_section("data", params or Path("params.yaml"))
    else:
        cfg = DataConfig()
    # The sources' own settings first: the data section is checked whole at every step, and
    # `--source local` is only valid once `--root` has given it a folder.
    cfg = dataclasses.replace(
        cfg,
        synthetic=_override(_override(cfg.synthetic, "--frames", frames=frames), "--seed", seed=seed),
        local=_override(cfg.local, "--root", root=root),
        kitti=_override(cfg.kitti, "--base-url", base_url=base_url),
    )
    cfg = _override(cfg, "--source", source=source)
    cfg = _override(cfg, "--sequence", sequences=tuple(sequence) if sequence else None)
    cfg = _override(cfg, "--camera", cameras=tuple(camera) if camera else None)
    cfg = _override(cfg, "--max-frames", max_frames=max_frames)
    for option, value, wanted in (
        ("--frames", frames, "synthetic"),
        ("--seed", seed, "synthetic"),
        ("--root", root, "local"),
        ("--base-url", base_url, "kitti"),
    ):
        if value is not None and cfg.source != wanted:
            raise ConfigError(f"{option}: applies to the {wanted} source, but data.source is {cfg.source!r}")
    real = (
        load_section("real", params or Path("params.yaml"))
        if params is not None or Path("params.yaml").is_file()
        else RealConfig()
    )
    if real.root:
        import os

        from wganvo.data.real import plan_with_real

        project = Path(os.environ.get("DVC_ROOT", Path.cwd()))  # DVC runs every stage in the project root
        staging = out.parent / f".{out.name}.source"
        build = plan_with_real(plan_raw(cfg, staging, cache, notice=echo), staging, out, real, project, cfg.max_frames)
    else:
        build = plan_raw(cfg, out, cache, notice=echo)
    bar = (
        _bytes_bar(build.label, build.total)
        if build.unit == "byte"
        else progress_bar(build.label, build.total, build.unit)
    )
    with bar as advance:
        notes = build.run(advance)
    _say(notes)
    echo(build.summary)


if __name__ == "__main__":
    typer.run(main)
