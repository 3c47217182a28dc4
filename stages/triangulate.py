"""Triangulate stereo points of every frame (data/points/XX.arrow and the mirrored XXm.arrow)."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated

import typer

from stages._common import ParamsOption, check_ids, echo, progress_bar, stage


@stage
def main(
    raw: Annotated[Path, typer.Option("--raw", help="KITTI odometry folder (holds sequences/)")],
    sequence: Annotated[str, typer.Option("--sequence", help="sequence id, e.g. 08")],
    frames: Annotated[Path, typer.Option("--frames", help="the sequence's frames table (gives the crop box)")],
    features: Annotated[Path, typer.Option("--features", help="the sequence's features tables (data/features/XX)")],
    out: Annotated[Path, typer.Option("--out", help="points table to write (XX.arrow)")],
    out_mirrored: Annotated[Path, typer.Option("--out-mirrored", help="mirrored points table (XXm.arrow)")],
    params: ParamsOption = Path("params.yaml"),
    workers: Annotated[
        int | None, typer.Option("--workers", help="processes, 0: one per core (default: params triangulate.workers)")
    ] = None,
) -> None:
    check_ids(sequence=sequence)
    import time

    import numpy as np

    from wganvo.config import load_section, replace
    from wganvo.data.frames import open_frames
    from wganvo.data.triangulate import triangulate_sequence

    cfg = replace(load_section("triangulate", params), workers=workers)
    total = len(open_frames(frames))
    start = time.perf_counter()
    with progress_bar(f"triangulate {sequence}", total, "frames") as advance:
        points, _ = triangulate_sequence(raw, sequence, frames, features, out, out_mirrored, cfg, progress=advance)
    seconds = time.perf_counter() - start
    counts = points.counts if len(points) else np.zeros(1, np.int32)
    echo(
        f"{out} (+ {out_mirrored.name}): {len(points)} frames, {int(counts.sum())} points, per frame "
        f"min {int(counts.min())} / median {float(np.median(counts)):.0f} / max {int(counts.max())} "
        f"({len(points) / seconds:.1f} frames/s)"
    )
