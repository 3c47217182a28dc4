"""KITTI odometry files: poses, calib.txt, times.txt, and sequence folders.

Layout (the official `data_odometry_*` archives):

    <root>/sequences/XX/image_0/NNNNNN.png   left grey camera (image_1 right; image_2, image_3 colour)
    <root>/sequences/XX/calib.txt            'P0: ...' 12 numbers a key (P0..P3, Tr)
    <root>/sequences/XX/times.txt            one timestamp (s) a line
    <root>/poses/XX.txt                      T_w_c0 a line, 12 numbers row-major (sequences 00-10)

Pose files are also read in the 13-number form whose first number is the frame index (several
public tools write it, and it may skip frames). Every malformed input raises `DataError` with one
line naming the file and line.
"""

from __future__ import annotations

import math
import os
import re
from collections.abc import Iterator, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import TypeVar, overload

import numpy as np

from wganvo.config import KITTI_CAMERAS
from wganvo.errors import DataError, where
from wganvo.fsutil import atomic_open, read_text
from wganvo.geometry.se3 import from_kitti_rows, orthonormality_error, to_kitti_rows

ROTATION_TOLERANCE = 1e-3  # max |R^T R - I| accepted in a pose file
CALIB_KEYS = ("P0", "P1", "P2", "P3", "Tr")
MIN_STEREO_FRAMES = 3  # the fewest stereo frames the classical stereo baseline scores (Sim(3) needs 3 positions)
CAMERAS = KITTI_CAMERAS
_FRAME_NAME = re.compile(r"^(\d{6})\.png$")
_T = TypeVar("_T")


# --------------------------------------------------------------------------------------------
# Poses


@dataclass(frozen=True)
class PoseFile:
    """Poses read from a KITTI pose file: `frames[k]` is the frame index of `poses[k]` (T_w_c0)."""

    path: Path
    frames: np.ndarray  # (N,) int64, strictly increasing
    poses: np.ndarray  # (N, 4, 4) float64
    indexed: bool  # True when the file used the 13-number form

    def __len__(self) -> int:
        return len(self.frames)


def _parse_number(token: str, path: Path, line: int, column: int) -> float:
    try:
        value = float(token)
    except ValueError:
        raise DataError(f"{where(path, line)}: number {column} is not a number: {token!r}") from None
    if not math.isfinite(value):
        raise DataError(f"{where(path, line)}: number {column} is {token} (expected a finite number)")
    return value


def read_pose_file(path: str | os.PathLike[str], check_rotation: bool = True, limit: int = 0) -> PoseFile:
    """Read a KITTI pose file (12 numbers a line, or 13 with a leading frame index); with `limit` > 0,
    only its first `limit` poses (the lines after them are not parsed)."""
    path = Path(path)
    text = read_text(path, "pose file")
    rows: list[list[float]] = []
    frames: list[int] = []
    lines: list[int] = []
    width = None
    for lineno, raw in enumerate(text.splitlines(), start=1):
        tokens = raw.split()
        if not tokens:
            continue
        if limit and len(rows) == limit:
            break
        n = len(tokens)
        if n not in (12, 13):
            raise DataError(f"{where(path, lineno)}: expected 12 numbers (or 13 with a leading frame index), got {n}")
        if width is None:
            width = n
        elif n != width:
            raise DataError(f"{where(path, lineno)}: expected {width} numbers like the lines above, got {n}")
        values = [_parse_number(tok, path, lineno, col) for col, tok in enumerate(tokens, start=1)]
        if n == 13:
            index = values[0]
            if index != int(index) or index < 0:
                raise DataError(f"{where(path, lineno)}: frame index {tokens[0]!r} is not a whole number >= 0")
            if frames and int(index) <= frames[-1]:
                raise DataError(
                    f"{where(path, lineno)}: frame index {int(index)} does not follow {frames[-1]} (must increase)"
                )
            frames.append(int(index))
            values = values[1:]
        else:
            frames.append(len(rows))
        rows.append(values)
        lines.append(lineno)
    if not rows:
        raise DataError(f"{path}: empty pose file (expected one pose a line)")
    poses = from_kitti_rows(np.asarray(rows, dtype=np.float64))
    if check_rotation:
        err = orthonormality_error(poses[:, :3, :3])
        det = np.linalg.det(poses[:, :3, :3])
        bad = np.flatnonzero((err > ROTATION_TOLERANCE) | (det < 0))
        if bad.size:
            k = int(bad[0])
            raise DataError(
                f"{where(path, lines[k])}: rotation is not orthonormal "
                f"(max |R^T R - I| = {err[k]:.3g}, det = {det[k]:.4f}; tolerance {ROTATION_TOLERANCE:g})"
            )
    return PoseFile(path=path, frames=np.asarray(frames, dtype=np.int64), poses=poses, indexed=width == 13)


