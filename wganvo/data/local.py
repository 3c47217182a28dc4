"""An existing KITTI odometry folder: validate it, and expose it as the raw dataset without copying.

Validation (`validate_tree`, used for every source's output, not only local folders): each sequence
has its left camera (image_0) with frames numbered from 000000.png without gaps, its other chosen
cameras absent or holding a prefix of those frames (a partial download; 00 of ../shared/kitti has
300 left and 100 right frames), calib.txt with P0 and the projection matrix of every camera that has
frames, P1 a rectified partner of P0 (same K, differing in P[0, 3] only), times.txt and (where the
sequence has ground truth) poses/XX.txt with at least as many lines as frames, one image size per
sequence, and every PNG structurally whole. `max_frames` > 0 keeps the first `max_frames` frames.

The PNG check is structural, not a full decode: the signature, an IHDR chunk giving the size, and
the IEND chunk as the file's last 12 bytes (a truncated file loses it), plus the same size for
every frame of a sequence; the first and last frame of each camera are also decoded with OpenCV.
Decoding every frame would read tens of gigabytes; two small reads a file take seconds.

Linking (`link_local`): the output is a real folder holding one symbolic link per file (frames of
the chosen cameras, calib.txt, times.txt, poses), each to the absolute path of the user's file.
A sequence whose times.txt or pose file runs past its frames (a partial folder, or `max_frames`)
gets a copy of their first lines instead of a link (a few kB; `partial_note` says so in one line),
so that every stage sees as many timestamps and poses as frames. Every chosen camera has a folder
in the output, empty where the user's folder has none (DVC stages depend on it).

DVC does not descend into a symlinked *directory* (its walk does not follow them), but it hashes a
symlinked *file* by its content and keys its state cache on the target's inode and mtime, so with
the output declared `cache: false`, `dvc status` reports the stage changed when a linked file's
content changes, nothing is copied into DVC's cache, and the user's files are never written.
Adding a frame to a sequence changes its times.txt and pose file, which are linked, so that too is
noticed (not where they are cut copies: there, only the frames' links are watched). A linked file
deleted from the user's folder makes DVC fail loudly (a dangling link).
"""

from __future__ import annotations

import contextlib
import errno
import os
import stat
import struct
from collections.abc import Iterator, Sequence
from pathlib import Path

import cv2
import numpy as np

from wganvo.data.images import GREY_CAMERAS, check_grey_header, read_grey
from wganvo.data.kitti import (
    KittiSequence,
    poses_path,
    read_calib,
    read_pose_file,
    read_sequence,
    read_times,
    sequence_dir,
    write_prefix,
)
from wganvo.errors import ConfigError, DataError, WganvoError
from wganvo.fsutil import atomic_dir, check_output, read_bytes
from wganvo.progress import ProgressFn

PNG_SIGNATURE = b"\x89PNG\r\n\x1a\n"
PNG_IEND = b"\x00\x00\x00\x00IEND\xaeB`\x82"  # length 0, type, CRC of 'IEND'


def png_size(path: str | os.PathLike[str], grey: bool = True) -> tuple[int, int]:
    """(width, height) of a structurally whole PNG; `DataError` for anything else.

    Reads the first 33 bytes (signature and IHDR) and the last 12 (IEND): a file cut short anywhere
    loses its IEND chunk.
    """
    try:
        fd = os.open(path, os.O_RDONLY)
        try:
            if stat.S_ISDIR(os.fstat(fd).st_mode):
                raise IsADirectoryError(errno.EISDIR, "is a folder")
            size = os.fstat(fd).st_size
            head = os.pread(fd, 33, 0)
            tail = os.pread(fd, 12, max(0, size - 12))
        finally:
            os.close(fd)
    except OSError as e:
        read_bytes(path, "PNG frame")  # the one-line message for a dangling link, a loop, a folder, ...
        raise DataError(f"{path}: cannot read this PNG frame ({e.strerror or e})") from None
    if head[:8] != PNG_SIGNATURE:
        raise DataError(f"{path}: not a PNG file (bad signature)")
    if len(head) < 33 or head[12:16] != b"IHDR":
        raise DataError(f"{path}: truncated PNG (no IHDR chunk)")
    if size < 8 + 25 + 12 or tail != PNG_IEND:
        raise DataError(f"{path}: truncated PNG (the file does not end with an IEND chunk; {size} bytes)")
    width, height = struct.unpack(">II", head[16:24])
    if width == 0 or height == 0:
        raise DataError(f"{path}: PNG of size {width}x{height}")
    check_grey_header(head, path, grey)
    return width, height


