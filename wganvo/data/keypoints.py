"""The features table: every frame's SIFT keypoints and descriptors of one camera, detected once.

`data/features/XX/image_0.arrow` (and `image_1.arrow`), written by the features stage and read by
triangulation and the classical baselines, hold one row per frame:

    frame        int32                                      frame index (0..N-1; the right camera may have fewer)
    points       list<fixed_size_list<float32>[2]>          keypoint pixel positions (x, y), whole image
    descriptors  list<fixed_size_binary[128]>               SIFT descriptors, uint8 (lossless: see below)
    seconds      float64                                    the detection's time (the baselines' per-frame cost)

and schema metadata (UTF-8 JSON values): `format`, `sequence`, `camera`, `image_size` [w, h], the
detector settings (`features`, `precise_upscale`), `window` (null: the whole image; or [[x0, x1], [y0,
y1]], the part of the image SIFT ran on) and `checksum` (frames, offsets, points and descriptors).
OpenCV's SIFT descriptors are float32 holding integers 0..255; `write_features` refuses any other
value, so the uint8 column loses nothing. `open_features` maps the file (zero-copy).

Two kinds of table, one rule for which a sequence gets (`sequence_windows`, the features stage):
- whole frames, for a sequence something evaluates (a fold: the classical baselines run on whole
  frames of both cameras, and read these bit for bit as when they detected SIFT themselves);
- the triangulation windows (data/windows.py) for every other sequence: the crop box of its frames
  table in the left image, that box widened toward smaller x by the largest disparity the depth range
  allows in the right one, plus SIFT's margin: 534 and 678 of a KITTI frame's 1241 columns.
Triangulation reads a whole-frame table as before the windows, a windowed one with the right
keypoints of its region only (data/triangulate.py); the two differ there and where a window's
detection does: the keypoint cap holds per window, so where it binds on a whole frame a window keeps
more keypoints in the crop. Triangulated points a frame before the max_points cap (median), whole
frames -> windows, bench/bench_features.py on rendered frames: 354 -> 402 on 00 (40 frames), 156 ->
152 on 01 (the motorway: the fewest a frame, capped, 103 -> 97), 332 -> 349 on 03 (the fewest a
frame, capped at 256: 145 -> 238); 94.5-95.5 % of the whole frames' points found from the windows
(within 1 mm).
Why not windows for every sequence and whole frames beside them for the folds (one kind of detection
for every triangulated sequence)? Measured (bench/bench_features.py, rendered sequences, three runs
on a loaded machine), a windowed image costs 42-60 % of a whole one's CPU, so on the default run (11
sequences, 2 folds) that choice cuts the features CPU by 27-33 %, this one by 37-42 %; with every
sequence a fold (the paper's leave-one-out) that choice costs 1.5x today's, this one the same. The
price: every features stage reads `folds`, so changing the folds re-detects (and re-triangulates)
every sequence and reruns the old folds' baselines (their tables' detection times change); trained
models and their evaluations stay (the points come out the same).
"""

from __future__ import annotations

import json
import os
import time
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import cv2
import numpy as np
import pyarrow as pa

from wganvo.config import FeaturesConfig, validate
from wganvo.data.features import DESCRIPTOR_SIZE, DetectOptions, Features, detect
from wganvo.data.frames import content_digest, open_frames, open_ipc, primitive_array, primitive_view, verify_checksum
from wganvo.data.images import map_ordered, read_grey
from wganvo.data.kitti import read_sequence
from wganvo.data.windows import Window, stereo_windows
from wganvo.errors import DataError
from wganvo.fsutil import atomic_path, atomic_paths, check_output
from wganvo.progress import ProgressFn
from wganvo.runtime import resolve_workers

CAMERAS = ("image_0", "image_1")

FORMAT = "wganvo.features/2"  # /2: the `window` metadata
POINTS_TYPE = pa.list_(pa.list_(pa.float32(), 2))
DESCRIPTORS_TYPE = pa.list_(pa.binary(DESCRIPTOR_SIZE))


