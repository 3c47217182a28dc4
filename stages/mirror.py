"""Mirror a frames table left-right, with mirrored poses and intrinsics (data/frames/XXm.arrow)."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated

import typer

from stages._common import ParamsOption, echo, stage


@stage
def main(
    frames: Annotated[Path, typer.Option("--frames", help="frames table of the sequence (XX.arrow)")],
    out: Annotated[Path, typer.Option("--out", help="mirrored frames table to write (XXm.arrow)")],
    params: ParamsOption = Path("params.yaml"),
) -> None:
    from wganvo.config import load_section
    from wganvo.data.mirror import mirror_table

    cfg = load_section("mirror", params)
    table = mirror_table(frames, out, paper_translation=cfg.paper_translation)
    how = "R and t (M T M)" if not cfg.paper_translation else "R only (the paper's eq. 5; t kept)"
    poses = f"poses mirrored: {how}" if table.poses is not None else "no poses"
    echo(f"{out}: {len(table)} frames of {table.sequence} flipped left-right, {poses}")
