"""The three sources of the raw dataset (`data.source`) and the checks every one of them shares.

    synthetic   rendered in KITTI's layout and camera model (`wganvo.data.synthetic`), any id, poses for all
    kitti       the official archives, only the chosen members fetched (`wganvo.data.download`)
    local       an existing KITTI folder, linked file by file (`wganvo.data.local`)

KITTI odometry has sequences 00-21, of which 00-10 have ground-truth poses. The output of every
source is validated the same way (`local.validate_tree`) before it appears, atomically.
"""

from __future__ import annotations

import os
from collections.abc import Sequence
from pathlib import Path
from urllib.parse import urlsplit

from wganvo.config import KITTI_SEQUENCES, DataConfig
from wganvo.data.kitti import CAMERAS
from wganvo.errors import ConfigError
from wganvo.progress import ProgressFn

SOURCES = ("synthetic", "kitti", "local")
KITTI_ALL_SEQUENCES: tuple[str, ...] = tuple(f"{i:02d}" for i in range(22))  # 00-21
SYNTHETIC_CAMERAS = ("image_0", "image_1")  # the rendered grey stereo pair
COLOR_CAMERAS = ("image_2", "image_3")


def _first_duplicate(values: Sequence[str]) -> str | None:
    seen: set[str] = set()
    for v in values:
        if v in seen:
            return v
        seen.add(v)
    return None


def check_data(cfg: DataConfig) -> None:
    """`ConfigError` naming the key when the data section cannot work with its source."""
    if cfg.source not in SOURCES:
        raise ConfigError(f"data.source: expected one of {', '.join(map(repr, SOURCES))}, got {cfg.source!r}")
    if not cfg.sequences:
        raise ConfigError("data.sequences: empty (list at least one sequence id, quoted: ['00'])")
    if (dup := _first_duplicate(cfg.sequences)) is not None:
        raise ConfigError(f"data.sequences: {dup!r} is listed twice")
    if not cfg.cameras:
        raise ConfigError("data.cameras: empty (the left grey camera is image_0)")
    if (dup := _first_duplicate(cfg.cameras)) is not None:
        raise ConfigError(f"data.cameras: {dup!r} is listed twice")
    if cfg.max_frames < 0:
        raise ConfigError(f"data.max_frames: expected >= 0 (0 = every frame), got {cfg.max_frames}")

    for cam in cfg.cameras:
        if cam not in CAMERAS:
            raise ConfigError(f"data.cameras: unknown camera {cam!r} (KITTI has {', '.join(CAMERAS)})")
    if cfg.source == "synthetic":
        for cam in cfg.cameras:
            if cam not in SYNTHETIC_CAMERAS:
                raise ConfigError(
                    f"data.cameras: the synthetic source renders {' and '.join(SYNTHETIC_CAMERAS)} only, got {cam!r}"
                )
        return
    for s in cfg.sequences:
        if s not in KITTI_ALL_SEQUENCES:
            raise ConfigError(
                f"data.sequences: {s!r} is not a KITTI odometry sequence (00-21 exist; 00-10 have ground truth)"
            )
    if cfg.source == "kitti":
        url = urlsplit(cfg.kitti.base_url)
        if url.scheme not in ("http", "https") or not url.netloc:
            raise ConfigError(f"data.kitti.base_url: expected an http:// or https:// URL, got {cfg.kitti.base_url!r}")
        if cfg.kitti.retries < 0:
            raise ConfigError(f"data.kitti.retries: expected >= 0, got {cfg.kitti.retries}")
        if cfg.kitti.timeout <= 0:
            raise ConfigError(f"data.kitti.timeout: expected > 0 seconds, got {cfg.kitti.timeout}")
    if cfg.source == "local" and not cfg.local.root:
        raise ConfigError("data.local.root: empty; set it to a KITTI odometry folder holding sequences/ and poses/")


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
