"""A table's identity by content: what it holds, as its own metadata states it, and the hash of its bytes.

    {"name": "03m frames", "kind": "frames", "table": "03m", "sequence": "03", "mirrored": true,
     "rows": 300, "image_size": [128, 96], "path": "data/frames/03m.arrow",
     "sha256": "...", "md5": "..."}

A model records the identity of every table it was trained on, a checkpoint resumes only on the
same bytes (the fingerprint of the identities), and MLflow shows them as the run's datasets: the
SHA-256 as the dataset digest and the MD5, which is the hash DVC records for the file in dvc.lock.
The name on disk is never trusted: `sequence` and `mirrored` come from the table's metadata.
"""

from __future__ import annotations

import hashlib
import os
from collections.abc import Iterable, Mapping
from typing import Any

from wganvo.data.frames import FrameTable
from wganvo.data.points import PointTable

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
    return {k: identity[k] for k in ("name", "sequence", "mirrored", "rows", "sha256")}
