"""The cross-evaluation data: sequences of a second KITTI-layout folder (`cross.root`), linked and
preprocessed exactly as the training data is, for scoring models trained elsewhere on them.

    data/cross/raw/XX/      links into cross.root (sequences/XX/..., poses/XX.txt), as the local source makes
    data/cross/frames/XX.arrow   the frames table, as preprocess makes it (same crop, size, intrinsics rule)

The folder is validated like a local source (partial and mono folders included) and never written.
"""

from __future__ import annotations

import os
from pathlib import Path

from wganvo.config import KITTI_SEQUENCES, Params
from wganvo.data.frames import FrameTable
from wganvo.data.local import link_local
from wganvo.data.preprocess import preprocess_sequence
from wganvo.errors import ConfigError
from wganvo.progress import ProgressFn

CAMERAS = ("image_0", "image_1")  # the grey pair: the networks see the left, the stereo baseline both


def cross_root(p: Params, project: Path | None = None) -> Path:
    """cross.root as an absolute path (a relative one is the project's: DVC runs stages there)."""
    root = Path(p.cross.root)
    return root if root.is_absolute() else (project or Path(os.environ.get("DVC_ROOT", Path.cwd()))) / root


def prepare_cross_sequence(
    p: Params, sequence: str, raw: Path, out: Path, progress: ProgressFn | None = None
) -> tuple[FrameTable, list[str]]:
    """Link `sequence` of cross.root into `raw` and write its frames table `out`; returns the table
    and the lines the local source says about partial sequences."""
    if sequence not in p.cross.sequences:
        raise ConfigError(f"--sequence {sequence} is not one of cross.sequences ({', '.join(p.cross.sequences)})")
    root = cross_root(p)
    with_poses = [sequence] if sequence in KITTI_SEQUENCES or (root / "poses" / f"{sequence}.txt").is_file() else []
    notes = link_local(root, raw, [sequence], CAMERAS, with_poses, progress, p.cross.max_frames)
    table = preprocess_sequence(raw, sequence, out, p.preprocess)
    return table, notes
