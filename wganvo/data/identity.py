"""A table's identity by content: what it holds, as its own metadata states it, and the hash of its bytes.

    {"name": "03m frames", "kind": "frames", "table": "03m", "sequence": "03", "mirrored": true,
     "rows": 300, "image_size": [128, 96], "path": "data/frames/03m.arrow",
     "sha256": "...", "md5": "..."}

A model records the identity of every table it was trained on, a checkpoint resumes only on the
same bytes (the fingerprint of the identities), and MLflow shows them as the run's datasets: the
SHA-256 as the dataset digest and the MD5, which is the hash DVC records for the file in dvc.lock.
The name on disk is never trusted: `sequence` and `mirrored` come from the table's metadata, and what
decides whether two tables share data is their content: the `checksum` of their data (stored in the
table, verified when it is opened; metadata edits leave it unchanged) and, frame by frame, the
`frame_digests` of their images (a prefix or a part of a table, mirrored or not, shares them).
"""

from __future__ import annotations

import base64
import hashlib
import os
from collections.abc import Iterable, Mapping
from typing import Any

import numpy as np

from wganvo.data.frames import FrameTable
from wganvo.data.points import PointTable
from wganvo.errors import DataError

CHUNK = 1 << 22


def file_digests(path: str | os.PathLike[str]) -> tuple[str, str]:
    """(SHA-256, MD5) hex digests of a file's bytes, in one read (~0.5 GB/s)."""
    sha, md5 = hashlib.sha256(), hashlib.md5(usedforsecurity=False)
    with open(path, "rb") as f:
        for chunk in iter(lambda: f.read(CHUNK), b""):
            sha.update(chunk)
            md5.update(chunk)
    return sha.hexdigest(), md5.hexdigest()


def table_identity(table: FrameTable | PointTable) -> dict[str, Any]:
    """The identity of an opened frames or points table (see the module docstring)."""
    kind = "frames" if isinstance(table, FrameTable) else "points"
    sha, md5 = file_digests(table.path)
    out: dict[str, Any] = {
        "name": f"{table.name} {kind}",
        "kind": kind,
        "table": table.name,
        "sequence": table.sequence,
        "mirrored": table.mirrored,
        "rows": len(table),
        "checksum": table.metadata["checksum"],  # of the data alone: a metadata edit leaves it unchanged
    }
    if isinstance(table, FrameTable):
        out["image_size"] = list(table.image_size)
    out.update(path=str(table.path), sha256=sha, md5=md5)
    return out


def fingerprint(identities: Iterable[Mapping[str, Any]]) -> str:
    """A short hash of the tables' names and bytes: equal only for the same tables with the same content."""
    digest = hashlib.sha256()
    for t in identities:
        digest.update(f"{t['name']}:{t['sha256']};".encode())
    return digest.hexdigest()[:16]


def sequences_of(identities: Iterable[Mapping[str, Any]]) -> set[str]:
    """The raw sequences (mirrored or not) the tables hold, by their own metadata."""
    return {str(t["sequence"]) for t in identities}


def short(identity: Mapping[str, Any]) -> dict[str, Any]:
    """What an exported model keeps of a table's identity (no path: the file may move)."""
    return {k: identity[k] for k in ("name", "sequence", "mirrored", "rows", "checksum", "sha256")}


def frame_digests(images: np.ndarray) -> np.ndarray:
    """(N, H, W) uint8 -> sorted unique uint64 digests of the frames, the same for a frame and its
    mirror image (the smaller of the two BLAKE2b digests); uniform frames (a blank image could be
    anyone's) are left out. Two tables share frames exactly when these sets meet (~0.1 ms a frame)."""
    out = []
    for image in images:
        if image.size == 0 or image.min() == image.max():
            continue
        a = hashlib.blake2b(np.ascontiguousarray(image).tobytes(), digest_size=8).digest()
        b = hashlib.blake2b(np.ascontiguousarray(image[:, ::-1]).tobytes(), digest_size=8).digest()
        out.append(int.from_bytes(min(a, b), "little"))
    return np.unique(np.asarray(out, dtype=np.uint64))


def pack_digests(digests: np.ndarray) -> str:
    """Frame digests as text (base64 of their bytes): JSON-able, for a model's meta (8 bytes a frame)."""
    return base64.b64encode(np.asarray(digests, dtype="<u8").tobytes()).decode("ascii")


def unpack_digests(text: object, path: str | os.PathLike[str]) -> np.ndarray:
    """The digests `pack_digests` wrote; a DataError naming `path` when the text is not that."""
    try:
        if not isinstance(text, str):
            raise ValueError(type(text).__name__)
        raw = base64.b64decode(text.encode("ascii"), validate=True)
        if len(raw) % 8:
            raise ValueError("length")
    except (ValueError, UnicodeEncodeError):
        raise DataError(f"{path}: its frame_digests are not what finetune writes (the file was edited?)") from None
    return np.frombuffer(raw, dtype="<u8").astype(np.uint64)


def check_held_out(tables: Iterable[FrameTable], held_out: str | os.PathLike[str], fold: str) -> None:
    """Refuse a training set holding a frame of the held-out table `held_out` (fold `fold`), by content:
    a table whose frames (or their mirror images) are frames of it is a copy, part or relabelled version
    of it, whatever its name and metadata say, of either domain. Uniform frames (a black image could be
    anyone's) are not compared (`frame_digests`). A missing held-out table is not checked (evaluate
    checks the model's frame digests against it again)."""
    from pathlib import Path

    from wganvo.data.frames import open_frames

    if not Path(held_out).is_file():
        return
    held = frame_digests(open_frames(held_out).images)
    for table in tables:
        shared = np.intersect1d(frame_digests(table.images), held)
        if shared.size:
            raise DataError(
                f"{table.path}: {shared.size} of its frames are frames of the held-out sequence {fold} "
                f"({held_out}): fold {fold} never trains on the sequence it scores"
            )