def read_poses(path: str | os.PathLike[str], limit: int = 0) -> np.ndarray:
    """(N, 4, 4) float64 poses T_w_c0 of a complete pose file (frame k on line k); with `limit` > 0,
    of its first `limit` frames only (a partial sequence)."""
    pf = read_pose_file(path, limit=limit)
    if pf.indexed and not np.array_equal(pf.frames, np.arange(len(pf))):
        raise DataError(f"{path}: frames are not 0..{len(pf) - 1} in order; read it with read_pose_file")
    return pf.poses


def format_pose_rows(poses: np.ndarray, frames: Sequence[int] | np.ndarray | None = None) -> str:
    """KITTI text of (N, 4, 4) poses; with `frames`, the 13-number form."""
    rows = to_kitti_rows(np.asarray(poses, dtype=np.float64))
    out = []
    for k, row in enumerate(rows):
        numbers = " ".join(f"{v:.9e}" for v in row)
        out.append(f"{int(frames[k])} {numbers}" if frames is not None else numbers)
    return "\n".join(out) + "\n"


def write_poses(
    path: str | os.PathLike[str], poses: np.ndarray, frames: Sequence[int] | np.ndarray | None = None
) -> None:
    """Write (N, 4, 4) poses atomically in KITTI format."""
    poses = np.asarray(poses)
    if poses.ndim != 3 or poses.shape[1:] != (4, 4):
        raise ValueError(f"write_poses expects (N, 4, 4) poses, got {poses.shape}")
    with atomic_open(path, "w") as f:
        f.write(format_pose_rows(poses, frames))


# --------------------------------------------------------------------------------------------
# calib.txt and times.txt


class Calibration(Mapping[str, np.ndarray]):
    """calib.txt by key: 3x4 float64 matrices. An absent key is absent (a clear error), never zero."""

    def __init__(
        self, matrices: Mapping[str, np.ndarray], path: Path | None = None, lines: Mapping[str, int] | None = None
    ):
        self._m = dict(matrices)
        self.path = path
        self.lines = dict(lines or {})  # key -> its 1-based line in the file

    def __getitem__(self, key: str) -> np.ndarray:
        try:
            return self._m[key]
        except KeyError:
            have = ", ".join(self._m) or "no keys"
            raise DataError(f"{self.path or 'calib.txt'}: no {key} (it has {have})") from None

    def __contains__(self, key: object) -> bool:
        return key in self._m

    @overload
    def get(self, key: str, /) -> np.ndarray | None: ...
    @overload
    def get(self, key: str, default: np.ndarray | _T, /) -> np.ndarray | _T: ...
    def get(self, key: str, default: object = None, /) -> object:
        return self._m.get(key, default)

    def __iter__(self) -> Iterator[str]:
        return iter(self._m)

    def __len__(self) -> int:
        return len(self._m)

    def __repr__(self) -> str:
        return f"Calibration({list(self._m)}, path={self.path})"

    def intrinsics(self, key: str = "P0") -> np.ndarray:
        """The 3x3 K of a rectified projection matrix P = K [I | t]."""
        return self[key][:, :3].copy()

    def baseline(self, left: str = "P0", right: str = "P1") -> float:
        """Stereo baseline in metres: P1[0, 3] = -fx * b relative to P0."""
        P0, P1 = self[left], self[right]
        return float((P0[0, 3] - P1[0, 3]) / P1[0, 0])

    def stereo_scale(self, left: str = "P0", right: str = "P1") -> float:
        """f * b (px m) of the rectified pair `left`, `right` (see `stereo_scale`); the DataError names
        this file and the line of `right`."""
        try:
            return stereo_scale(self[left], self[right])
        except DataError as e:
            place = where(self.path or "calib.txt", self.lines.get(right))
            raise DataError(f"{place}: {right} is not a rectified stereo partner of {left}: {e}") from None


