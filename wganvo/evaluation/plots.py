"""Plots of trajectories and their errors (PNG, matplotlib's Agg backend, no screen needed).

`pyplot()` and `save()` are what every figure of the project is drawn and written with
(report_figures.py too): matplotlib is imported on first use only, and a figure appears under
its name only once it is completely written.
"""

from __future__ import annotations

from collections.abc import Mapping
from pathlib import Path

import numpy as np

from wganvo.evaluation.kitti_metric import LENGTHS, SegmentErrors
from wganvo.fsutil import atomic_path

# Fixed colours per method, so every figure of the report reads the same way.
COLOURS = {
    "ground truth": "black",
    "wganvo_L_beta": "tab:blue",
    "wganvo_L_p": "tab:cyan",
    "only_vo_L_beta": "tab:orange",
    "simultaneous_L_beta": "tab:purple",
    "constant_motion": "tab:gray",
    "classical_mono": "tab:green",
    "classical_stereo": "tab:red",
}


def pyplot():
    """matplotlib.pyplot on the Agg backend (imported here, not at start-up: most commands draw nothing)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def save(fig, path: str | Path) -> Path:
    """Write `fig` to `path` atomically (the format from the suffix) and close it."""
    with atomic_path(path) as tmp:
        fig.savefig(tmp)
    pyplot().close(fig)
    return Path(path)


def plot_trajectories_topdown(
    path: str | Path,
    gt: np.ndarray | None,
    estimates: Mapping[str, np.ndarray],
    title: str = "",
) -> Path:
    """Top-down (x-z) view of ground truth (None: none known) and estimates, (N, 4, 4) each, equal axes."""
    plt = pyplot()
    fig, ax = plt.subplots(figsize=(6.4, 6.0), dpi=110)
    if gt is not None:
        # Ground truth dashed and on top: an accurate estimate would otherwise hide it.
        ax.plot(gt[:, 0, 3], gt[:, 2, 3], color="black", lw=1.6, ls="--", zorder=4, label="ground truth")
    first = gt if gt is not None else next(iter(estimates.values()))
    ax.plot(first[0, 0, 3], first[0, 2, 3], "ko", ms=6, zorder=5, label="start")
    for k, (name, poses) in enumerate(estimates.items()):
        colour = COLOURS.get(name, f"C{k}")
        ax.plot(poses[:, 0, 3], poses[:, 2, 3], color=colour, lw=1.4, label=name)
    ax.set_xlabel("x [m]")
    ax.set_ylabel("z [m]")
    ax.set_aspect("equal", adjustable="datalim")
    ax.grid(True, alpha=0.3)
    ax.legend(loc="best", fontsize=8)
    if title:
        ax.set_title(title)
    fig.tight_layout()
    return save(fig, path)


def plot_errors_by_length(path: str | Path, errors: SegmentErrors, title: str = "") -> Path:
    """t_rel (%) and r_rel (deg/100m) against segment length (100..800 m), as the devkit plots them."""
    plt = pyplot()
    by_length = errors.by_length()
    lengths = [length for length in LENGTHS if length in by_length]
    fig, (ax_t, ax_r) = plt.subplots(1, 2, figsize=(9.0, 3.6), dpi=110)
    if lengths:
        t = [by_length[length][0] for length in lengths]
        r = [by_length[length][1] for length in lengths]
        ax_t.plot(lengths, t, "o-", color="tab:blue")
        ax_r.plot(lengths, r, "o-", color="tab:red")
    else:
        for ax in (ax_t, ax_r):
            ax.text(
                0.5,
                0.5,
                "trajectory shorter than 100 m:\nno segments",
                ha="center",
                va="center",
                transform=ax.transAxes,
            )
    ax_t.set_xlabel("segment length [m]")
    ax_t.set_ylabel("translation error [%]")
    ax_r.set_xlabel("segment length [m]")
    ax_r.set_ylabel("rotation error [deg/100m]")
    for ax in (ax_t, ax_r):
        ax.grid(True, alpha=0.3)
        ax.set_xlim(50, 850)
        ax.set_ylim(bottom=0)
    if title:
        fig.suptitle(title)
    fig.tight_layout()
    return save(fig, path)


def trajectory_columns(poses: np.ndarray) -> dict[str, np.ndarray]:
    """{frame, x, y, z} of (N, 4, 4) poses: the camera centres in metres (a trajectory plot as data)."""
    return {"frame": np.arange(len(poses)), "x": poses[:, 0, 3], "y": poses[:, 1, 3], "z": poses[:, 2, 3]}
