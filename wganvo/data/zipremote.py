"""ZIP archives read piecewise (over HTTP ranges): central directory, member spans, verified extraction.

Only the bytes of the members asked for need to travel. The end-of-central-directory record (and
its ZIP64 form, which the 22 GB KITTI archives use) is found in the archive's last bytes, the
central directory read in one range, and each member's bytes in another. A member's *span* is
`[header_offset, span_end)`: its local header, its data and any data descriptor, up to where the
next member (or the central directory) starts; the local header's own extra field may differ in
length from the central one, so the data start is read from the local header, never guessed.

Extraction streams the compressed data through zlib (raw deflate) or copies it (stored), checks
size and CRC-32 against the central directory, and writes under a temporary name renamed into
place, so a corrupt or short member never appears under its final name.
"""

from __future__ import annotations

import os
import re
import struct
import zlib
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import PurePosixPath
from typing import BinaryIO

from wganvo.errors import DownloadError
from wganvo.fsutil import atomic_path

CHUNK = 1 << 20  # bytes per read of a span
TAIL = 1024  # first guess at the archive's end records (no archive comment: 22 bytes + ZIP64's 76)
MAX_TAIL = 22 + 0xFFFF + 20 + 56  # EOCD with the longest comment, ZIP64 locator and record

_EOCD = struct.Struct("<4sHHHHIIH")  # end of central directory, 22 bytes
_EOCD_SIG = b"PK\x05\x06"
_LOCATOR = struct.Struct("<4sIQI")  # ZIP64 end of central directory locator, 20 bytes
_LOCATOR_SIG = b"PK\x06\x07"
_EOCD64 = struct.Struct("<4sQHHIIQQQQ")  # ZIP64 end of central directory record, 56 bytes
_EOCD64_SIG = b"PK\x06\x06"
_CENTRAL = struct.Struct("<4sHHHHHHIIIHHHHHII")  # central directory file header, 46 bytes
_CENTRAL_SIG = b"PK\x01\x02"
_LOCAL = struct.Struct("<4sHHHHHIIIHH")  # local file header, 30 bytes
_LOCAL_SIG = b"PK\x03\x04"
_ZIP64_EXTRA = 0x0001
STORED, DEFLATED = 0, 8


# --------------------------------------------------------------------------------------------
# Member names


def safe_member_path(name: str, archive: str = "archive") -> PurePosixPath:
    """The relative path of a member, or `DownloadError` for an absolute or escaping name (zip slip)."""
    if not name or "\\" in name or "\x00" in name:
        raise DownloadError(f"{archive}: member {name!r} has an unsafe name (empty, backslash or NUL); refusing")
    path = PurePosixPath(name)
    if path.is_absolute() or re.match(r"^[A-Za-z]:", name) or ".." in path.parts:
        raise DownloadError(f"{archive}: member {name!r} has an unsafe path (absolute or '..'); refusing")
    return path


# --------------------------------------------------------------------------------------------
# Central directory


@dataclass(frozen=True)
class ZipMember:
    """One central-directory entry; its bytes in the archive are `[header_offset, span_end)`."""

    name: str
    header_offset: int
    compressed_size: int
    size: int
    crc: int
    method: int
    flags: int
    span_end: int

    @property
    def span(self) -> int:
        return self.span_end - self.header_offset

    @property
    def is_dir(self) -> bool:
        return self.name.endswith("/")


def _zip64_values(extra: bytes, wanted: list[str], archive: str, name: str) -> dict[str, int]:
    """Decode the ZIP64 extended-information extra field: the 8-byte values of the `wanted`
    fields (those set to 0xFFFFFFFF in the fixed header), in the order the format fixes."""
    pos = 0
    while pos + 4 <= len(extra):
        tag, length = struct.unpack_from("<HH", extra, pos)
        body = extra[pos + 4 : pos + 4 + length]
        if tag == _ZIP64_EXTRA:
            values = {}
            for i, field in enumerate(wanted):
                if 8 * (i + 1) > len(body):
                    break
                values[field] = struct.unpack_from("<Q", body, 8 * i)[0]
            if len(values) != len(wanted):
                raise DownloadError(f"{archive}: member {name!r}: ZIP64 extra field too short for {wanted}")
            return values
        pos += 4 + length
    raise DownloadError(f"{archive}: member {name!r}: sizes say ZIP64 but there is no ZIP64 extra field")


