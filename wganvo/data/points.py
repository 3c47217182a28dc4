"""The points table: stereo-triangulated 3-D points per frame, for the reprojection loss (paper, eq. 7-9).

`data/points/XX.arrow` (and the mirrored `XXm.arrow`, x -> -x) hold one row per frame:

    frame    int32                                   frame index, as in the frames table
    points   list<fixed_size_list<float32>[3]>       the frame's points in its camera-0 coordinates, metres

and schema metadata (UTF-8 JSON values): `sequence`, `mirrored`, `format`, and the triangulation
settings that made it. Written as one uncompressed record batch; `open_points` maps it and hands out
zero-copy views: `offsets` (N + 1,) and `values` (T, 3), frame k's points being
`values[offsets[k]:offsets[k + 1]]`.
"""

from __future__ import annotations

import hashlib
import json
import os
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import pyarrow as pa

from wganvo.data.frames import (
    check_finite,
    content_digest,
    open_ipc,
    primitive_array,
    primitive_view,
    verify_checksum,
)
from wganvo.errors import DataError
from wganvo.fsutil import atomic_path, atomic_paths

FORMAT = "wganvo.points/1"
POINTS_TYPE = pa.list_(pa.list_(pa.float32(), 3))


@dataclass(frozen=True)
class PointTable:
    """One opened points table; `offsets` and `values` are read-only views of the memory map."""

    path: Path
    sequence: str
    mirrored: bool
    frames: np.ndarray  # (N,) int32
    offsets: np.ndarray  # (N + 1,) int32
    values: np.ndarray  # (T, 3) float32
    metadata: Mapping[str, Any]

    @property
    def name(self) -> str:
        return self.sequence + ("m" if self.mirrored else "")

    @property
    def counts(self) -> np.ndarray:
        """(N,) number of points of each frame."""
        return np.diff(self.offsets)

    def points(self, k: int) -> np.ndarray:
        """(n_k, 3) float32 points of row k (a view)."""
        return self.values[self.offsets[k] : self.offsets[k + 1]]

    def __len__(self) -> int:
        return int(self.frames.shape[0])


def _points_batch(
    sequence: str,
    points: Sequence[np.ndarray],
    frames: np.ndarray | None,
    mirrored: bool,
    extra: Mapping[str, Any] | None,
) -> pa.RecordBatch:
    n = len(points)
    frames = np.arange(n, dtype=np.int32) if frames is None else np.asarray(frames, dtype=np.int32)
    if frames.shape != (n,):
        raise ValueError(f"write_points: {frames.shape[0]} frame ids for {n} rows")
    arrays = [np.asarray(p, dtype=np.float32).reshape(-1, 3) for p in points]
    counts = np.array([len(a) for a in arrays], dtype=np.int64)
    offsets = np.zeros(n + 1, dtype=np.int32)
    np.cumsum(counts, out=offsets[1:])
    values = np.concatenate(arrays, axis=0) if n else np.zeros((0, 3), np.float32)
    flat = primitive_array(np.ascontiguousarray(values).reshape(-1), pa.float32())
    column = pa.ListArray.from_arrays(primitive_array(offsets, pa.int32()), pa.FixedSizeListArray.from_arrays(flat, 3))
    meta = {
        "format": FORMAT,
        "sequence": str(sequence),
        "mirrored": bool(mirrored),
        **(dict(extra or {})),
        "checksum": content_digest(frames, offsets, values),
    }
    batch = pa.record_batch([primitive_array(frames, pa.int32()), column], names=["frame", "points"])
    return batch.replace_schema_metadata({k: json.dumps(v) for k, v in meta.items()})


def _write_batch(path: Path, batch: pa.RecordBatch) -> None:
    with pa.OSFile(str(path), "wb") as sink, pa.ipc.new_file(sink, batch.schema) as writer:
        writer.write_batch(batch)


def write_points(
    path: str | os.PathLike[str],
    *,
    sequence: str,
    points: Sequence[np.ndarray],
    frames: np.ndarray | None = None,
    mirrored: bool = False,
    extra: Mapping[str, Any] | None = None,
) -> None:
    """Write a points table atomically: `points[k]` (n_k, 3) are the points of frame `frames[k]`."""
    batch = _points_batch(sequence, points, frames, mirrored, extra)
    with atomic_path(path) as tmp:
        _write_batch(tmp, batch)


def write_point_pair(
    path: str | os.PathLike[str],
    path_mirrored: str | os.PathLike[str],
    *,
    sequence: str,
    points: Sequence[np.ndarray],
    points_mirrored: Sequence[np.ndarray],
    frames: np.ndarray | None = None,
    extra: Mapping[str, Any] | None = None,
) -> None:
    """A points table and its mirror, which appear together or not at all (fsutil.atomic_paths),
    both stamped with the same `pair` token, so a reader can tell a torn pair (`check_pair`)."""
    digest = hashlib.sha256()
    for p in points:
        digest.update(np.ascontiguousarray(p, dtype=np.float32).tobytes() + b";")
    token = {**dict(extra or {}), "pair": digest.hexdigest()[:16]}
    batches = [
        _points_batch(sequence, points, frames, False, token),
        _points_batch(sequence, points_mirrored, frames, True, token),
    ]
    with atomic_paths([path_mirrored, path]) as (tmp_mirrored, tmp):  # the original last: the commit point
        _write_batch(tmp, batches[0])
        _write_batch(tmp_mirrored, batches[1])


def check_pair(table: PointTable, mirror: PointTable) -> None:
    """A one-line DataError when a points table and its mirror come from different triangulations."""
    a, b = table.metadata.get("pair"), mirror.metadata.get("pair")
    if a != b:
        raise DataError(
            f"{mirror.path}: not the mirror of {table.path} (pair {b!r}, expected {a!r}): the triangulation that "
            "wrote them was interrupted or one was replaced; run the triangulate stage again"
        )


def open_points(path: str | os.PathLike[str]) -> PointTable:
    """Open a points table through a memory map (zero-copy offsets and values)."""
    path = Path(path)
    batch, meta = open_ipc(path, "points")
    for key in ("sequence", "mirrored"):
        if key not in meta:
            raise DataError(f"{path}: metadata lacks {key!r} (not a wganvo points table?)")
    names = batch.schema.names
    if names[:2] != ["frame", "points"] or batch.schema.field("points").type != POINTS_TYPE:
        raise DataError(f"{path}: expected columns frame (int32), points ({POINTS_TYPE}); got {batch.schema}")
    frame, col = batch.column(0), batch.column(1)
    if frame.type != pa.int32() or frame.null_count or col.null_count:
        raise DataError(f"{path}: column 'frame' must be int32 and no column may hold nulls")
    offsets = primitive_view(col.offsets, np.int32)
    # `values` of a ListArray ignores a slice offset; a freshly read file has none (offsets[0] == 0).
    values = primitive_view(col.values.values, np.float32).reshape(-1, 3)
    if len(offsets) != len(col) + 1 or (len(offsets) and offsets[0] != 0):
        raise DataError(f"{path}: points column is sliced (offset {offsets[0]}); not written by wganvo")
    frames = primitive_view(frame, np.int32)
    check_finite(values, f"{path}: column 'points'", "point")
    verify_checksum(meta, path, frames, offsets, values)
    return PointTable(
        path=path,
        sequence=str(meta["sequence"]),
        mirrored=bool(meta["mirrored"]),
        frames=frames,
        offsets=offsets,
        values=values,
        metadata=meta,
    )
