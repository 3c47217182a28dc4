"""The frames table: one sequence of preprocessed frames in a memory-mappable Arrow IPC file.

`data/frames/XX.arrow` (preprocess) and `data/frames/XXm.arrow` (mirror) hold one row per frame:

    frame   int32                              frame index in the raw sequence (0, 1, ...)
    image   fixed_size_binary[H * W]           the grey H x W uint8 image, row-major
    T_w_c   fixed_size_list<float64>[12]       the KITTI pose row of T_w_c0 (absent without ground truth)

and schema metadata (UTF-8 JSON values): `sequence` ('08'), `mirrored` (true/false), `image_size`
[W, H], `native_size` [W, H] of the raw images, `crop_box` [x0, y0, w, h] in the raw image, `K` (3x3,
of the stored W x H image), `paper_translation` (mirrored tables only), `format` (this module's
version).

The file is uncompressed and written as a single record batch, so `open_frames` maps it and hands out
numpy views of the mapped buffers (zero-copy): opening a table costs nothing, and the pages of the
images a batch touches are all that is ever read.
"""

from __future__ import annotations

import hashlib
import json
import os
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any, overload

import numpy as np
import pyarrow as pa

from wganvo.errors import DataError
from wganvo.fsutil import atomic_path
from wganvo.geometry.se3 import from_kitti_rows, to_kitti_rows

FORMAT = "wganvo.frames/1"
_META_KEYS = ("sequence", "mirrored", "image_size", "native_size", "crop_box", "K")


@dataclass(frozen=True)
class FrameTable:
    """One opened frames table. The arrays are read-only views of the memory map (poses a small copy)."""

    path: Path
    sequence: str  # the raw sequence id ('08'), also for the mirrored table
    mirrored: bool
    images: np.ndarray  # (N, H, W) uint8, zero-copy
    pose_rows: np.ndarray | None  # (N, 12) float64 KITTI rows, zero-copy; None without ground truth
    poses: np.ndarray | None  # (N, 4, 4) float64 T_w_c0; None without ground truth
    K: np.ndarray  # (3, 3) float64 intrinsics of the stored images
    frames: np.ndarray  # (N,) int32
    native_size: tuple[int, int]  # (w, h) of the raw images
    crop_box: tuple[int, int, int, int]  # (x0, y0, w, h) in the raw image
    metadata: Mapping[str, Any]  # every metadata key, JSON-decoded

    @property
    def name(self) -> str:
        """The table's name in `data/frames/`: '08' or '08m'."""
        return self.sequence + ("m" if self.mirrored else "")

    @property
    def image_size(self) -> tuple[int, int]:
        """(w, h) of the stored images."""
        return int(self.images.shape[2]), int(self.images.shape[1])

    def __len__(self) -> int:
        return int(self.frames.shape[0])


def write_frames(
    path: str | os.PathLike[str],
    *,
    sequence: str,
    images: np.ndarray,
    K: np.ndarray,
    native_size: tuple[int, int],
    crop_box: tuple[int, int, int, int],
    poses: np.ndarray | None,
    frames: np.ndarray | None = None,
    mirrored: bool = False,
    extra: Mapping[str, Any] | None = None,
) -> None:
    """Write a frames table atomically (see the module docstring for the schema).

    images (N, H, W) uint8; poses (N, 4, 4) T_w_c0 or None; frames (N,) (default 0..N-1); extra:
    more JSON-able metadata.
    """
    images = np.ascontiguousarray(images)
    if images.ndim != 3 or images.dtype != np.uint8:
        raise ValueError(f"write_frames expects (N, H, W) uint8 images, got {images.shape} {images.dtype}")
    n, h, w = images.shape
    frames = np.arange(n, dtype=np.int32) if frames is None else np.asarray(frames, dtype=np.int32)
    if frames.shape != (n,):
        raise ValueError(f"write_frames: {frames.shape[0]} frame ids for {n} images")
    K = np.asarray(K, dtype=np.float64)
    if K.shape != (3, 3):
        raise ValueError(f"write_frames expects a 3x3 K, got {K.shape}")

    columns = {
        "frame": primitive_array(frames, pa.int32()),
        # Built straight on the numpy buffer: no per-row Python objects, no copy.
        "image": pa.FixedSizeBinaryArray.from_buffers(pa.binary(h * w), n, [None, pa.py_buffer(images)]),
    }
    rows = None
    if poses is not None:
        poses = np.asarray(poses, dtype=np.float64)
        if poses.shape != (n, 4, 4):
            raise ValueError(f"write_frames: poses {poses.shape} for {n} images (expected ({n}, 4, 4))")
        rows = np.ascontiguousarray(to_kitti_rows(poses)).reshape(-1)
        columns["T_w_c"] = pa.FixedSizeListArray.from_arrays(primitive_array(rows, pa.float64()), 12)
    meta = {
        "format": FORMAT,
        "sequence": str(sequence),
        "mirrored": bool(mirrored),
        "image_size": [int(w), int(h)],
        "native_size": [int(v) for v in native_size],
        "crop_box": [int(v) for v in crop_box],
        "K": K.tolist(),
        **(dict(extra) if extra else {}),
        "checksum": content_digest(frames, images, rows),
    }
    batch = pa.record_batch(list(columns.values()), names=list(columns))
    batch = batch.replace_schema_metadata({k: json.dumps(v) for k, v in meta.items()})
    with atomic_path(path) as tmp:
        with pa.OSFile(str(tmp), "wb") as sink, pa.ipc.new_file(sink, batch.schema) as writer:
            writer.write_batch(batch)