def _find_eocd(tail: bytes) -> int:
    """Position in `tail` of a well-formed end-of-central-directory record, or -1."""
    pos = len(tail)
    while (pos := tail.rfind(_EOCD_SIG, 0, pos)) >= 0:
        if pos + _EOCD.size <= len(tail) and pos + _EOCD.size + _EOCD.unpack_from(tail, pos)[7] == len(tail):
            return pos
    return -1


def read_central_directory(read: Callable[[int, int], bytes], size: int, archive: str = "archive") -> list[ZipMember]:
    """Parse a ZIP archive's central directory through `read(start, end) -> bytes` (end exclusive).

    Handles ZIP64 end records and ZIP64 extra fields; multi-disk archives are refused. Returns the
    members (directories included) in central-directory order, each with its span end.
    """
    if size < _EOCD.size:
        raise DownloadError(f"{archive}: {size} bytes is too short to be a ZIP archive")
    tail_start = max(0, size - TAIL)
    tail = read(tail_start, size)
    eocd = _find_eocd(tail)
    if eocd < 0 and tail_start > 0:
        tail_start = max(0, size - MAX_TAIL)
        tail = read(tail_start, size)
        eocd = _find_eocd(tail)
    if eocd < 0:
        raise DownloadError(f"{archive}: not a ZIP archive (no end-of-central-directory record)")

    def window(start: int, end: int) -> bytes:  # archive bytes; what the tail holds is not read again
        if start >= tail_start:
            return tail[start - tail_start : end - tail_start]
        if end > tail_start:
            return read(start, tail_start) + tail[: end - tail_start]
        return read(start, end)

    _, disk, cd_disk, n_disk, n_total, cd_size, cd_offset, _ = _EOCD.unpack_from(tail, eocd)
    eocd_abs = tail_start + eocd
    loc = eocd - _LOCATOR.size
    if loc >= 0 and tail[loc : loc + 4] == _LOCATOR_SIG:
        _, _, rec_offset, _ = _LOCATOR.unpack_from(tail, loc)
        if rec_offset + _EOCD64.size > tail_start + loc:
            raise DownloadError(f"{archive}: ZIP64 locator points past itself (offset {rec_offset})")
        rec = window(rec_offset, rec_offset + _EOCD64.size)
        sig, _, _, _, disk, cd_disk, n_disk, n_total, cd_size, cd_offset = _EOCD64.unpack(rec)
        if sig != _EOCD64_SIG:
            raise DownloadError(f"{archive}: no ZIP64 end-of-central-directory record at offset {rec_offset}")
        cd_end_limit = rec_offset
    elif 0xFFFF in (n_total, n_disk) or 0xFFFFFFFF in (cd_size, cd_offset):
        raise DownloadError(f"{archive}: end record says ZIP64 but there is no ZIP64 locator")
    else:
        cd_end_limit = eocd_abs
    if disk != 0 or cd_disk != 0 or n_disk != n_total:
        raise DownloadError(f"{archive}: multi-disk (spanned) archives are not supported")
    if cd_offset + cd_size > cd_end_limit:
        raise DownloadError(
            f"{archive}: central directory [{cd_offset}, {cd_offset + cd_size}) overlaps the end records "
            f"at {cd_end_limit}"
        )

    cd = window(cd_offset, cd_offset + cd_size)
    if len(cd) != cd_size:
        raise DownloadError(f"{archive}: read {len(cd)} bytes of the {cd_size}-byte central directory")
    raw: list[tuple[str, int, int, int, int, int, int]] = []
    pos = 0
    for index in range(n_total):
        if pos + _CENTRAL.size > len(cd) or cd[pos : pos + 4] != _CENTRAL_SIG:
            raise DownloadError(f"{archive}: central directory entry {index} is malformed (offset {cd_offset + pos})")
        (_, _, _, flags, method, _, _, crc, csize, usize, nlen, xlen, clen, disk_start, _, _, offset) = (
            _CENTRAL.unpack_from(cd, pos)
        )
        start = pos + _CENTRAL.size
        name_bytes = cd[start : start + nlen]
        extra = cd[start + nlen : start + nlen + xlen]
        pos = start + nlen + xlen + clen
        if pos > len(cd):
            raise DownloadError(f"{archive}: central directory entry {index} runs past the directory's end")
        name = name_bytes.decode("utf-8" if flags & 0x800 else "cp437")
        wanted = [f for f, v in (("size", usize), ("csize", csize), ("offset", offset)) if v == 0xFFFFFFFF]
        if disk_start == 0xFFFF:
            wanted.append("disk")
        if wanted:
            values = _zip64_values(extra, [w for w in wanted if w != "disk"], archive, name)
            usize = values.get("size", usize)
            csize = values.get("csize", csize)
            offset = values.get("offset", offset)
        raw.append((name, offset, csize, usize, crc, method, flags))
    if pos != len(cd):
        raise DownloadError(f"{archive}: central directory has {len(cd) - pos} bytes after its {n_total} entries")

    # Span ends: where the next member by offset starts, or the central directory.
    by_offset = sorted(range(len(raw)), key=lambda i: raw[i][1])
    span_end = [0] * len(raw)
    for k, i in enumerate(by_offset):
        nxt = raw[by_offset[k + 1]][1] if k + 1 < len(by_offset) else cd_offset
        name, offset, csize = raw[i][0], raw[i][1], raw[i][2]
        if offset + _LOCAL.size + csize > nxt:
            raise DownloadError(f"{archive}: member {name!r} at offset {offset} overlaps the next member")
        span_end[i] = nxt
    return [ZipMember(*r, span_end=e) for r, e in zip(raw, span_end, strict=True)]