@dataclass(frozen=True)
class FeatureTable:
    """One opened features table; the arrays are read-only views of the memory map."""

    path: Path
    sequence: str
    camera: str
    frames: np.ndarray  # (N,) int32
    offsets: np.ndarray  # (N + 1,) int32
    points: np.ndarray  # (T, 2) float32
    descriptors: np.ndarray  # (T, 128) uint8
    seconds: np.ndarray  # (N,) float64
    metadata: Mapping[str, Any]

    @property
    def detect_options(self) -> DetectOptions:
        meta = self.metadata
        return DetectOptions(features=int(meta["features"]), precise_upscale=bool(meta["precise_upscale"]))

    @property
    def window(self) -> Window | None:
        """The part of the image SIFT ran on, ((x0, x1), (y0, y1)); None: the whole image."""
        w = self.metadata["window"]
        return None if w is None else ((int(w[0][0]), int(w[0][1])), (int(w[1][0]), int(w[1][1])))

    @property
    def image_size(self) -> tuple[int, int]:
        w, h = self.metadata["image_size"]
        return int(w), int(h)

    def features(self, k: int) -> Features:
        """Row k's keypoints, descriptors as float32 (a copy: what the matcher computes with)."""
        a, b = self.offsets[k], self.offsets[k + 1]
        return Features(self.points[a:b], self.descriptors[a:b].astype(np.float32))

    def __len__(self) -> int:
        return int(self.frames.shape[0])


def write_features(path: str | os.PathLike[str], **table: Any) -> None:
    """Write a features table atomically (arguments as `features_batch`)."""
    batch = features_batch(**table)
    with atomic_path(path) as tmp:
        _write_batch(tmp, batch)


def _write_batch(path: Path, batch: pa.RecordBatch) -> None:
    with pa.OSFile(str(path), "wb") as sink, pa.ipc.new_file(sink, batch.schema) as writer:
        writer.write_batch(batch)


def features_batch(
    *,
    sequence: str,
    camera: str,
    features: Sequence[Features],
    seconds: Sequence[float] | np.ndarray,
    image_size: tuple[int, int],
    opts: DetectOptions,
    window: Window | None = None,
) -> pa.RecordBatch:
    """A features table as one record batch: `features[k]` are frame k's, detected in `window` (None: the
    whole image)."""
    n = len(features)
    if len(seconds) != n:
        raise ValueError(f"write_features: {len(seconds)} times for {n} frames")
    counts = np.array([len(f) for f in features], dtype=np.int64)
    offsets = np.zeros(n + 1, dtype=np.int32)
    np.cumsum(counts, out=offsets[1:])
    points = np.concatenate([f.points for f in features]) if n else np.zeros((0, 2), np.float32)
    points = np.ascontiguousarray(points, dtype=np.float32).reshape(-1, 2)
    raw = np.concatenate([f.descriptors for f in features]) if n else np.zeros((0, DESCRIPTOR_SIZE), np.float32)
    descriptors = raw.astype(np.uint8)
    if not np.array_equal(descriptors, raw):  # OpenCV's SIFT rounds to 0..255: anything else would be lost
        raise ValueError("write_features: descriptors are not integers in 0..255 (not OpenCV SIFT?)")
    descriptors = np.ascontiguousarray(descriptors)
    frames = np.arange(n, dtype=np.int32)
    meta = {
        "format": FORMAT,
        "sequence": str(sequence),
        "camera": str(camera),
        "image_size": [int(image_size[0]), int(image_size[1])],
        "features": int(opts.features),
        "precise_upscale": bool(opts.precise_upscale),
        "window": None if window is None else [[int(v) for v in window[0]], [int(v) for v in window[1]]],
        "checksum": content_digest(frames, offsets, points, descriptors),
    }
    offsets_arr = primitive_array(offsets, pa.int32())
    points_col = pa.ListArray.from_arrays(
        offsets_arr, pa.FixedSizeListArray.from_arrays(primitive_array(points.reshape(-1), pa.float32()), 2)
    )
    binary = pa.Array.from_buffers(pa.binary(DESCRIPTOR_SIZE), len(descriptors), [None, pa.py_buffer(descriptors)])
    desc_col = pa.ListArray.from_arrays(offsets_arr, binary)
    columns = [
        primitive_array(frames, pa.int32()),
        points_col,
        desc_col,
        primitive_array(np.asarray(seconds, np.float64), pa.float64()),
    ]
    batch = pa.record_batch(columns, names=["frame", "points", "descriptors", "seconds"])
    return batch.replace_schema_metadata({k: json.dumps(v) for k, v in meta.items()})