def _decodes(path: Path, grey: bool = True) -> None:
    """Decode one frame, from bytes: OpenCV never sees the file name (a non-UTF-8 one crashes cv2.imread)."""
    if grey:
        read_grey(path)
    elif cv2.imdecode(np.frombuffer(read_bytes(path, "PNG frame"), dtype=np.uint8), cv2.IMREAD_COLOR) is None:
        raise DataError(f"{path}: cannot decode the PNG image")


def required_calib_keys(cameras: Sequence[str]) -> dict[str, str]:
    """calib.txt key -> the camera needing it: P0 always (poses are of camera 0), P<n> for image_<n>."""
    keys = {"P0": "image_0"}
    for cam in cameras:
        keys.setdefault(f"P{cam.removeprefix('image_')}", cam)
    return keys


def validate_sequence(
    root: str | os.PathLike[str],
    sequence: str,
    cameras: Sequence[str],
    require_poses: bool,
    progress: ProgressFn | None = None,
    max_frames: int = 0,
    read_poses: bool = True,
) -> KittiSequence:
    """Check one sequence folder completely (see the module docstring); one `DataError` line if not.
    `read_poses=False`: its pose file is never opened (an unlabelled sequence)."""
    seq = read_sequence(
        root, sequence, cameras, require_poses=require_poses, max_frames=max_frames, read_poses=read_poses
    )
    calib = read_calib(seq.calib_path)
    for key, cam in required_calib_keys([c for c in cameras if seq.frames(c)]).items():
        if key not in calib:
            have = ", ".join(calib) or "no keys"
            raise DataError(f"{seq.calib_path}: no {key} (needed for camera {cam}; it has {have})")
    if seq.frames("image_1"):
        calib.stereo_scale("P0", "P1")
    if seq.times_path is None:
        raise DataError(f"{seq.path / 'times.txt'}: no such times file")
    read_times(seq.times_path)
    if seq.poses_path is not None:
        read_pose_file(seq.poses_path, limit=len(seq))
    sizes: dict[tuple[int, int], Path] = {}
    for camera, files in seq.images.items():
        if not files:
            continue
        grey = camera in GREY_CAMERAS
        first = None
        for path in files:
            size = png_size(path, grey)
            if first is None:
                first = size
                sizes.setdefault(size, path)
            elif size != first:
                raise DataError(
                    f"{path}: {size[0]}x{size[1]} but {files[0].name} is {first[0]}x{first[1]} (one size per camera)"
                )
            if progress is not None:
                progress(1)
        _decodes(files[0], grey)
        _decodes(files[-1], grey)
    if len(sizes) > 1:
        (a, pa), (b, pb) = list(sizes.items())[:2]
        raise DataError(f"{pb}: {b[0]}x{b[1]} but {pa} is {a[0]}x{a[1]} (the cameras of a sequence differ in size)")
    return seq


def validate_tree(
    root: str | os.PathLike[str],
    sequences: Sequence[str],
    cameras: Sequence[str],
    with_poses: Sequence[str],
    progress: ProgressFn | None = None,
    max_frames: int = 0,
) -> list[KittiSequence]:
    """Validate every sequence of a KITTI-layout folder; poses are required for `with_poses`."""
    root = Path(root)
    if not (root / "sequences").is_dir():
        hint = f" (did you mean {root / 'dataset'}?)" if (root / "dataset" / "sequences").is_dir() else ""
        raise DataError(f"{root}: no sequences/ folder{hint}")
    return [validate_sequence(root, s, cameras, s in with_poses, progress, max_frames) for s in sequences]


