"""The three sources of the raw dataset (`data.source`) and the checks every one of them shares.

    synthetic   rendered in KITTI's layout and camera model (`wganvo.data.synthetic`), any id, poses for all
    kitti       the official archives, only the chosen members fetched (`wganvo.data.download`)
    local       an existing KITTI folder, linked file by file (`wganvo.data.local`)

KITTI odometry has sequences 00-21, of which 00-10 have ground-truth poses. The output of every
source is validated the same way (`local.validate_tree`) before it appears, atomically; `plan_raw`
plans the build of whichever source `data.source` names.
"""

from __future__ import annotations

import os
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

from wganvo.config import KITTI_SEQUENCES, DataConfig
from wganvo.data.kitti import CAMERAS
from wganvo.fsutil import check_output
from wganvo.progress import ProgressFn

COLOR_CAMERAS = ("image_2", "image_3")


def output_cameras(cfg: DataConfig) -> tuple[str, ...]:
    """The cameras the output holds, in KITTI order: `data.cameras`, plus image_2 and image_3
    when `data.kitti.color` asks the kitti source for the colour archive."""
    cams = set(cfg.cameras)
    if cfg.source == "kitti" and cfg.kitti.color:
        cams.update(COLOR_CAMERAS)
    return tuple(c for c in CAMERAS if c in cams)


def with_ground_truth(cfg: DataConfig) -> tuple[str, ...]:
    """The chosen sequences that have (and so must come with) poses: all for synthetic, 00-10 for KITTI."""
    if cfg.source == "synthetic":
        return tuple(cfg.sequences)
    return tuple(s for s in cfg.sequences if s in KITTI_SEQUENCES)


def synthetic_frames(cfg: DataConfig) -> int:
    """Frames rendered per synthetic sequence: `data.synthetic.frames`, at most `data.max_frames`.

    The renderer plans a sequence's drive for its length, so a capped sequence is a shorter drive
    through the same kind of world, not the first frames of the longer one.
    """
    n = cfg.synthetic.frames
    return min(n, cfg.max_frames) if cfg.max_frames > 0 else n


def build_synthetic(cfg: DataConfig, out: str | os.PathLike[str], progress: ProgressFn | None = None) -> None:
    """Render the synthetic dataset into `out`, validated, atomically (progress: the renderer's units)."""
    import dataclasses

    from wganvo.data.local import renamed_errors, validate_tree
    from wganvo.data.synthetic.dataset import render_dataset
    from wganvo.fsutil import atomic_dir

    out = Path(out)
    synthetic = dataclasses.replace(cfg.synthetic, frames=synthetic_frames(cfg))
    with atomic_dir(out) as tmp, renamed_errors(tmp, out):
        render_dataset(tmp, cfg.sequences, cfg.cameras, synthetic, progress)
        validate_tree(tmp, cfg.sequences, cfg.cameras, with_ground_truth(cfg))


@dataclass(frozen=True)
class RawBuild:
    """Building the raw dataset from `data.source`, planned: what to show while it runs, and the run."""

    label: str  # 'render', 'download' or 'check'
    total: int  # progress units in all
    unit: str  # 'frame' or 'byte'
    run: Callable[[ProgressFn | None], list[str]]  # builds it; returns lines to say (partial sequences)
    summary: str  # what was built, where


def plan_raw(cfg: DataConfig, out: Path, cache: Path, notice: Callable[[str], None] | None = None) -> RawBuild:
    """The build of `out` from `cfg.source` (the kitti source reads the archive indexes here, saying so
    through `notice`; `cache` is its download cache)."""
    check_output(out, folder=True)  # before a download or a render of hours
    seqs = ", ".join(cfg.sequences)
    if cfg.source == "synthetic":
        n = synthetic_frames(cfg)

        def render(progress: ProgressFn | None) -> list[str]:
            build_synthetic(cfg, out, progress)
            return []  # every sequence rendered whole: nothing to say

        what = f"synthetic sequences {seqs} ({n} frames each, seed {cfg.synthetic.seed}) -> {out}"
        return RawBuild("render", len(cfg.sequences) * n, "frame", render, what)
    if cfg.source == "kitti":
        from wganvo.data.download import fetch_kitti, plan_kitti

        cams = output_cameras(cfg)
        if notice is not None:
            notice(f"reading the archive indexes at {cfg.kitti.base_url}")
        plan = plan_kitti(
            cfg.kitti.base_url,
            cfg.sequences,
            cams,
            cache,
            cfg.kitti.retries,
            cfg.kitti.timeout,
            max_frames=cfg.max_frames,
        )
        return RawBuild(
            "download",
            plan.fetch_bytes,
            "byte",
            lambda progress: fetch_kitti(plan, out, progress),
            f"KITTI sequences {seqs} ({', '.join(cams)}) -> {out} (download cache: {cache})",
        )
    from wganvo.data.local import count_files, link_local

    total = count_files(cfg.local.root, cfg.sequences, cfg.cameras, cfg.max_frames)
    return RawBuild(
        "check",
        total,
        "frame",
        lambda progress: link_local(
            cfg.local.root, out, cfg.sequences, cfg.cameras, with_ground_truth(cfg), progress, cfg.max_frames
        ),
        f"linked KITTI sequences {seqs} of {cfg.local.root} -> {out} (no copies)",
    )