def open_features(path: str | os.PathLike[str], sequence: str | None = None, camera: str | None = None) -> FeatureTable:
    """Open a features table (zero-copy); with `sequence` / `camera`, a DataError unless it holds those."""
    path = Path(path)
    batch, meta = open_ipc(path, "features")
    keys = ("format", "sequence", "camera", "image_size", "features", "precise_upscale", "window")
    missing = [k for k in keys if k not in meta]
    if meta.get("format") == "wganvo.features/1":
        raise DataError(f"{path}: a features table of an older format (no window): run features again")
    if missing or meta["format"] != FORMAT:
        raise DataError(f"{path}: not a wganvo features table (metadata lacks {', '.join(missing) or 'its format'})")
    window = meta["window"]
    if window is not None and not (
        isinstance(window, list)
        and len(window) == 2
        and all(isinstance(s, list) and len(s) == 2 and all(type(v) is int for v in s) for s in window)
    ):
        raise DataError(f"{path}: metadata window is {window!r}, expected null or [[x0, x1], [y0, y1]]")
    expected = [
        ("frame", pa.int32()),
        ("points", POINTS_TYPE),
        ("descriptors", DESCRIPTORS_TYPE),
        ("seconds", pa.float64()),
    ]
    got = [(f.name, f.type) for f in batch.schema]
    if got != expected:
        raise DataError(f"{path}: expected columns {expected}, got {got}")
    if any(col.null_count for col in batch.columns):
        raise DataError(f"{path}: a column holds nulls (not written by wganvo)")
    frame, pts, desc, secs = batch.columns
    offsets = primitive_view(pts.offsets, np.int32)
    if len(offsets) != len(pts) + 1 or (len(offsets) and offsets[0] != 0):
        raise DataError(f"{path}: points column is sliced; not written by wganvo")
    if not np.array_equal(primitive_view(desc.offsets, np.int32), offsets):
        raise DataError(f"{path}: points and descriptors disagree on the keypoints per frame")
    points = primitive_view(pts.values.values, np.float32).reshape(-1, 2)
    total = int(offsets[-1]) if len(offsets) else 0
    descriptors = np.frombuffer(desc.values.buffers()[1], np.uint8, count=total * DESCRIPTOR_SIZE)
    descriptors = descriptors.reshape(-1, DESCRIPTOR_SIZE)
    frames = primitive_view(frame, np.int32)
    verify_checksum(meta, path, frames, offsets, points, descriptors)
    table = FeatureTable(
        path,
        str(meta["sequence"]),
        str(meta["camera"]),
        frames,
        offsets,
        points,
        descriptors,
        primitive_view(secs, np.float64),
        meta,
    )
    for key, want, have in (("sequence", sequence, table.sequence), ("camera", camera, table.camera)):
        if want is not None and want != have:
            raise DataError(f"{path}: holds {key} {have}, expected {want}")
    return table


def features_path(folder: str | os.PathLike[str], camera: str) -> Path:
    """The table of one camera in a sequence's features folder (data/features/XX/image_0.arrow)."""
    return Path(folder) / f"{camera}.arrow"


