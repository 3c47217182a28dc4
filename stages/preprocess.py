"""Crop and resize a sequence's left grey frames into the frames table (data/frames/XX.arrow)."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated

import typer

from stages._common import ParamsOption, check_ids, echo, progress_bar, stage


@stage
def main(
    raw: Annotated[Path, typer.Option("--raw", help="KITTI odometry folder (holds sequences/ and poses/)")],
    sequence: Annotated[str, typer.Option("--sequence", help="sequence id, e.g. 08")],
    out: Annotated[Path, typer.Option("--out", help="frames table to write (Arrow IPC)")],
    params: ParamsOption = Path("params.yaml"),
    workers: Annotated[
        int | None,
        typer.Option("--workers", help="decoding threads, 0: one per core (default: params preprocess.workers)"),
    ] = None,
) -> None:
    check_ids(sequence=sequence)
    import time

    from wganvo.config import load_section, replace
    from wganvo.data.kitti import list_frames, sequence_dir
    from wganvo.data.preprocess import preprocess_sequence

    cfg = replace(load_section("preprocess", params), workers=workers)
    camera = sequence_dir(raw, sequence) / "image_0"
    total = len(list_frames(camera)) if camera.is_dir() else None
    start = time.perf_counter()
    with progress_bar(f"preprocess {sequence}", total, "frames") as advance:
        table = preprocess_sequence(raw, sequence, out, cfg, progress=advance)
    seconds = time.perf_counter() - start
    w, h = table.native_size
    echo(
        f"{out}: {len(table)} frames {w}x{h} -> crop {table.crop_box} -> {table.image_size[0]}x"
        f"{table.image_size[1]}, {'with' if table.poses is not None else 'no'} poses "
        f"({len(table) / seconds:.0f} frames/s)"
    )
