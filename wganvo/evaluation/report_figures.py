"""The report's figures (PNG, matplotlib Agg): trajectories of a fold, per-frame time boxplots,
training curves, generated sample pairs, and the KID of the GAN's snapshots along its pretraining.

Trajectories are drawn as each method is scored: monocular VO after its Sim(3) alignment (it has
no scale), every other method as estimated (paper, Fig. 4). The time boxplot pools every fold's
per-frame times, one box per method (paper, Fig. 5).
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from pathlib import Path

import numpy as np

from wganvo.data.kitti import read_pose_file
from wganvo.errors import DataError
from wganvo.evaluation.collect import FoldResults
from wganvo.evaluation.kitti_metric import score_trajectory
from wganvo.evaluation.plots import COLOURS, plot_trajectories_topdown, pyplot, save


def fold_trajectories(path: Path, gt: np.ndarray, fold: FoldResults, order: Sequence[str]) -> Path:
    """Ground truth and every method of one fold, top-down (x-z)."""
    gt = np.linalg.inv(gt[0]) @ gt  # every trajectory starts at the identity
    shown = {}
    for name in order:
        if name not in fold.methods:
            continue
        result = fold.methods[name]
        trajectory = read_pose_file(result.trajectory_path)
        poses, frames = trajectory.poses, trajectory.frames
        # Shorter is allowed only with frame indices (the stereo baseline covers the frames that
        # have a right image): as in the KITTI devkit, a count of its own is an error otherwise.
        if not trajectory.indexed and len(poses) != len(gt):
            raise DataError(
                f"{result.trajectory_path}: {len(poses)} poses for {len(gt)} ground-truth frames, and no frame "
                "indices (13 numbers a line) saying which frames they are"
            )
        if result.reported == "sim3":
            poses = score_trajectory(gt, poses, frames, align="sim3", name=str(result.trajectory_path)).est_aligned
        shown[name] = poses
    return plot_trajectories_topdown(path, gt, shown, title=f"sequence {fold.sequence} (classical_mono Sim(3)-aligned)")


def timing_boxplot(path: Path, times_ms: Mapping[str, np.ndarray], title: str = "") -> Path:
    """One box per method of its per-frame times (ms), log scale."""
    plt = pyplot()
    names = [n for n, v in times_ms.items() if len(v)]
    fig, ax = plt.subplots(figsize=(1.6 + 1.3 * max(len(names), 1), 4.2), dpi=110)
    if names:
        parts = ax.boxplot([times_ms[n] for n in names], showfliers=True, patch_artist=True)
        ax.set_xticks(range(1, len(names) + 1), names, rotation=25, ha="right")
        for box, name in zip(parts["boxes"], names, strict=True):
            box.set_facecolor(COLOURS.get(name, "tab:blue"))
            box.set_alpha(0.55)
        ax.set_yscale("log")
        from matplotlib.ticker import LogLocator, NullFormatter, ScalarFormatter

        # plain numbers (1, 2, 5, 10, 20, ...) instead of 2 x 10^0
        ax.yaxis.set_major_locator(LogLocator(base=10, subs=(1.0, 2.0, 5.0)))
        ax.yaxis.set_major_formatter(ScalarFormatter())
        ax.yaxis.set_minor_formatter(NullFormatter())
    ax.set_ylabel("time per frame [ms]")
    ax.grid(True, axis="y", alpha=0.3, which="both")
    if title:
        ax.set_title(title)
    fig.tight_layout()
    return save(fig, path)


def training_curves(
    path: Path, curves: Mapping[str, Mapping[str, tuple[np.ndarray, np.ndarray]]], title: str = ""
) -> Path:
    """One panel per metric key, one line per run: curves[run][key] = (steps, values)."""
    plt = pyplot()
    keys: list[str] = []
    for per_run in curves.values():
        keys.extend(k for k in per_run if k not in keys)
    n = max(len(keys), 1)
    cols = min(n, 3)
    rows = -(-n // cols)
    fig, axes = plt.subplots(rows, cols, figsize=(4.2 * cols, 3.2 * rows), dpi=100, squeeze=False)
    for ax, key in zip(axes.ravel(), keys, strict=False):
        for k, (run, per_run) in enumerate(curves.items()):
            if key in per_run:
                steps, values = per_run[key]
                ax.plot(steps, values, color=COLOURS.get(run, f"C{k}"), lw=1.2, label=run)
        ax.set_title(key, fontsize=9)
        ax.set_xlabel("step")
        ax.grid(True, alpha=0.3)
        finite = np.concatenate([v for r in curves.values() if key in r for v in [np.asarray(r[key][1])]])
        finite = finite[np.isfinite(finite)]
        if finite.size and finite.min() > 0 and finite.max() / finite.min() > 50:
            ax.set_yscale("log")
        ax.legend(fontsize=7)
    for ax in axes.ravel()[len(keys) :]:
        ax.axis("off")
    if not keys:
        axes[0, 0].text(0.5, 0.5, "no training curves found", ha="center", va="center")
    if title:
        fig.suptitle(title)
    fig.tight_layout()
    return save(fig, path)


def kid_curves(path: Path, quality: Mapping[str, Mapping[int, Mapping]], title: str = "") -> Path:
    """KID +- its spread over subsets vs the generator step, one line per fold and seed:
    quality[fold][seed] is the gan_quality stage's quality.json."""
    plt = pyplot()
    fig, ax = plt.subplots(figsize=(6.4, 3.8), dpi=110)
    k = 0
    for fold, seeds in quality.items():
        for seed, doc in seeds.items():
            steps = sorted(int(s) for s in doc["snapshots"])
            rows = [doc["snapshots"][str(s)] for s in steps]
            kid = np.array([r.get("kid", np.nan) for r in rows], float)
            std = np.array([r.get("kid_std", np.nan) for r in rows], float)
            style = {"marker": "o", "ms": 3, "lw": 1.2, "capsize": 2, "color": f"C{k}"}
            ax.errorbar(steps, kid, yerr=std, label=f"{fold} s{seed}", **style)
            k += 1
    ax.axhline(0.0, color="black", lw=0.8, ls="--")
    ax.set_xlabel("generator step")
    ax.set_ylabel("KID (standardised features)")
    ax.grid(True, alpha=0.3)
    ax.legend(fontsize=7, title="fold, seed", title_fontsize=7)
    if title:
        ax.set_title(title, fontsize=9)
    fig.tight_layout()
    return save(fig, path)
