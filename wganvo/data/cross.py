"""The cross-evaluation data: sequences of a second KITTI-layout folder (`cross.root`), linked and
preprocessed exactly as the training data is, for scoring models trained elsewhere on them.

    data/cross/raw/XX/      links into cross.root (sequences/XX/..., poses/XX.txt), as the local source makes
    data/cross/frames/XX.arrow   the frames table, as preprocess makes it (same crop, size, intrinsics rule)

The folder is validated like a local source (partial and mono folders included) and never written.
"""

from __future__ import annotations

from pathlib import Path

from wganvo.config import KITTI_SEQUENCES, CrossConfig, PreprocessConfig
from wganvo.data.frames import FrameTable
from wganvo.data.local import link_local
from wganvo.data.preprocess import preprocess_sequence
from wganvo.errors import ConfigError
from wganvo.fsutil import check_outputs
from wganvo.progress import ProgressFn

CAMERAS = ("image_0", "image_1")  # the grey pair: the networks see the left, the stereo baseline both


def cross_root(cross: CrossConfig, project: Path) -> Path:
    """cross.root as an absolute path: a relative one is relative to `project`, the project root
    (where DVC runs the stages)."""
    root = Path(cross.root)
    return root if root.is_absolute() else Path(project) / root


def prepare_cross_sequence(
    cross: CrossConfig,
    preprocess: PreprocessConfig,
    project: Path,
    sequence: str,
    raw: Path,
    out: Path,
    progress: ProgressFn | None = None,
) -> tuple[FrameTable, list[str]]:
    """Link `sequence` of cross.root (relative to `project`) into `raw` and write its frames table
    `out`, preprocessed with `preprocess`; returns the table and the lines the local source says
    about partial sequences."""
    if sequence not in cross.sequences:
        raise ConfigError(f"--sequence {sequence} is not one of cross.sequences ({', '.join(cross.sequences)})")
    check_outputs([out], [raw])  # both before the links are made: neither is half there when the other is wrong
    root = cross_root(cross, project)
    with_poses = [sequence] if sequence in KITTI_SEQUENCES or (root / "poses" / f"{sequence}.txt").is_file() else []
    notes = link_local(root, raw, [sequence], CAMERAS, with_poses, progress, cross.max_frames)
    table = preprocess_sequence(raw, sequence, out, preprocess)
    return table, notes