def detect_sequence(
    raw: str | os.PathLike[str],
    sequence: str,
    out: str | os.PathLike[str],
    cfg: FeaturesConfig,
    progress: ProgressFn | None = None,
    windows: Mapping[str, Window] | None = None,
) -> dict[str, FeatureTable]:
    """SIFT on every left frame and every right frame of a raw sequence (the right camera may hold
    fewer: frames 0..M-1); one table per camera under `out`, of whole frames or, with `windows`
    (camera -> window, `sequence_windows`), of those windows. Frames run on a thread pool with
    OpenCV's own pool at one thread, as in triangulation. Progress: one unit per image."""
    validate(cfg, "features")
    check_output(out, folder=True)
    seq = read_sequence(raw, sequence, cameras=CAMERAS)
    if windows is not None and set(windows) != set(CAMERAS):
        raise ValueError(f"detect_sequence: windows for {sorted(windows)}, expected {list(CAMERAS)}")
    opts = DetectOptions(features=cfg.features, precise_upscale=cfg.precise_upscale)
    counts = {"image_0": len(seq), "image_1": seq.stereo_frames}
    workers = max(1, resolve_workers(cfg.workers))
    threads = cv2.getNumThreads()
    if workers > 1:
        cv2.setNumThreads(1)
    try:
        tables: dict[str, tuple[list, np.ndarray, tuple[int, int]]] = {}
        for camera in CAMERAS:
            paths = seq.images[camera][: counts[camera]]
            found: list[Features | None] = [None] * len(paths)
            sizes: list[tuple[int, int] | None] = [None] * len(paths)
            seconds = np.zeros(len(paths))
            window = None if windows is None else windows[camera]

            def one(k: int, paths=paths, found=found, sizes=sizes, seconds=seconds, window=window) -> None:
                image = read_grey(paths[k])
                sizes[k] = (image.shape[1], image.shape[0])
                t0 = time.perf_counter()
                found[k] = detect(image, opts, window)
                seconds[k] = time.perf_counter() - t0

            map_ordered(one, len(paths), workers, progress)
            read = [size for size in sizes if size is not None]
            assert len(read) == len(sizes)  # `one` ran for every frame
            for k, size in enumerate(read):
                if size != read[0]:
                    raise DataError(f"{paths[k]}: image is {size[0]}x{size[1]}, frame 0 is {read[0][0]}x{read[0][1]}")
            tables[camera] = (found, seconds, read[0] if read else (0, 0))
    finally:
        cv2.setNumThreads(threads)
    batches = [
        features_batch(
            sequence=sequence,
            camera=camera,
            features=found,
            seconds=seconds,
            image_size=size,
            opts=opts,
            window=None if windows is None else windows[camera],
        )
        for camera, (found, seconds, size) in tables.items()
    ]
    Path(out).mkdir(parents=True, exist_ok=True)
    with atomic_paths([features_path(out, camera) for camera in CAMERAS]) as tmps:  # both or neither
        for tmp, batch in zip(tmps, batches, strict=True):
            _write_batch(tmp, batch)
    return {camera: open_features(features_path(out, camera), sequence, camera) for camera in CAMERAS}


def sequence_windows(
    raw: str | os.PathLike[str], sequence: str, frames_path: str | os.PathLike[str], min_depth: float, max_dy: float
) -> dict[str, Window]:
    """The triangulation windows (data/windows.py) of a raw sequence's cameras: the crop box of its
    frames table (`frames_path`), f b from its calib.txt, triangulation's `min_depth` and `max_dy`.
    A sequence without right frames needs no right window: it gets the left one (no rows to fill)."""
    seq = read_sequence(raw, sequence, cameras=CAMERAS)
    table = open_frames(frames_path)
    if table.sequence != sequence or table.mirrored:
        raise DataError(f"{frames_path}: holds sequence {table.name}, expected {sequence}")
    fb = seq.calib().stereo_scale("P0", "P1") if seq.stereo_frames else 0.0
    left, right = stereo_windows(table.crop_box, table.native_size, fb, min_depth, max_dy)
    return {"image_0": left, "image_1": right}