def content_digest(*arrays: np.ndarray | None) -> str:
    """SHA-256 (first 16 hex digits) of the arrays' bytes: a table's `checksum`, stored in its
    metadata when written and compared when opened, so a flipped byte in its data is an error, not
    a silently different image or pose (Arrow IPC files carry no checksum of their own)."""
    digest = hashlib.sha256()
    for a in arrays:
        # The raw bytes, empty arrays included (a memoryview cast refuses a zero in the shape).
        data = b"-" if a is None else np.ascontiguousarray(a).reshape(-1).view(np.uint8)
        digest.update(data)  # type: ignore[arg-type]  # an ndarray is a buffer; numpy's stubs do not say so
    return digest.hexdigest()[:16]


def verify_checksum(meta: Mapping[str, Any], path: Path, *arrays: np.ndarray | None) -> None:
    """A one-line DataError when the table's content does not match the checksum it was written with."""
    expected = meta.get("checksum")
    if not isinstance(expected, str):
        raise DataError(
            f"{path}: no content checksum in its metadata (edited, or not written by wganvo; run its stage again)"
        )
    if content_digest(*arrays) != expected:
        raise DataError(f"{path}: its content does not match its checksum (the file is corrupt; run its stage again)")


def read_metadata(schema: pa.Schema, path: Path) -> dict[str, Any]:
    """Schema metadata of a wganvo table, JSON-decoded; DataError when a key is missing or garbled."""
    raw = schema.metadata or {}
    out: dict[str, Any] = {}
    for key, value in raw.items():
        try:
            out[key.decode()] = json.loads(value)
        except (UnicodeDecodeError, json.JSONDecodeError):
            raise DataError(f"{path}: metadata {key!r} is not JSON") from None
    return out


def check_finite(values: np.ndarray, what: str, unit: str) -> None:
    """DataError naming `what` and the first `unit` (row index) holding NaN or infinity."""
    ok = np.isfinite(values)
    if not ok.all():
        row = int(np.argwhere(~ok)[0][0]) if values.ndim > 1 else int(np.argmin(ok))
        raise DataError(f"{what}: {unit} {row} holds NaN or infinity (expected finite numbers)")


def meta_ints(meta: Mapping[str, Any], key: str, n: int, path: Path) -> tuple[int, ...]:
    """Metadata `key` as `n` integers, or a DataError naming the file and the key."""
    value = meta[key]
    ok = isinstance(value, list) and len(value) == n
    ok = ok and all(
        not isinstance(v, bool) and (isinstance(v, int) or (isinstance(v, float) and v.is_integer())) for v in value
    )
    if not ok:
        raise DataError(f"{path}: metadata {key} is {value!r:.60}, expected {n} integers")
    return tuple(int(v) for v in value)


def open_ipc(path: str | os.PathLike[str], kind: str) -> tuple[pa.RecordBatch, dict[str, Any]]:
    """Memory-map an Arrow IPC file and return its single record batch (zero-copy) and metadata."""
    path = Path(path)
    if not path.is_file():
        raise DataError(f"{path}: no such {kind} table")
    try:
        source = pa.memory_map(str(path), "r")
        reader = pa.ipc.open_file(source)
        if reader.num_record_batches != 1:
            # Several batches would make the columns non-contiguous; this module never writes that.
            raise DataError(f"{path}: {reader.num_record_batches} record batches, expected 1 (not written by wganvo?)")
        batch = reader.get_batch(0)
    except pa.ArrowInvalid as e:
        raise DataError(f"{path}: not an Arrow IPC file ({e})") from None
    return batch, read_metadata(reader.schema, path)