@contextlib.contextmanager
def renamed_errors(tmp: Path, final: Path) -> Iterator[None]:
    """Project errors raised while building `final` in `tmp` name `final`, not the temporary folder."""
    try:
        yield
    except WganvoError as e:
        raise type(e)(str(e).replace(str(tmp), str(final))) from None


def count_files(
    root: str | os.PathLike[str], sequences: Sequence[str], cameras: Sequence[str], max_frames: int = 0
) -> int:
    """Frames to check over all sequences and cameras (for a progress total); 0 where a folder is missing."""
    total = 0
    for s in sequences:
        for cam in cameras:
            folder = Path(root) / "sequences" / s / cam
            if folder.is_dir():
                n = sum(1 for e in os.scandir(folder) if e.name.endswith(".png"))
                total += min(n, max_frames) if max_frames > 0 else n
    return total


def _check_apart(root: Path, out: Path) -> None:
    # `out` itself is not followed: a symlink there (to this very folder, say) is replaced as a link.
    r, o = root.resolve(), out.parent.resolve() / out.name
    if r == o or r.is_relative_to(o) or o.is_relative_to(r):
        raise ConfigError(
            f"data.local.root: {root} and the output {out} overlap; the output must lie outside the KITTI "
            "folder (it is replaced on every run, the KITTI folder is never touched)"
        )


def link_local(
    root: str | os.PathLike[str],
    out: str | os.PathLike[str],
    sequences: Sequence[str],
    cameras: Sequence[str],
    with_poses: Sequence[str],
    progress: ProgressFn | None = None,
    max_frames: int = 0,
) -> list[str]:
    """Validate the KITTI folder `root` and make `out` a tree of symbolic links into it (see the
    module docstring). Progress counts frames checked. Returns one line per sequence that was cut
    or has cameras with fewer frames (`KittiSequence.partial_note`)."""
    if not str(root):
        raise ConfigError("data.local.root: empty; set it to a KITTI odometry folder holding sequences/ and poses/")
    root = Path(root).absolute()
    out = Path(out)
    check_output(out, folder=True)
    if not root.is_dir():
        raise DataError(f"{root}: no such folder (data.local.root)")
    _check_apart(root, out)
    seqs = validate_tree(root, sequences, cameras, with_poses, progress, max_frames)
    with atomic_dir(out) as tmp:
        for seq in seqs:
            link_sequence(seq, tmp, seq.id)
    return [note for seq in seqs if (note := seq.partial_note()) is not None]


def link_sequence(seq: KittiSequence, raw: Path, name: str) -> None:
    """Links to a validated sequence's files under the raw folder `raw` as sequence `name`: its
    images, calib.txt, times.txt and poses (where it has them; cut to its frames where longer)."""
    folder = sequence_dir(raw, name)
    for cam, files in seq.images.items():
        (folder / cam).mkdir(parents=True)
        for path in files:
            os.symlink(path, folder / cam / path.name)
    os.symlink(seq.calib_path, folder / "calib.txt")
    if seq.times_path is not None:
        _link_or_cut(seq.times_path, folder / "times.txt", seq.times_lines, len(seq))
    if seq.poses_path is not None:
        (raw / "poses").mkdir(exist_ok=True)
        _link_or_cut(seq.poses_path, poses_path(raw, name), seq.poses_lines, len(seq))


def _link_or_cut(src: Path, dest: Path, lines: int, frames: int) -> None:
    """A link to `src`, or, where it has more entries than frames, a copy of its first `frames` lines."""
    if lines > frames:
        write_prefix(src, dest, frames)
    else:
        os.symlink(src, dest)
