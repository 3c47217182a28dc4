"""The report's tables in the paper's layout, rendered as Markdown and as HTML.

The paper's Tables 1-3 (types of training, against ORB-SLAM2, losses): one row per held-out
sequence and a mean row; per method a t_rel (%) and an r_rel (deg/100m) column; the smallest
error of each row and metric in bold (among the table's methods; the constant-motion reference
column is never bold). On real KITTI data each cell also shows the paper's published figure in
parentheses, `ours (paper)`. Beside them, `FRAME_SCALE_TABLE` scores every method with each frame's
translation at the ground truth's length (`frame_scale`, as TartanVO scores sim-to-real VO), the
figures published sim-to-real methods stand beside.
"""

from __future__ import annotations

import html
import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass

import numpy as np

from wganvo.evaluation.collect import FoldResults, MethodResult
from wganvo.evaluation.paper_results import paper_score


@dataclass(frozen=True)
class TableSpec:
    key: str
    title: str
    caption: str
    columns: tuple[tuple[str, str], ...]  # (method, label), compared (bold = best)
    reference: tuple[tuple[str, str], ...] = (("constant_motion", "Constant motion (ref.)"),)
    alignment: str | None = None  # None: each method's reported alignment; else that metrics block ('frame_scale')


PAPER_TABLES: tuple[TableSpec, ...] = (
    TableSpec(
        "training_types",
        "Types of training (the paper's Table 1)",
        "WGANVO (GAN pretraining, then pose regression), Only-VO (no adversarial training) and "
        "Simult. GAN+VO (both losses in the same step), all with L_beta. Unaligned: the methods "
        "claim metric scale.",
        (("wganvo_L_beta", "WGANVO"), ("only_vo_L_beta", "Only-VO"), ("simultaneous_L_beta", "Simult. GAN+VO")),
    ),
    TableSpec(
        "classical",
        "WGANVO against classical feature VO (the paper's Table 2, against ORB-SLAM2)",
        "Classical monocular VO (OpenCV SIFT + essential matrix) after Sim(3) Umeyama alignment, as the "
        "paper aligns monocular ORB-SLAM2; classical stereo VO (OpenCV SIFT + PnP) and WGANVO unaligned. "
        "The paper's figures in parentheses are ORB-SLAM2's (mono, stereo), not these baselines'.",
        (
            ("wganvo_L_beta", "WGANVO"),
            ("classical_mono", "Classical mono (Sim(3))"),
            ("classical_stereo", "Classical stereo"),
        ),
    ),
    TableSpec(
        "losses",
        "Loss functions (the paper's Table 3)",
        "WGANVO trained with L_beta (eq. 3) and with the reprojection loss L_p (eq. 7). Unaligned.",
        (("wganvo_L_beta", "L_beta"), ("wganvo_L_p", "L_p")),
    ),
)


CROSS_TABLE = TableSpec(
    "cross",
    "Cross-domain: trained on the pipeline's data, scored on another dataset",
    "Every fold's models scored on the sequences of `cross.root` (rows: fold -> sequence), exactly as "
    "on their held-out sequence: unaligned, classical mono after Sim(3). Constant motion moves by the "
    "fold's mean training motion.",
    (
        ("wganvo_L_beta", "WGANVO"),
        ("only_vo_L_beta", "Only-VO"),
        ("simultaneous_L_beta", "Simult."),
        ("wganvo_L_p", "WGANVO L_p"),
        ("classical_mono", "Classical mono (Sim(3))"),
        ("classical_stereo", "Classical stereo"),
    ),
)


FRAME_SCALE_TABLE = TableSpec(
    "frame_scale",
    "At ground-truth scale, frame by frame (TartanVO's scoring)",
    "Every method with each frame's relative translation rescaled to the ground truth's length before "
    "integrating (`kitti-eval --align frame_scale`), as TartanVO and other sim-to-real methods are scored: "
    "only the directions and rotations are the method's own, so r_rel equals the unaligned one. Constant "
    "motion at the true speed is a straight line along its mean direction.",
    (
        ("wganvo_L_beta", "WGANVO"),
        ("only_vo_L_beta", "Only-VO"),
        ("simultaneous_L_beta", "Simult."),
        ("wganvo_L_p", "WGANVO L_p"),
        ("classical_mono", "Classical mono"),
        ("classical_stereo", "Classical stereo"),
    ),
    alignment="frame_scale",
)


@dataclass(frozen=True)
class Cell:
    text: str
    bold: bool = False


@dataclass(frozen=True)
class Table:
    key: str
    title: str
    caption: str
    groups: tuple[str, ...]  # one label per method, each spanning t_rel and r_rel
    rows: tuple[tuple[str, tuple[Cell, ...]], ...]  # (row label, 2 cells per group)


def _fmt(value: float, paper: float | None, show_paper: bool) -> str:
    ours = "–" if not math.isfinite(value) else f"{value:.2f}"
    if not show_paper:
        return ours
    return f"{ours} ({'–' if paper is None or not math.isfinite(paper) else f'{paper:.2f}'})"


def _best(values: Sequence[float]) -> set[int]:
    finite = [v for v in values if math.isfinite(v)]
    if not finite:
        return set()
    low = min(finite)
    return {k for k, v in enumerate(values) if math.isfinite(v) and np.isclose(v, low, rtol=0, atol=5e-3)}