RECTIFIED_TOLERANCE = 1e-6  # relative and absolute, on the shared K and the zero row offsets


def stereo_scale(P0: np.ndarray, P1: np.ndarray) -> float:
    """f * b (px m) of a rectified stereo pair, so that disparity = f b / z; DataError if not one.

    Rectified partners share K and differ in P[0, 3] only (P = K [I | t] with t = (-b, 0, 0) for the
    right camera), and the right camera lies to the right (P1[0, 3] < P0[0, 3]).
    """
    P0 = np.asarray(P0, dtype=np.float64)
    P1 = np.asarray(P1, dtype=np.float64)
    tol = RECTIFIED_TOLERANCE
    if not np.allclose(P0[:, :3], P1[:, :3], rtol=tol, atol=tol):
        return _not_rectified("the 3x3 K parts differ")
    if not np.allclose(P0[1:, 3], P1[1:, 3], rtol=tol, atol=tol):
        return _not_rectified(f"P[1:, 3] differ ({P0[1, 3]:g}, {P0[2, 3]:g} vs {P1[1, 3]:g}, {P1[2, 3]:g})")
    fb = float(P0[0, 3] - P1[0, 3])
    if fb <= 0:
        return _not_rectified(f"the right camera is not to the right (P0[0, 3] - P1[0, 3] = {fb:g}; expected > 0)")
    return fb


def _not_rectified(why: str) -> float:
    raise DataError(f"{why}; rectified partners share K and differ in P[0, 3] only")


def read_calib(path: str | os.PathLike[str]) -> Calibration:
    """Parse calib.txt: lines 'KEY: 12 numbers'. Keys other than P0..P3 and Tr are kept too."""
    path = Path(path)
    text = read_text(path, "calibration file")
    matrices: dict[str, np.ndarray] = {}
    lines: dict[str, int] = {}
    for lineno, raw in enumerate(text.splitlines(), start=1):
        if not raw.strip():
            continue
        key, sep, rest = raw.partition(":")
        key = key.strip()
        if not sep or not key:
            raise DataError(f"{where(path, lineno)}: expected 'KEY: 12 numbers', got {raw.strip()[:40]!r}")
        tokens = rest.split()
        if len(tokens) != 12:
            raise DataError(f"{where(path, lineno)}: {key} has {len(tokens)} numbers, expected 12")
        if key in matrices:
            raise DataError(f"{where(path, lineno)}: {key} appears twice")
        values = [_parse_number(tok, path, lineno, col) for col, tok in enumerate(tokens, start=1)]
        matrices[key] = np.asarray(values, dtype=np.float64).reshape(3, 4)
        lines[key] = lineno
    if not matrices:
        raise DataError(f"{path}: empty calibration file")
    return Calibration(matrices, path, lines)


def write_calib(path: str | os.PathLike[str], calib: Mapping[str, np.ndarray]) -> None:
    """Write calib.txt atomically, keys in the order given (KITTI writes P0, P1, P2, P3, Tr)."""
    lines = []
    for key, m in calib.items():
        m = np.asarray(m, dtype=np.float64).reshape(-1)
        if m.size != 12:
            raise ValueError(f"calib {key} must have 12 numbers, got {m.size}")
        lines.append(f"{key}: " + " ".join(f"{v:.12e}" for v in m))
    with atomic_open(path, "w") as f:
        f.write("\n".join(lines) + "\n")


def read_times(path: str | os.PathLike[str]) -> np.ndarray:
    """times.txt: (N,) float64 seconds, non-decreasing."""
    path = Path(path)
    text = read_text(path, "times file")
    values: list[float] = []
    for lineno, raw in enumerate(text.splitlines(), start=1):
        tokens = raw.split()
        if not tokens:
            continue
        if len(tokens) != 1:
            raise DataError(f"{where(path, lineno)}: expected one timestamp, got {len(tokens)} numbers")
        t = _parse_number(tokens[0], path, lineno, 1)
        if values and t < values[-1]:
            raise DataError(f"{where(path, lineno)}: timestamp {tokens[0]} is earlier than the line above")
        values.append(t)
    if not values:
        raise DataError(f"{path}: empty times file")
    return np.asarray(values, dtype=np.float64)


