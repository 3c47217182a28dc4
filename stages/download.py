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


# Command-line option -> the params key it sets (a bad value is blamed on the option, a bad key of the
# file on the key).
OPTION_KEYS = {
    "--source": "data.source",
    "--sequence": "data.sequences",
    "--camera": "data.cameras",
    "--max-frames": "data.max_frames",
    "--frames": "data.synthetic.frames",
    "--seed": "data.synthetic.seed",
    "--root": "data.local.root",
    "--base-url": "data.kitti.base_url",
}


def _load(params: Path | None, options: dict[str, object]):
    """(data section, real section, folds) of the params file (or every default: `params` None) with the options'
    values in place of its keys, validated as the loader validates, so that an option can fill what the file
    leaves empty (`--root` for an empty data.local.root) and an error names what is wrong: the option whose
    value it is, else the file's key. The rest of the file is checked with the file's own data.sequences
    (the folds are of those; `--sequence` picks what to download)."""
    from collections.abc import Mapping

    from wganvo.config import MOVED_KEYS, PER_STAGE_KEYS, DataConfig, Params, load_params
    from wganvo.errors import ConfigError
    from wganvo.schema import from_dict, read_yaml

    data = read_yaml(params) if params is not None else {}
    if data is None:
        data = {}
    if not isinstance(data, Mapping) or any(
        isinstance(data.get(section), Mapping) and key in data[section] for section, key in PER_STAGE_KEYS
    ):
        load_params(params)  # raises the loader's own message
    section = data.get("data") or {}  # `data:` alone is an empty section
    section = dict(section) if isinstance(section, Mapping) else section
    given = {OPTION_KEYS[o]: o for o, v in options.items() if v is not None}
    if isinstance(section, Mapping):
        for key, option in given.items():
            node = section
            *parents, last = key.split(".")[1:]
            for name in parents:
                node[name] = dict(node[name]) if isinstance(node.get(name), Mapping) else {}
                node = node[name]
            node[last] = options[option]
    whole = dict(data)
    if isinstance(section, Mapping):
        whole["data"] = {k: v for k, v in section.items() if k != "sequences"}
        if isinstance(data.get("data"), Mapping) and "sequences" in data["data"]:
            whole["data"]["sequences"] = data["data"]["sequences"]
    try:
        cfg = from_dict(DataConfig, section, "data", MOVED_KEYS) if isinstance(section, Mapping) else None
        p = from_dict(Params, whole, "", MOVED_KEYS)
    except ConfigError as e:
        key, _, rest = str(e).partition(": ")
        base = key.split("[", 1)[0]
        if base in given:
            raise ConfigError(f"{given[base]}: {rest}") from None
        where = f"{params}: " if params is not None else ""
        hint = next((f" (or pass {o})" for o, k in OPTION_KEYS.items() if k == base), "")
        raise ConfigError(f"{where}{e}{hint}") from None
    try:  # the real section as the loader gives it (when the file alone is valid: it may lack what an option gives)
        real = load_params(params).real if params is not None else p.real
    except ConfigError:
        real = p.real
    return cfg or p.data, real, p.folds


def _say(notes: list[str]) -> None:
    """Each note as exactly one line on stderr (rich would wrap it at the terminal's width)."""
    import sys

    for note in notes:
        print(note, file=sys.stderr)


@stage
def main(
    out: Annotated[Path, typer.Option("--out", help="output folder (KITTI layout), replaced atomically")],
    source: Annotated[
        str | None, typer.Option("--source", help="synthetic | kitti | local (default: params data.source)")
    ] = None,
    sequence: Annotated[
        list[str] | None,
        typer.Option("--sequence", help="sequence id, e.g. 08, repeatable (default: params data.sequences)"),
    ] = None,
    camera: Annotated[
        list[str] | None, typer.Option("--camera", help="image_0..image_3, repeatable (default: params data.cameras)")
    ] = None,
    frames: Annotated[
        int | None,
        typer.Option("--frames", help="synthetic: frames per sequence (default: params data.synthetic.frames)"),
    ] = None,
    max_frames: Annotated[
        int | None,
        typer.Option(
            "--max-frames", help="only the first N frames of every sequence, 0: all (default: params data.max_frames)"
        ),
    ] = None,
    seed: Annotated[
        int | None, typer.Option("--seed", help="synthetic: random seed (default: params data.synthetic.seed)")
    ] = None,
    root: Annotated[
        str | None, typer.Option("--root", help="local: the KITTI odometry folder (default: params data.local.root)")
    ] = None,
    base_url: Annotated[
        str | None,
        typer.Option("--base-url", help="kitti: archive host or mirror (default: params data.kitti.base_url)"),
    ] = None,
    cache: Annotated[
        Path, typer.Option("--cache", help="kitti: download cache (partial and verified members), kept for resume")
    ] = Path("data/.download-cache"),
    params: Annotated[
        Path | None, typer.Option("--params", help="params file (default: params.yaml if present, else defaults)")
    ] = None,
) -> None:
    from wganvo.data.sources import plan_raw
    from wganvo.errors import ConfigError

    if params is None and Path("params.yaml").is_file():
        params = Path("params.yaml")
    options = {
        "--source": source,
        "--sequence": list(sequence) if sequence else None,
        "--camera": list(camera) if camera else None,
        "--max-frames": max_frames,
        "--frames": frames,
        "--seed": seed,
        "--root": root,
        "--base-url": base_url,
    }
    cfg, real, p_folds = _load(params, options)
    for option, wanted in (
        ("--frames", "synthetic"),
        ("--seed", "synthetic"),
        ("--root", "local"),
        ("--base-url", "kitti"),
    ):
        if options[option] is not None and cfg.source != wanted:
            raise ConfigError(f"{option}: applies to the {wanted} source, but data.source is {cfg.source!r}")
    if real.root:
        import os

        from wganvo.data.real import plan_with_real

        project = Path(os.environ.get("DVC_ROOT", Path.cwd()))  # DVC runs every stage in the project root
        staging = out.parent / f".{out.name}.source"
        build = plan_with_real(
            plan_raw(cfg, staging, cache, notice=echo), staging, out, real, project, cfg.max_frames, p_folds
        )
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
