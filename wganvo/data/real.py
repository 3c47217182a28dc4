"""The real folder of the `real` params section in the raw dataset, beside data.source's sequences.

    real.root/sequences/XX/...   ->  data/raw/sequences/rXX/...   (links, as the local source makes them)
    real.root/poses/XX.txt       ->  data/raw/poses/rXX.txt       (labelled sequences, real.sequences, only)

A real sequence enters the pipeline under its own id (wganvo.data.domains: real 00 is 'r00'), so the
per-sequence stages (preprocess, mirror, features, triangulate) treat it as any other sequence, and real
00 and the source's 00 are two sequences in every table. The folder is validated as a local source is
(partial and mono folders included) and never written. An unlabelled sequence's pose file is never
opened: the folder may lack it, and the raw dataset holds none for it (its frames table has no poses).

`check_real` runs the cheap checks (folder, sequences, pose files), `validate_real` the full ones, both
when the build is planned, before any work; `check_real_folds` refuses there a held-out real sequence the
baselines cannot score (no stereo frames); `link_real` adds the links into the raw folder being built.
"""

from __future__ import annotations

import os
from collections.abc import Sequence
from pathlib import Path

from wganvo.config import RealConfig
from wganvo.data.domains import is_real, kitti_id, real_id
from wganvo.data.kitti import MIN_STEREO_FRAMES, KittiSequence, poses_path, sequence_dir
from wganvo.data.local import link_sequence, validate_sequence
from wganvo.data.sources import RawBuild
from wganvo.errors import ConfigError
from wganvo.progress import ProgressFn

CAMERAS = ("image_0", "image_1")  # the grey pair: the networks see the left, triangulation both


def real_root(real: RealConfig, project: str | os.PathLike[str]) -> Path:
    """real.root as an absolute path: a relative one is relative to `project`, the project root."""
    root = Path(real.root)
    return root if root.is_absolute() else Path(project).absolute() / root


def check_real(real: RealConfig, project: str | os.PathLike[str]) -> Path | None:
    """The real folder, checked before any work: it exists, holds every sequence of real.sequences and
    real.unlabelled, and a pose file for each labelled one; one ConfigError line naming the key if not.
    None when `real` is off."""
    if not real.root:
        return None
    root = real_root(real, project)
    if not (root / "sequences").is_dir():
        what = "no such folder" if not root.is_dir() else "no sequences/ folder in it"
        raise ConfigError(f"real.root: {root}: {what} (a KITTI-layout folder holding sequences/ and poses/)")
    present = sorted(p.name for p in (root / "sequences").iterdir() if p.is_dir())
    for key, seqs in (("real.sequences", real.sequences), ("real.unlabelled", real.unlabelled)):
        for s in seqs:
            if not sequence_dir(root, s).is_dir():
                raise ConfigError(
                    f"{key}: {s!r} is not a sequence of {root / 'sequences'} (it holds {', '.join(present) or 'none'})"
                )
    for s in real.sequences:
        if not poses_path(root, s).is_file():
            raise ConfigError(
                f"real.sequences: {s!r} has no pose file {poses_path(root, s)} (a sequence without ground truth "
                "belongs in real.unlabelled)"
            )
    return root


def validate_real(
    real: RealConfig, project: str | os.PathLike[str], progress: ProgressFn | None = None, max_frames: int = 0
) -> list[KittiSequence]:
    """Check the real sequences completely (as a local source's): labelled ones with their poses, the
    unlabelled ones' pose files never opened. Nothing when `real` is off."""
    root = check_real(real, project)
    if root is None:
        return []
    return [
        validate_sequence(root, s, CAMERAS, s in real.sequences, progress, max_frames, read_poses=s in real.sequences)
        for s in (*real.sequences, *real.unlabelled)
    ]


def check_real_folds(seqs: Sequence[KittiSequence], folds: Sequence[str]) -> None:
    """A real fold must have at least MIN_STEREO_FRAMES frames with both grey images: the baselines stage scores
    the classical stereo VO on every held-out sequence (its stereo frames); a mono one would fail there, after
    every training run of the fold."""
    by_id = {real_id(seq.id): seq for seq in seqs}
    for fold in folds:
        seq = by_id.get(fold) if is_real(fold) else None
        if seq is not None and seq.stereo_frames < MIN_STEREO_FRAMES:
            raise ConfigError(
                f"folds: {fold!r} (real {kitti_id(fold)}, {seq.path}) has {seq.stereo_frames} frames with both "
                f"image_0 and image_1; the baselines score a held-out sequence's classical stereo VO on those and "
                f"need at least {MIN_STEREO_FRAMES}: hold out a stereo sequence"
            )


def link_real(seqs: list[KittiSequence], raw: str | os.PathLike[str]) -> list[str]:
    """Link the validated real sequences into the raw folder `raw` (being built: the caller makes it
    appear atomically) as rXX, poses where they have them; returns one line per sequence that was cut or
    has fewer right frames."""
    raw = Path(raw)
    notes = []
    for seq in seqs:
        pid = real_id(seq.id)
        folder = sequence_dir(raw, pid)
        if folder.exists():
            raise ConfigError(f"real.root: sequence {pid} is already in {raw} (a source sequence of that name?)")
        link_sequence(seq, raw, pid)  # poses only where labelled (validate_real opened no other pose file)
        note = seq.partial_note()
        if note is not None:
            notes.append(f"real {note} (as {pid})")
    return notes


def plan_with_real(
    build: RawBuild,
    staging: Path,
    out: Path,
    real: RealConfig,
    project: str | os.PathLike[str],
    max_frames: int = 0,
    folds: Sequence[str] = (),
) -> RawBuild:
    """The raw build of `out`: data.source's `build` (planned to write `staging`, a sibling of `out`), then
    its sequences and the real ones linked together into `out`, which appears whole or not at all (an
    interrupted build leaves at most `staging`, replaced by the next). The real sequences are validated
    here, before any work (a link to a file changed in between is still a link to that file), and so are the
    real ones among `folds` (check_real_folds)."""
    from wganvo.data.local import renamed_errors
    from wganvo.fsutil import atomic_dir

    seqs = validate_real(real, project, max_frames=max_frames)  # before any work: seconds, not a render
    check_real_folds(seqs, folds)

    def run(progress: ProgressFn | None) -> list[str]:
        with renamed_errors(staging, out):
            notes = build.run(progress)
        with atomic_dir(out) as tmp:
            for child in staging.iterdir():
                os.replace(child, tmp / child.name)
            with renamed_errors(tmp, out):
                notes += link_real(seqs, tmp)
        staging.rmdir()
        return notes

    ids = ", ".join(real_id(s) for s in (*real.sequences, *real.unlabelled))
    summary = build.summary.replace(str(staging), str(out)) + f"; real sequences {ids} of {real.root} linked"
    return RawBuild(build.label, build.total, build.unit, run, summary)