def write_prefix(src: str | os.PathLike[str], dest: str | os.PathLike[str], entries: int) -> None:
    """Write the lines of `src` up to its `entries`-th non-empty one to `dest`, byte for byte
    (times.txt or a pose file cut to the frames present). `dest` must not exist: a link there would
    be followed and its target, the user's file, overwritten."""
    out = []
    with open(src, "rb") as f:
        for line in f:
            if entries == 0:
                break
            out.append(line)
            entries -= line.strip() != b""
    with open(dest, "xb") as f:
        f.write(b"".join(out))


def write_times(path: str | os.PathLike[str], times: Sequence[float] | np.ndarray) -> None:
    with atomic_open(path, "w") as f:
        f.write("".join(f"{t:.6e}\n" for t in times))


# --------------------------------------------------------------------------------------------
# Sequence folders


def sequence_dir(root: str | os.PathLike[str], sequence: str) -> Path:
    return Path(root) / "sequences" / sequence


def poses_path(root: str | os.PathLike[str], sequence: str) -> Path:
    return Path(root) / "poses" / f"{sequence}.txt"


def list_frames(folder: str | os.PathLike[str]) -> list[Path]:
    """The NNNNNN.png files of a camera folder, in frame order."""
    folder = Path(folder)
    if not folder.is_dir():
        raise DataError(f"{folder}: no such camera folder")
    frames = sorted(p for p in folder.iterdir() if _FRAME_NAME.match(p.name))
    return frames


@dataclass(frozen=True)
class KittiSequence:
    """One sequence folder: frames per camera, calibration, times and (optionally) poses.

    The first camera (image_0 in practice: the poses are of camera 0) is the reference: its frames are
    the sequence's frames. Another camera may hold fewer (a prefix), or none. times.txt and the pose
    file may hold more lines than frames (a partial download); they are read cut to the frames.
    """

    id: str
    root: Path
    images: Mapping[str, list[Path]]  # camera name -> frame files in order (the reference camera first)
    calib_path: Path
    times_path: Path | None
    poses_path: Path | None  # None where the sequence has no ground truth
    times_lines: int = 0  # timestamps in times.txt (>= the frames)
    poses_lines: int = 0  # poses in the pose file (>= the frames)
    cut_cameras: Mapping[str, int] = field(default_factory=dict)  # camera -> frames it had beyond the reference

    @property
    def path(self) -> Path:
        return sequence_dir(self.root, self.id)

    def __len__(self) -> int:
        return len(next(iter(self.images.values())))

    def frames(self, camera: str) -> int:
        """Frames present for `camera` (0 when it is absent): a prefix of the reference camera's."""
        return len(self.images.get(camera, ()))

    @property
    def stereo_frames(self) -> int:
        """Frames 0..n-1 that have both the left (image_0) and the right (image_1) grey image."""
        return min(self.frames("image_0"), self.frames("image_1"))

    def calib(self) -> Calibration:
        return read_calib(self.calib_path)

    def poses(self) -> np.ndarray | None:
        """(N, 4, 4) ground-truth T_w_c0 of the N frames present, or None without ground truth."""
        if self.poses_path is None:
            return None
        return read_poses(self.poses_path, limit=len(self))

    def times(self) -> np.ndarray | None:
        """(N,) timestamps of the N frames present, or None without times.txt."""
        return None if self.times_path is None else read_times(self.times_path)[: len(self)]

    def partial_note(self) -> str | None:
        """One line saying what of the folder was cut to the frames present, or None if nothing was."""
        parts = []
        for name, path, lines in (
            ("times.txt", self.times_path, self.times_lines),
            ("poses", self.poses_path, self.poses_lines),
        ):
            if path is not None and lines > len(self):
                parts.append(f"{path.name if name == 'poses' else name} {lines} -> {len(self)} lines")
        cams = list(self.images)
        short = [f"{c} {self.frames(c)}" for c in cams[1:] if self.frames(c) < len(self)]
        short += [f"{c} {len(self) + n} -> {len(self)}" for c, n in self.cut_cameras.items()]
        if not parts and not short:
            return None
        text = f"sequence {self.id}: {len(self)} frames ({cams[0]})"
        if short:
            text += "; " + ", ".join(short) + " frames"
        if parts:
            text += "; cut to the frames present: " + ", ".join(parts)
        return text