# --------------------------------------------------------------------------------------------
# Extraction


def extract_member(src: BinaryIO, member: ZipMember, dest: str | os.PathLike[str], archive: str = "archive") -> None:
    """Extract one member from `src`, positioned at the member's local header, to `dest`.

    Size and CRC-32 are checked against the central directory; `dest` appears only when both
    match (written to a temporary sibling and renamed).
    """
    where = f"{archive}: {member.name}"
    header = src.read(_LOCAL.size)
    if len(header) != _LOCAL.size or header[:4] != _LOCAL_SIG:
        raise DownloadError(f"{where}: no local file header at offset {member.header_offset}")
    _, _, flags, _, _, _, _, _, _, nlen, xlen = _LOCAL.unpack(header)
    local_name = src.read(nlen)
    if local_name.decode("utf-8" if flags & 0x800 else "cp437", errors="replace") != member.name:
        raise DownloadError(f"{where}: local header names {local_name[:60]!r} (central directory disagrees)")
    if len(src.read(xlen)) != xlen:
        raise DownloadError(f"{where}: truncated local header")
    if member.flags & 0x1:
        raise DownloadError(f"{where}: encrypted members are not supported")
    if member.method == DEFLATED:
        inflater = zlib.decompressobj(-15)  # raw deflate, no zlib header
    elif member.method == STORED:
        inflater = None
    else:
        raise DownloadError(f"{where}: compression method {member.method} is not supported (stored or deflate only)")
    crc, written, remaining = 0, 0, member.compressed_size
    with atomic_path(dest) as tmp, open(tmp, "wb") as out:
        try:
            while remaining:
                chunk = src.read(min(CHUNK, remaining))
                if not chunk:
                    raise DownloadError(f"{where}: data ends {remaining} bytes early")
                remaining -= len(chunk)
                data = inflater.decompress(chunk, member.size - written + 1) if inflater else chunk
                if inflater is not None and inflater.unconsumed_tail:
                    raise DownloadError(f"{where}: inflates to more than the {member.size} bytes it declares")
                crc = zlib.crc32(data, crc)
                written += len(data)
                if written > member.size:
                    raise DownloadError(f"{where}: more than the {member.size} bytes it declares")
                out.write(data)
            if inflater is not None:
                data = inflater.flush()
                crc, written = zlib.crc32(data, crc), written + len(data)
                out.write(data)
                if not inflater.eof:
                    raise DownloadError(f"{where}: deflate stream is incomplete (corrupt data)")
        except zlib.error as e:
            raise DownloadError(f"{where}: corrupt deflate data ({e})") from None
        if written != member.size:
            raise DownloadError(f"{where}: extracted {written} bytes, the archive says {member.size}")
        if crc != member.crc:
            raise DownloadError(f"{where}: CRC-32 mismatch (archive says {member.crc:08x}, data gives {crc:08x})")
