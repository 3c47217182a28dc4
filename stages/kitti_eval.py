"""Score KITTI-format trajectories with the KITTI odometry metric (t_rel, r_rel, ATE, RPE).

Pose files are XX.txt, 12 numbers a line (or 13 with a leading frame index). t_rel [%] and r_rel
[deg/100m] are the devkit's: segments of 100..800 m starting every 10 frames, a sequence's score the mean
over its segments, several sequences pooled over all their segments; ATE [m] of the aligned trajectory, RPE
the mean error of consecutive pairs [m, deg]. Monocular estimates have no metric scale: score them with
`--align sim3` (as the common Python port's published figures are) or `--align frame_scale`.
"""

from __future__ import annotations

from enum import StrEnum
from pathlib import Path
from typing import Annotated

import typer

from stages._common import check_ids, stage


class Align(StrEnum):
    none = "none"
    se3 = "se3"
    sim3 = "sim3"
    scale = "scale"
    frame_scale = "frame_scale"  # every frame's translation at the ground truth's length (TartanVO's scoring)


@stage
def main(
    gt: Annotated[Path, typer.Option("--gt", help="folder of ground-truth XX.txt pose files")],
    est: Annotated[Path, typer.Option("--est", help="folder of estimated XX.txt pose files")],
    seq: Annotated[
        list[str] | None, typer.Option("--seq", help="sequence id to score (repeatable); default: all in --est")
    ] = None,
    align: Annotated[
        Align,
        typer.Option(
            "--align",
            help="alignment before scoring: none, se3, sim3 (Umeyama), scale (one factor), frame_scale (every "
            "frame's translation at the ground truth's length, as TartanVO scores)",
        ),
    ] = Align.none,
    json_out: Annotated[Path | None, typer.Option("--json", help="write the scores as JSON here")] = None,
    plots: Annotated[Path | None, typer.Option("--plots", help="write per-sequence PNG plots here")] = None,
) -> None:
    check_ids(seq=seq)  # ids, before they become paths: '../gt/00' is no sequence
    import json

    from rich.console import Console
    from rich.markup import escape
    from rich.table import Table

    from wganvo.evaluation.kitti_eval import evaluate_directories
    from wganvo.fsutil import atomic_open, check_outputs

    check_outputs([json_out], [plots])  # both before either is written
    result = evaluate_directories(gt, est, seq, align.value)

    table = Table(title=f"KITTI odometry metric (align: {result.align})")
    for col in ("sequence", "t_rel [%]", "r_rel [deg/100m]", "ATE [m]", "RPE t [m]", "RPE r [deg]", "segments"):
        table.add_column(escape(col), justify="right")  # "[m]" is no markup
    for sid, s in result.scores.items():
        table.add_row(
            sid, f"{s.t_rel:.4f}", f"{s.r_rel:.4f}", f"{s.ate:.4f}", f"{s.rpe_t:.4f}", f"{s.rpe_r:.4f}", str(s.segments)
        )
    if len(result.scores) > 1:
        p = result.pooled
        table.add_row("pooled", f"{p['t_rel']:.4f}", f"{p['r_rel']:.4f}", "", "", "", str(p["segments"]), style="bold")
    Console().print(table)

    if json_out is not None:
        with atomic_open(json_out, "w") as f:
            json.dump(result.to_json(), f, indent=2)
            f.write("\n")
    if plots is not None:
        from wganvo.evaluation.plots import plot_errors_by_length, plot_trajectories_topdown

        plots.mkdir(parents=True, exist_ok=True)
        for sid, s in result.scores.items():
            plot_trajectories_topdown(
                plots / f"{sid}_trajectory.png",
                s.gt_anchored,
                {"estimate": s.est_aligned},
                title=f"sequence {sid} (align: {result.align})",
            )
            plot_errors_by_length(plots / f"{sid}_errors.png", s.errors, title=f"sequence {sid}")
