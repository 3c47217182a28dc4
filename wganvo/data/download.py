"""The real KITTI odometry archives, fetched member by member with HTTP range requests.

Archives (under `data.kitti.base_url`; their `dataset/` prefix maps to the output folder):

    data_odometry_gray.zip    dataset/sequences/XX/image_0|image_1/NNNNNN.png     about 22 GB
    data_odometry_color.zip   dataset/sequences/XX/image_2|image_3/NNNNNN.png     about 65 GB
    data_odometry_calib.zip   dataset/sequences/XX/calib.txt, times.txt           about 1 MB
    data_odometry_poses.zip   dataset/poses/XX.txt (00-10 only)                   about 4 MB

Only the members of the chosen sequences and cameras are fetched (with `max_frames`, only their
first frames; times.txt and the pose files are then cut to those frames in the output): each archive's central directory
is read with Range requests, then the spans of the chosen members, adjacent ones in one request.
A server that ignores Range gets the whole archive downloaded instead (resumably too).

The download cache (outside the output, so an interruption keeps it):

    <cache>/<archive stem>/<member>.<crc32>        verified members
    <cache>/<archive stem>/<member>.<crc32>.part   raw span bytes of a member being fetched
    <cache>/<archive>.part, <cache>/<archive>      whole-archive fallback

The CRC in the name ties a cached member to the archive version it was verified against. A run
continues every `.part` from its size; a finished member is extracted from its span with size and
CRC-32 checked, and only then renamed into the cache. The output folder is assembled from
the cache with hard links (copies across file systems) in a temporary folder, validated, and
renamed into place (`fsutil.atomic_dir`), so it never holds a partial or corrupt file.
"""

from __future__ import annotations

import functools
import os
import re
import shutil
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import BinaryIO

from wganvo.config import KITTI_SEQUENCES
from wganvo.data.http_range import RemoteFile, download_file, retry
from wganvo.data.zipremote import ZipMember, extract_member, read_central_directory, safe_member_path
from wganvo.errors import DownloadError
from wganvo.fsutil import atomic_dir
from wganvo.progress import ProgressFn

GRAY, COLOR, CALIB, POSES = (
    "data_odometry_gray.zip",
    "data_odometry_color.zip",
    "data_odometry_calib.zip",
    "data_odometry_poses.zip",
)
ARCHIVE_CAMERAS = {GRAY: ("image_0", "image_1"), COLOR: ("image_2", "image_3")}
PREFIX = "dataset/"  # every member's path starts with it; it maps to the output folder
_FRAME = re.compile(r"^dataset/sequences/(\d{2})/(image_[0-3])/(\d{6})\.png$")


@dataclass
class ArchivePlan:
    """What to fetch from one archive."""

    name: str
    url: str
    remote: RemoteFile
    members: list[ZipMember] = field(default_factory=list)  # chosen (after the whole download, if no Range)
    fetch_bytes: int = 0  # still to come over the network


@dataclass
class KittiPlan:
    """Every archive to read, the cache, and what the output will hold."""

    archives: list[ArchivePlan]
    cache: Path
    sequences: tuple[str, ...]
    cameras: tuple[str, ...]
    retries: int
    backoff: float
    max_frames: int = 0  # > 0: only the first max_frames frames of every sequence

    @property
    def fetch_bytes(self) -> int:
        return sum(a.fetch_bytes for a in self.archives)


def archive_url(base_url: str, name: str) -> str:
    return base_url.rstrip("/") + "/" + name


def _archives_for(sequences: Sequence[str], cameras: Sequence[str]) -> list[str]:
    names = [CALIB]
    if any(s in KITTI_SEQUENCES for s in sequences):
        names.append(POSES)
    for archive, cams in ARCHIVE_CAMERAS.items():
        if any(c in cams for c in cameras):
            names.append(archive)
    return names


def choose_members(
    archive: str,
    members: Sequence[ZipMember],
    sequences: Sequence[str],
    cameras: Sequence[str],
    max_frames: int = 0,
) -> list[ZipMember]:
    """The members of `archive` that the chosen sequences and cameras need (with `max_frames` > 0,
    frames numbered below it only); `DownloadError` when one is missing or any member of the
    archive has an unsafe path."""
    for m in members:
        safe_member_path(m.name, archive)
    by_name = {m.name: m for m in members}
    if archive == CALIB:
        names = [f"{PREFIX}sequences/{s}/{f}" for s in sequences for f in ("calib.txt", "times.txt")]
    elif archive == POSES:
        names = [f"{PREFIX}poses/{s}.txt" for s in sequences if s in KITTI_SEQUENCES]
    else:
        wanted = {(s, c) for s in sequences for c in cameras if c in ARCHIVE_CAMERAS[archive]}
        chosen = []
        found: set[tuple[str, str]] = set()
        for m in members:
            hit = _FRAME.match(m.name)
            if hit and (hit.group(1), hit.group(2)) in wanted and (max_frames <= 0 or int(hit.group(3)) < max_frames):
                chosen.append(m)
                found.add((hit.group(1), hit.group(2)))
        missing = sorted(wanted - found)
        if missing:
            s, c = missing[0]
            raise DownloadError(f"{archive}: no frames {PREFIX}sequences/{s}/{c}/NNNNNN.png in the archive")
        return sorted(chosen, key=lambda m: m.header_offset)
    absent = [n for n in names if n not in by_name]
    if absent:
        raise DownloadError(f"{archive}: no member {absent[0]} in the archive")
    return sorted((by_name[n] for n in names), key=lambda m: m.header_offset)


