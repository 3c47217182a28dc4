"""The report's figures of the seed statistics (PNG, matplotlib Agg; evaluation/stats.py computes them).

- `seed_intervals_figure`: one panel per fold, one column per method: every seed's value as a
  point (labelled with its seed), and beside the points the mean with its bootstrap interval.
  A group of one seed shows its mean as a hollow marker and says that no interval exists.
- `paired_differences_figure`: one row per comparison A - B: every (fold, seed) pair's
  difference as a point (coloured by fold), the mean difference with its bootstrap interval, the
  zero line, and the Wilcoxon p and P(A better) beside it.

Colours per method are the project's (plots.COLOURS), so these figures read like the others.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from pathlib import Path

import numpy as np

from wganvo.evaluation.plots import COLOURS, pyplot, save
from wganvo.evaluation.stats import Comparison, Estimate, Observation

POINT_SPREAD = 0.22  # half the width, in method columns, over which a group's seeds are spread
INTERVAL_OFFSET = 0.32  # the interval stands this far right of the column's centre


def _offsets(n: int) -> np.ndarray:
    """(n,) fixed x offsets of n points in [-POINT_SPREAD, 0] (no random jitter: the figure is reproducible)."""
    return np.zeros(1) if n == 1 else np.linspace(-POINT_SPREAD, 0.0, n)


def _fmt_p(p: float | None) -> str:
    if p is None:
        return "p: none"
    return f"p = {p:.2g}" if p >= 1e-3 else "p < 0.001"


def seed_intervals_figure(
    path: str | Path,
    observations: Sequence[Observation],
    estimates: Mapping[tuple[str, str], Estimate],
    order: Sequence[str] | None = None,
    metric: str = "t_rel [%]",
    title: str = "",
) -> Path:
    """Per fold a panel; per method (in `order`, default first seen) its seeds' values and, beside
    them, the mean and bootstrap interval of `estimates[(fold, method)]` (stats.group_estimates)."""
    plt = pyplot()
    folds = list(dict.fromkeys(o.fold for o in observations))
    methods = list(order) if order is not None else list(dict.fromkeys(o.method for o in observations))
    fig, axes = plt.subplots(
        1,
        max(len(folds), 1),
        figsize=(1.2 + 1.25 * max(len(methods), 2) * max(len(folds), 1), 4.4),
        dpi=110,
        squeeze=False,
        sharey=True,
    )
    for ax, fold in zip(axes[0], folds, strict=False):
        for x, method in enumerate(methods):
            group = sorted((o for o in observations if o.fold == fold and o.method == method), key=lambda o: o.seed)
            if not group:
                continue
            colour = COLOURS.get(method, f"C{x}")
            values = np.array([o.value for o in group], np.float64)
            xs = x + _offsets(len(group))
            ax.scatter(xs, values, s=22, color=colour, alpha=0.75, zorder=3, edgecolor="none")
            for xi, o in zip(xs, group, strict=True):
                if np.isfinite(o.value):
                    ax.annotate(
                        str(o.seed),
                        (xi, o.value),
                        xytext=(-3, 0),
                        textcoords="offset points",
                        fontsize=6,
                        ha="right",
                        va="center",
                        color="0.35",
                    )
            est = estimates.get((fold, method))
            if est is None or est.mean is None:
                continue
            xm = x + INTERVAL_OFFSET
            if est.low is None:
                ax.scatter([xm], [est.mean], s=46, facecolor="white", edgecolor=colour, lw=1.5, zorder=4)
                ax.annotate(
                    "no interval\n(1 seed)",
                    (xm, est.mean),
                    xytext=(4, 0),
                    textcoords="offset points",
                    fontsize=6.5,
                    va="center",
                    color="0.25",
                )
            else:
                assert est.high is not None  # an interval has both ends
                ax.errorbar(
                    [xm],
                    [est.mean],
                    yerr=[[est.mean - est.low], [est.high - est.mean]],
                    fmt="D",
                    ms=5,
                    color=colour,
                    ecolor=colour,
                    elinewidth=2.0,
                    capsize=4,
                    zorder=4,
                )
        ax.set_xticks(range(len(methods)), methods, rotation=25, ha="right", fontsize=8)
        ax.set_xlim(-0.6, len(methods) + 0.1)  # room for "no interval" beside the last column
        ax.set_title(f"sequence {fold}", fontsize=10)
        ax.grid(True, axis="y", alpha=0.3)
    axes[0, 0].set_ylabel(metric)
    if not folds:
        axes[0, 0].text(0.5, 0.5, "no runs", ha="center", va="center", transform=axes[0, 0].transAxes)
    shown = [e for e in estimates.values() if e.low is not None]
    kind = f"{shown[0].interval} {shown[0].level:.0%} interval" if shown else "no intervals (one seed each)"
    default = f"{metric}: seeds (points, labelled) and mean with its {kind}"
    fig.suptitle(title or default, fontsize=10)
    fig.tight_layout()
    return save(fig, path)


def paired_differences_figure(
    path: str | Path,
    comparisons: Sequence[Comparison],
    metric: str = "t_rel [%]",
    title: str = "",
) -> Path:
    """Per comparison (stats.paired_comparison) a row: the (fold, seed) differences A - B, the mean
    difference and its interval, 0 marked; the Wilcoxon p and P(A better) written beside it."""
    plt = pyplot()
    rows = max(len(comparisons), 1)
    fig, ax = plt.subplots(figsize=(7.6, 1.2 + 0.85 * rows), dpi=110)
    folds = sorted({fold for c in comparisons for fold, _ in c.keys})
    for r, c in enumerate(comparisons):
        y = rows - 1 - r
        keys, d = c.keys, np.asarray(c.differences, np.float64)
        for k, fold in enumerate(folds):
            sel = np.array([key[0] == fold for key in keys], bool)
            if sel.any():
                ys = y + 0.18 + np.linspace(-0.06, 0.06, int(sel.sum()))
                ax.scatter(
                    d[sel],
                    ys,
                    s=18,
                    color=f"C{k}",
                    alpha=0.8,
                    edgecolor="none",
                    label=f"sequence {fold}" if r == 0 else None,
                )
        est = c.difference
        if est.mean is not None:
            if est.low is None:
                ax.scatter([est.mean], [y - 0.1], s=46, facecolor="white", edgecolor="black", lw=1.5, zorder=4)
            else:
                assert est.high is not None  # an interval has both ends
                ax.errorbar(
                    [est.mean],
                    [y - 0.1],
                    xerr=[[est.mean - est.low], [est.high - est.mean]],
                    fmt="D",
                    ms=5,
                    color="black",
                    elinewidth=2.0,
                    capsize=4,
                    zorder=4,
                )
        better = "A lower" if c.lower_is_better else "A higher"
        pi = f"P({better}): none" if c.p_improvement is None else f"P({better}) = {c.p_improvement:.2f}"
        interval = "no interval" if est.low is None else f"[{est.low:.2f}, {est.high:.2f}]"
        ax.annotate(
            f"n = {c.n_pairs}, {interval}\n{_fmt_p(c.wilcoxon.p)} ({c.wilcoxon.method}), {pi}",
            (1.01, y),
            xycoords=("axes fraction", "data"),
            fontsize=7,
            va="center",
        )
    ax.axvline(0.0, color="0.3", lw=1.0, ls="--")
    ax.set_yticks(range(rows), [f"{c.a}\n- {c.b}" for c in reversed(comparisons)] or [""], fontsize=7.5)
    ax.set_ylim(-0.6, rows - 0.4)
    ax.set_xlabel(f"paired difference of {metric} (same fold, same seed)")
    ax.grid(True, axis="x", alpha=0.3)
    if folds and comparisons:
        ax.legend(fontsize=7, loc="lower left", bbox_to_anchor=(0.0, 1.0), ncol=len(folds), frameon=False)
    if not comparisons:
        ax.text(0.5, 0.5, "no comparisons", ha="center", va="center", transform=ax.transAxes)
    if title:
        ax.set_title(title, fontsize=10, pad=18)
    fig.tight_layout()
    return save(fig, path)