def _count_lines(path: Path) -> int:
    """Non-empty lines of a text file (poses, times): one entry each."""
    with open(path, "rb") as f:
        return sum(1 for line in f if line.strip())


def _camera_frames(cam_dir: Path, max_frames: int) -> list[Path]:
    """The frames of one camera folder, numbered from 000000.png without gaps, at most `max_frames`
    (0: all). DataError naming the first missing file at a gap; frames past `max_frames` are not looked at."""
    files = list_frames(cam_dir)
    if max_frames > 0:
        files = [f for f in files if int(f.name[:6]) < max_frames]
    for k, f in enumerate(files):
        if int(f.name[:6]) != k:
            raise DataError(
                f"{cam_dir / f'{k:06d}.png'}: no such frame, but {f.name} exists "
                "(the frames of a camera are numbered from 000000.png without gaps)"
            )
    return files


def read_sequence(
    root: str | os.PathLike[str],
    sequence: str,
    cameras: Sequence[str] = ("image_0",),
    require_poses: bool = False,
    max_frames: int = 0,
    read_poses: bool = True,
) -> KittiSequence:
    """List and check one sequence (see `KittiSequence`): the reference camera `cameras[0]` present
    with frames numbered from 000000.png, the others absent or a prefix of them (a longer camera is
    cut to the reference), calib.txt present, and at least as many timestamps and poses as frames.
    `max_frames` > 0 keeps only the first `max_frames` frames of every camera. `read_poses=False`: the
    pose file is never opened, as if it were absent (an unlabelled sequence)."""
    root = Path(root)
    folder = sequence_dir(root, sequence)
    if not folder.is_dir():
        raise DataError(f"{folder}: no such sequence folder")
    images: dict[str, list[Path]] = {}
    cut: dict[str, int] = {}
    for k, cam in enumerate(cameras):
        cam_dir = folder / cam
        if not cam_dir.is_dir():
            if k == 0:
                raise DataError(f"{cam_dir}: camera folder missing (sequence {sequence} needs {cam})")
            images[cam] = []  # an absent camera simply has no frames
            continue
        files = _camera_frames(cam_dir, max_frames)
        if k == 0 and not files:
            raise DataError(f"{cam_dir}: no NNNNNN.png frames")
        if k > 0 and len(files) > len(images[cameras[0]]):
            cut[cam] = len(files) - len(images[cameras[0]])
            files = files[: len(images[cameras[0]])]
        images[cam] = files
    n_images = len(images[cameras[0]])
    calib = folder / "calib.txt"
    if not calib.is_file():
        raise DataError(f"{calib}: no such calibration file")
    times = folder / "times.txt"
    expected_poses = poses_path(root, sequence)
    pose_file: Path | None = expected_poses
    if not read_poses:
        pose_file = None
    elif not expected_poses.is_file():
        if require_poses:
            raise DataError(f"{expected_poses}: no such pose file (sequence {sequence} needs ground truth)")
        pose_file = None
    n_poses = n_times = 0
    if pose_file is not None:
        n_poses = _count_lines(pose_file)
        if n_poses < n_images:
            raise DataError(
                f"{pose_file}: {n_poses} poses but {n_images} frames in {folder / cameras[0]} (frame "
                f"{n_poses:06d}.png has no pose; a pose file may run past the frames present, never stop short)"
            )
    if times.is_file():
        n_times = _count_lines(times)
        if n_times < n_images:
            raise DataError(
                f"{times}: {n_times} timestamps but {n_images} frames in {folder / cameras[0]} "
                f"(frame {n_times:06d}.png has no timestamp)"
            )
    return KittiSequence(
        id=sequence,
        root=root,
        images=images,
        calib_path=calib,
        times_path=times if times.is_file() else None,
        poses_path=pose_file,
        times_lines=n_times,
        poses_lines=n_poses,
        cut_cameras=cut,
    )