@overload
def _column(batch: pa.RecordBatch, name: str, path: Path) -> pa.Array: ...
@overload
def _column(batch: pa.RecordBatch, name: str, path: Path, required: bool) -> pa.Array | None: ...
def _column(batch: pa.RecordBatch, name: str, path: Path, required: bool = True) -> pa.Array | None:
    idx = batch.schema.get_field_index(name)
    if idx < 0:
        if required:
            raise DataError(f"{path}: no column {name!r} (has {', '.join(batch.schema.names)})")
        return None
    col = batch.column(idx)
    if col.null_count:
        raise DataError(f"{path}: column {name!r} has {col.null_count} null values")
    return col


def primitive_array(values: np.ndarray, type_: pa.DataType) -> pa.Array:
    """A 1-d numpy array as an Arrow array on its own buffer (no copy). `pa.array` would do the same,
    but it imports pandas to ask whether the array is a pandas one: half a second of start-up."""
    values = np.ascontiguousarray(values, dtype=type_.to_pandas_dtype())
    return pa.Array.from_buffers(type_, len(values), [None, pa.py_buffer(values)])


def primitive_view(col: pa.Array, dtype: np.dtype | type) -> np.ndarray:
    """A zero-copy numpy view of a primitive Arrow array without nulls. (`Array.to_numpy` would do the
    same, but it imports pandas, half a second of every stage's start-up.)"""
    dtype = np.dtype(dtype)
    return np.frombuffer(col.buffers()[1], dtype=dtype, count=len(col), offset=col.offset * dtype.itemsize)


def fixed_binary_view(col: pa.Array, shape: tuple[int, ...]) -> np.ndarray:
    """A zero-copy uint8 view (N, *shape) of a fixed_size_binary column."""
    width = col.type.byte_width
    data = col.buffers()[1]
    flat = np.frombuffer(data, dtype=np.uint8, count=len(col) * width, offset=col.offset * width)
    return flat.reshape((len(col), *shape))


def open_frames(path: str | os.PathLike[str]) -> FrameTable:
    """Open a frames table through a memory map; images and pose rows are zero-copy views."""
    path = Path(path)
    batch, meta = open_ipc(path, "frames")
    missing = [k for k in _META_KEYS if k not in meta]
    if missing:
        raise DataError(f"{path}: metadata lacks {', '.join(missing)} (not a wganvo frames table?)")
    w, h = meta_ints(meta, "image_size", 2, path)
    image = _column(batch, "image", path)
    if not pa.types.is_fixed_size_binary(image.type) or image.type.byte_width != w * h:
        raise DataError(f"{path}: column 'image' is {image.type}, expected fixed_size_binary[{w * h}]")
    frame = _column(batch, "frame", path)
    if frame.type != pa.int32():
        raise DataError(f"{path}: column 'frame' is {frame.type}, expected int32")
    frames = primitive_view(frame, np.int32)
    images = fixed_binary_view(image, (h, w))
    pose_col = _column(batch, "T_w_c", path, required=False)
    pose_rows = poses = None
    if pose_col is not None:
        if pose_col.type != pa.list_(pa.float64(), 12):
            raise DataError(f"{path}: column 'T_w_c' is {pose_col.type}, expected fixed_size_list<double>[12]")
        pose_rows = primitive_view(pose_col.flatten(), np.float64).reshape(len(pose_col), 12)
        check_finite(pose_rows, f"{path}: column 'T_w_c'", "frame")
        poses = from_kitti_rows(pose_rows)
    try:
        K = np.asarray(meta["K"], dtype=np.float64)
    except (TypeError, ValueError):
        raise DataError(f"{path}: metadata K is {meta['K']!r:.60}, expected 3x3 numbers") from None
    if K.shape != (3, 3):
        raise DataError(f"{path}: metadata K has shape {K.shape}, expected 3x3")
    check_finite(K, f"{path}: metadata K", "row")
    verify_checksum(meta, path, frames, images, None if pose_rows is None else pose_rows.reshape(-1))
    native_w, native_h = meta_ints(meta, "native_size", 2, path)
    x0, y0, x1, y1 = meta_ints(meta, "crop_box", 4, path)
    return FrameTable(
        path=path,
        sequence=str(meta["sequence"]),
        mirrored=bool(meta["mirrored"]),
        images=images,
        pose_rows=pose_rows,
        poses=poses,
        K=K,
        frames=frames,
        native_size=(native_w, native_h),
        crop_box=(x0, y0, x1, y1),
        metadata=meta,
    )
