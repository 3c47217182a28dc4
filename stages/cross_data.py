"""Link one sequence of the cross-evaluation folder (cross.root) and preprocess it into a frames table.

dvc.yaml's cross_data stage runs it for each sequence of cross.sequences (none while that list is
empty): data/cross/raw/SEQ (links in the KITTI layout) and data/cross/frames/SEQ.arrow, preprocessed
as the training data is, for the cross_evaluate and cross_baselines stages ("trained on X, tested on Y").
"""

from __future__ import annotations

from pathlib import Path
from typing import Annotated

import typer

from stages._common import ParamsOption, check_ids, echo, progress_bar, stage


@stage
def main(
    sequence: Annotated[str, typer.Option("--sequence", help="sequence id of cross.sequences, e.g. 00")],
    raw: Annotated[Path, typer.Option("--raw", help="output: its raw folder of links (KITTI layout)")],
    out: Annotated[Path, typer.Option("--out", help="output: its frames table (Arrow IPC)")],
    params: ParamsOption = Path("params.yaml"),
) -> None:
    check_ids(sequence=sequence)
    import os

    from wganvo.config import load_params
    from wganvo.data.cross import prepare_cross_sequence

    p = load_params(params)
    project = Path(os.environ.get("DVC_ROOT", Path.cwd()))  # DVC runs every stage in the project root
    with progress_bar(f"cross {sequence}", None, "frames") as advance:
        table, notes = prepare_cross_sequence(p.cross, p.preprocess, project, sequence, raw, out, progress=advance)
    for note in notes:
        echo(note)
    echo(
        f"{out}: {len(table)} frames of {p.cross.root} sequence {sequence} "
        f"({'with' if table.poses is not None else 'no'} poses)"
    )
