"""Print where the time of the last `dvc repro` went: every stage's wall and CPU time, and DVC's own."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated

import typer

from stages._common import stage


@stage
def main(
    project: Annotated[Path, typer.Option("--project", help="the DVC project (holds .dvc/)")] = Path("."),
    each: Annotated[
        bool, typer.Option("--each/--no-each", help="one row per stage instance (preprocess@03, ...)")
    ] = False,
) -> None:
    from wganvo.errors import DataError
    from wganvo.timings import LOG, breakdown, how_it_ran, last_repro, read_log, seed_cost

    records = last_repro(read_log(project / LOG))
    if not records:
        raise DataError(f"{project / LOG}: no stage of a repro recorded yet (run `wganvo repro` or `dvc repro` first)")
    result = breakdown(records, group=not each)
    print(f"last repro: {how_it_ran(records)}")
    print(result.table())
    if cost := seed_cost(records):
        print(cost)