def _scores(method: MethodResult, alignment: str | None) -> tuple[float, float]:
    return (method.t_rel, method.r_rel) if alignment is None else method.aligned(alignment)


def _paper_pair(sequence: str, method: str) -> tuple[float | None, float | None]:
    score = paper_score(sequence, method)
    return (None, None) if score is None else score


def build_table(spec: TableSpec, results: Mapping[str, FoldResults], show_paper: bool) -> Table | None:
    """The table of `spec` over the folds in `results`; None when none of its methods was run."""
    present = [m for m in spec.columns if all(m[0] in r.methods for r in results.values())]
    if not present or not results:
        return None
    refs = [m for m in spec.reference if all(m[0] in r.methods for r in results.values())]
    columns = present + refs
    n_compared = len(present)

    def row(label: str, values: list[tuple[float, float]], papers: list[tuple[float | None, float | None]]):
        bold_t = _best([v[0] for v in values[:n_compared]])
        bold_r = _best([v[1] for v in values[:n_compared]])
        cells = []
        for k, ((t, r), (pt, pr)) in enumerate(zip(values, papers, strict=True)):
            paper_here = show_paper and k < n_compared
            cells.append(Cell(_fmt(t, pt, paper_here), k in bold_t))
            cells.append(Cell(_fmt(r, pr, paper_here), k in bold_r))
        return label, tuple(cells)

    rows = []
    per_fold: list[list[tuple[float, float]]] = []
    per_fold_paper: list[list[tuple[float | None, float | None]]] = []
    for fold, res in results.items():
        values = [_scores(res.methods[m], spec.alignment) for m, _ in columns]
        papers = [_paper_pair(fold, m) for m, _ in columns]
        per_fold.append(values)
        per_fold_paper.append(papers)
        rows.append(row(fold, values, papers))
    if len(results) > 1:
        means = [
            (
                float(np.mean([v[k][0] for v in per_fold])),
                float(np.mean([v[k][1] for v in per_fold])),
            )
            for k in range(len(columns))
        ]
        paper_means = []
        for k in range(len(columns)):
            pts = [p[k][0] for p in per_fold_paper]
            prs = [p[k][1] for p in per_fold_paper]
            paper_means.append(
                (
                    _mean_of_all(pts),
                    _mean_of_all(prs),
                )
            )
        rows.append(row("mean", means, paper_means))
    caption = spec.caption + (" Cells: ours (paper)." if show_paper else "")
    return Table(spec.key, spec.title, caption, tuple(label for _, label in columns), tuple(rows))


# --------------------------------------------------------------------------------------------
# Rendering

UNITS = ("t_rel (%)", "r_rel (deg/100m)")


def to_markdown(table: Table) -> str:
    header = ["Sequence"] + [f"{g} {u}" for g in table.groups for u in UNITS]
    lines = [f"### {table.title}", "", "| " + " | ".join(header) + " |", "|" + "---|" * len(header)]
    for label, cells in table.rows:
        label = f"**{label}**" if label == "mean" else label
        texts = [f"**{c.text}**" if c.bold else c.text for c in cells]
        lines.append("| " + " | ".join([label, *texts]) + " |")
    lines += ["", f"*{table.caption}*", ""]
    return "\n".join(lines)


def to_html(table: Table) -> str:
    e = html.escape
    top = "".join(f'<th colspan="2">{e(g)}</th>' for g in table.groups)
    sub = "".join(f"<th>{e(u)}</th>" for _ in table.groups for u in UNITS)
    body = []
    for label, cells in table.rows:
        tds = "".join(f"<td><b>{e(c.text)}</b></td>" if c.bold else f"<td>{e(c.text)}</td>" for c in cells)
        cls = ' class="mean"' if label == "mean" else ""
        body.append(f"<tr{cls}><th>{e(label)}</th>{tds}</tr>")
    return (
        f'<h3>{e(table.title)}</h3>\n<table>\n<thead><tr><th rowspan="2">Sequence</th>{top}</tr>'
        f"<tr>{sub}</tr></thead>\n<tbody>\n" + "\n".join(body) + "\n</tbody>\n</table>\n"
        f'<p class="caption">{e(table.caption)}</p>\n'
    )


def plain_table(header: Sequence[str], rows: Sequence[Sequence[str]]) -> tuple[str, str]:
    """A simple table as (markdown, html)."""
    md = ["| " + " | ".join(header) + " |", "|" + "---|" * len(header)]
    md += ["| " + " | ".join(r) + " |" for r in rows]
    e = html.escape
    ht = "<table>\n<thead><tr>" + "".join(f"<th>{e(h)}</th>" for h in header) + "</tr></thead>\n<tbody>\n"
    ht += "\n".join("<tr>" + "".join(f"<td>{e(c)}</td>" for c in r) + "</tr>" for r in rows)
    ht += "\n</tbody>\n</table>\n"
    return "\n".join(md) + "\n", ht


def _mean_of_all(values: list[float | None]) -> float | None:
    """The mean of `values`, or None when any is None."""
    known = [v for v in values if v is not None]
    return float(np.mean(known)) if len(known) == len(values) else None
