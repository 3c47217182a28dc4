"""Detect SIFT once on every frame of both cameras (data/features/XX/image_0.arrow and image_1.arrow)."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated

import typer

from stages._common import ParamsOption, check_ids, echo, progress_bar, stage


@stage
def main(
    raw: Annotated[Path, typer.Option("--raw", help="KITTI odometry folder (holds sequences/)")],
    sequence: Annotated[str, typer.Option("--sequence", help="sequence id, e.g. 08")],
    out: Annotated[Path, typer.Option("--out", help="folder of the sequence's features tables (data/features/XX)")],
    frames: Annotated[
        Path | None,
        typer.Option(
            "--frames",
            help="the sequence's frames table: detect only in triangulation's windows of its crop box, unless the "
            "sequence is one of params' folds (the baselines read whole frames); none: whole frames",
        ),
    ] = None,
    whole: Annotated[bool, typer.Option("--whole/--no-whole", help="whole frames, even with --frames")] = False,
    params: ParamsOption = Path("params.yaml"),
    workers: Annotated[
        int | None, typer.Option("--workers", help="threads, 0: one per core (default: params features.workers)")
    ] = None,
) -> None:
    check_ids(sequence=sequence)
    import time

    from wganvo.config import load_params, replace
    from wganvo.data.keypoints import CAMERAS, detect_sequence, sequence_windows
    from wganvo.data.kitti import read_sequence

    p = load_params(params)
    cfg = replace(p.features, workers=workers)
    windows = None
    if frames is not None and not whole and sequence not in p.folds:
        windows = sequence_windows(raw, sequence, frames, p.triangulate.min_depth, p.triangulate.max_dy)
    seq = read_sequence(raw, sequence, cameras=CAMERAS)
    start = time.perf_counter()
    with progress_bar(f"features {sequence}", len(seq) + seq.stereo_frames, "images") as advance:
        tables = detect_sequence(raw, sequence, out, cfg, progress=advance, windows=windows)
    seconds = time.perf_counter() - start
    images = sum(len(t) for t in tables.values())
    keypoints = sum(int(t.offsets[-1]) if len(t) else 0 for t in tables.values())
    where = "whole frames" if windows is None else ", ".join(f"{c} x {w[0][0]}..{w[0][1]}" for c, w in windows.items())
    echo(
        f"{out}: {', '.join(f'{c} {len(t)} frames' for c, t in tables.items())} ({where}), "
        f"{keypoints / max(images, 1):.0f} keypoints an image ({images / seconds:.1f} images/s)"
    )
