"""Write a run's figures into docs/results.md (and the README's headline block), from the run's own outputs.

Not a DVC stage: run it after a run, in the repository, and commit what it writes. It reads the
project's reports/summary.json (and reports/claim.json when there), params.yaml, the last repro of
.dvc/tmp/wganvo-timings.jsonl (what `wganvo timings` shows) and the project's git commit, and writes
section NAME of the results page, between `<!-- results:NAME -->` and `<!-- /results:NAME -->`: a run
line (commit, dirty files, date, this machine's CPU, cores and memory, folds, runs, seeds, data.source,
the profile the params are on, how many stages ran at once), the headline table (t_rel % and r_rel
deg/100m per method and held-out sequence and their mean; unaligned, classical mono after Sim(3)), the
other alignments and the cross-evaluation where summary.json has them, the seed statistics (means, 95 %
intervals and paired comparisons; with one seed, a line saying no interval exists), with real frames
in training the frames each fold's runs learnt from, with --against the paired differences to another
finished project (per method and scoring, over the (fold, seed) pairs both ran), the timings (per
stage wall, CPU, share; total; DVC's own time) and the report's trajectory (held-out and
cross-evaluated) and seeds figures, copied to <page folder>/images/results/NAME/. The page is created
when missing; every other section stays byte for byte. With --readme, the README's block
`<!-- results:NAME:headline -->` ... `<!-- /results:NAME:headline -->` gets the same headline numbers and a
link to the section; a README without that block is left untouched. Running it twice changes nothing.

Bad input (no summary.json, a marker opened but not closed, a NAME with odd characters) is one line
naming the file or option, exit 2, and nothing written.
"""

from __future__ import annotations

from pathlib import Path
from typing import Annotated

import typer

from stages._common import echo, stage


@stage
def main(
    section: Annotated[
        str, typer.Option("--section", help="the section's NAME (lowercase words joined by - or _: default, sim2real)")
    ],
    project: Annotated[
        Path, typer.Option("--project", help="the run's DVC project: reports/, params.yaml, .dvc/tmp/")
    ] = Path("."),
    out: Annotated[Path, typer.Option("--out", help="the results page (created when missing)")] = Path(
        "docs/results.md"
    ),
    readme: Annotated[
        Path | None, typer.Option("--readme", help="a README whose results:NAME:headline block to rewrite")
    ] = None,
    title: Annotated[str | None, typer.Option("--title", help="the section's heading (default: The NAME run)")] = None,
    note: Annotated[
        str | None,
        typer.Option("--note", help="one line on the run line: what its files cannot say (e.g. the cores were shared)"),
    ] = None,
    against: Annotated[
        Path | None,
        typer.Option(
            "--against",
            help="another finished project (e.g. the same fold on synthetic data alone): paired with this one by "
            "fold, method and seed, in the section's 'Against' part",
        ),
    ] = None,
    against_title: Annotated[
        str | None, typer.Option("--against-title", help="what the other project is, in words (default: its folder)")
    ] = None,
) -> None:
    from wganvo.evaluation.results import write_results

    written = write_results(project, section, out, readme, title, note, against, against_title)
    echo(f"{written.out}: section {section} written, {len(written.figures)} figure(s) in its images folder")
    if readme is not None:
        if written.readme is None:
            echo(f"{readme}: no <!-- results:{section}:headline --> block, left untouched")
        else:
            echo(f"{readme}: headline block of {section} rewritten")