def _cached(cache: Path, archive: str, member: ZipMember) -> Path:
    stem = archive.removesuffix(".zip")
    return cache / stem / f"{member.name}.{member.crc:08x}"


def _part(path: Path) -> Path:
    return path.with_name(path.name + ".part")


def _pending(cache: Path, archive: str, member: ZipMember) -> int:
    """Span bytes still to fetch for `member` (0 when verified in the cache)."""
    final = _cached(cache, archive, member)
    if final.is_file() and final.stat().st_size == member.size:
        return 0
    part = _part(final)
    have = part.stat().st_size if part.is_file() else 0
    if have > member.span:
        part.unlink()
        have = 0
    return member.span - have


def plan_kitti(
    base_url: str,
    sequences: Sequence[str],
    cameras: Sequence[str],
    cache: str | os.PathLike[str],
    retries: int = 5,
    timeout: float = 60.0,
    backoff: float = 1.0,
    max_frames: int = 0,
) -> KittiPlan:
    """Probe the archives and read their central directories; nothing is written but the cache folder.

    `cameras` are the output's cameras (image_0..image_3); the colour archive is read only when
    image_2 or image_3 is among them.
    """
    cache = Path(cache)
    archives = []
    for name in _archives_for(sequences, cameras):
        url = archive_url(base_url, name)
        remote = RemoteFile(url, timeout=timeout)
        retry(remote.probe, url, retries, backoff)
        plan = ArchivePlan(name=name, url=url, remote=remote)
        if remote.ranges:
            assert remote.size is not None
            box: list[list[ZipMember]] = []

            def read_directory(
                remote: RemoteFile = remote, box: list = box, name: str = name, size: int = remote.size
            ) -> None:
                box[:] = [read_central_directory(remote.read, size, name)]

            retry(read_directory, url, retries, backoff)
            plan.members = choose_members(name, box[0], sequences, cameras, max_frames)
            plan.fetch_bytes = sum(_pending(cache, name, m) for m in plan.members)
        else:
            whole = cache / name
            if not whole.is_file() or remote.size not in (None, whole.stat().st_size):
                part = _part(whole)
                have = part.stat().st_size if part.is_file() else 0
                plan.fetch_bytes = max(0, (remote.size or 0) - have)
        archives.append(plan)
    return KittiPlan(archives, cache, tuple(sequences), tuple(cameras), retries, backoff, max_frames)


def _runs(members: Sequence[ZipMember], cache: Path, archive: str) -> list[list[ZipMember]]:
    """Members still to fetch, grouped into runs of adjacent spans (one request each). A member
    with a partial download starts a run of its own, resuming from its `.part`."""
    runs: list[list[ZipMember]] = []
    last_end = -1
    for m in members:
        if _pending(cache, archive, m) == 0:
            last_end = -1
            continue
        resumes = _part(_cached(cache, archive, m)).is_file()
        if runs and not resumes and m.header_offset == last_end:
            runs[-1].append(m)
        else:
            runs.append([m])
        last_end = m.span_end
    return runs


def _fetch_run(plan: ArchivePlan, run: Sequence[ZipMember], cache: Path, progress: ProgressFn | None) -> None:
    """Fetch the still-missing span bytes of a run of adjacent members in one request, extracting
    each member as soon as its span is complete. Picks up where an earlier attempt stopped."""
    todo = [m for m in run if _pending(cache, plan.name, m)]
    if not todo:
        return
    first = todo[0]
    start = first.span_end - _pending(cache, plan.name, first)
    end = todo[-1].span_end
    k = 0
    member = todo[0]
    part = _part(_cached(cache, plan.name, member))
    part.parent.mkdir(parents=True, exist_ok=True)
    f = open(part, "ab")
    try:
        pos = start
        with plan.remote.open_range(start, end) as chunks:
            for chunk in chunks:
                view = memoryview(chunk)
                while view:
                    take = min(len(view), member.span_end - pos)
                    f.write(view[:take])
                    pos += take
                    view = view[take:]
                    if progress is not None:
                        progress(take)
                    if pos == member.span_end:
                        f.close()
                        _finish(plan.name, member, part, cache)
                        k += 1
                        if k == len(todo):
                            return
                        member = todo[k]
                        part = _part(_cached(cache, plan.name, member))
                        part.parent.mkdir(parents=True, exist_ok=True)
                        f = open(part, "ab")
    finally:
        f.close()


