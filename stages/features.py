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
    params: ParamsOption = Path("params.yaml"),
    workers: Annotated[
        int | None, typer.Option("--workers", help="threads, 0: one per core (default: params features.workers)")
    ] = None,
) -> None:
    check_ids(sequence=sequence)
    import time

    from wganvo.config import load_section, replace
    from wganvo.data.keypoints import CAMERAS, detect_sequence
    from wganvo.data.kitti import read_sequence

    cfg = replace(load_section("features", params), workers=workers)
    seq = read_sequence(raw, sequence, cameras=CAMERAS)
    start = time.perf_counter()
    with progress_bar(f"features {sequence}", len(seq) + seq.stereo_frames, "images") as advance:
        tables = detect_sequence(raw, sequence, out, cfg, progress=advance)
    seconds = time.perf_counter() - start
    images = sum(len(t) for t in tables.values())
    keypoints = sum(int(t.offsets[-1]) if len(t) else 0 for t in tables.values())
    echo(
        f"{out}: {', '.join(f'{c} {len(t)} frames' for c, t in tables.items())}, "
        f"{keypoints / max(images, 1):.0f} keypoints an image ({images / seconds:.1f} images/s)"
    )