def _finish(archive: str, member: ZipMember, part: Path, cache: Path) -> None:
    """Extract a complete span into the cache (CRC and size checked); the span is removed either
    way, so a corrupt download is fetched afresh on the next run."""
    try:
        with open(part, "rb") as src:
            _store(src, member, cache, archive)
    except DownloadError as e:
        raise DownloadError(f"{e}; the download was discarded, run again to fetch it afresh") from None
    finally:
        part.unlink(missing_ok=True)


def _store(src: BinaryIO, member: ZipMember, cache: Path, archive: str) -> None:
    """Extract a member into the cache, read-only: the output hard-links it, and an edit made
    through the output would otherwise change the cached copy behind the CRC in its name."""
    target = _cached(cache, archive, member)
    target.parent.mkdir(parents=True, exist_ok=True)
    extract_member(src, member, target, archive)
    os.chmod(target, 0o444)


def _fetch_archive(plan: ArchivePlan, kitti: KittiPlan, progress: ProgressFn | None) -> None:
    cache = kitti.cache
    if plan.remote.ranges:
        done = [0]

        def counted(n: int) -> None:
            done[0] += n
            if progress is not None:
                progress(n)

        for run in _runs(plan.members, cache, plan.name):
            retry(
                functools.partial(_fetch_run, plan, run, cache, counted),
                plan.url,
                kitti.retries,
                kitti.backoff,
                position=lambda: done[0],
            )
        return
    # Whole-archive fallback: download (resumably), then read the archive from disk.
    whole = cache / plan.name
    if whole.is_file() and plan.remote.size not in (None, whole.stat().st_size):
        whole.unlink()  # another version of the archive: fetch it again
    if not whole.is_file():
        whole.parent.mkdir(parents=True, exist_ok=True)
        part = _part(whole)
        retry(
            lambda: download_file(plan.remote, whole, progress),
            plan.url,
            kitti.retries,
            kitti.backoff,
            position=lambda: part.stat().st_size if part.exists() else 0,
        )
    size = whole.stat().st_size
    with open(whole, "rb") as f:

        def read(start: int, end: int) -> bytes:
            f.seek(start)
            return f.read(end - start)

        members = read_central_directory(read, size, plan.name)
        plan.members = choose_members(plan.name, members, kitti.sequences, kitti.cameras, kitti.max_frames)
        for m in plan.members:
            if _pending(cache, plan.name, m):
                f.seek(m.header_offset)
                _store(f, m, cache, plan.name)


def _place(src: Path, dest: Path) -> None:
    """Hard-link a cached member into the output; copy where links are impossible."""
    dest.parent.mkdir(parents=True, exist_ok=True)
    try:
        os.link(src, dest)
    except OSError:
        shutil.copyfile(src, dest)


def fetch_kitti(plan: KittiPlan, out: str | os.PathLike[str], progress: ProgressFn | None = None) -> list[str]:
    """Fetch what `plan` lists (progress in bytes) and build `out` in KITTI layout, atomically.

    `out` gets `sequences/XX/<camera>/NNNNNN.png`, `sequences/XX/calib.txt`, `times.txt` and
    `poses/XX.txt` (00-10), then is validated like a local folder before it appears. Where the
    frames are a prefix (`max_frames`), times.txt and the pose file are cut copies of the cached
    ones. Returns one line per sequence so cut (`KittiSequence.partial_note`).
    """
    from wganvo.data.kitti import read_sequence, write_prefix
    from wganvo.data.local import renamed_errors, validate_tree

    out = Path(out)
    for archive in plan.archives:
        _fetch_archive(archive, plan, progress)
    with_poses = [s for s in plan.sequences if s in KITTI_SEQUENCES]
    notes: list[str] = []
    with atomic_dir(out) as tmp, renamed_errors(tmp, out):
        for archive in plan.archives:
            for m in archive.members:
                rel = safe_member_path(m.name, archive.name).relative_to(PREFIX.rstrip("/"))
                _place(_cached(plan.cache, archive.name, m), tmp / rel)
        for s in plan.sequences:
            seq = read_sequence(tmp, s, plan.cameras, require_poses=s in with_poses)
            if (note := seq.partial_note()) is not None:
                notes.append(note.replace(str(tmp), str(out)))
            for path, lines in ((seq.times_path, seq.times_lines), (seq.poses_path, seq.poses_lines)):
                if path is not None and lines > len(seq):
                    placed = path.with_name(path.name + ".full")
                    os.replace(path, placed)  # the output's own hard link or copy, never the cache's name
                    write_prefix(placed, path, len(seq))
                    placed.unlink()
        validate_tree(tmp, plan.sequences, plan.cameras, with_poses)
    return notes
