"""Benchmark: `preprocess` throughput (frames/s), PNG decoding included, on this machine.

Builds a KITTI-layout sequence of N frames (default 600) in a temporary folder: the real KITTI grey
frames of ../shared/kitti cycled (1241x376 and 1226x370 PNGs of the real compressibility), or,
without that folder, 1241x376 textured frames. Then runs `preprocess_sequence` (list, check, decode,
crop, resize, write the Arrow table) three times with one thread per core and once with one thread,
and prints frames/s with the load average (the machine may be shared).
Run: python bench/bench_preprocess.py [frames, default 600] [--raw DIR --sequence XX]
"""

from __future__ import annotations

import argparse
import os
import shutil
import statistics
import tempfile
import time
from pathlib import Path

import cv2
import numpy as np

from wganvo.config import PreprocessConfig
from wganvo.data.images import read_grey
from wganvo.data.kitti import poses_path, sequence_dir, write_calib, write_poses
from wganvo.data.preprocess import preprocess_sequence
from wganvo.runtime import available_cores

SHARED = Path(__file__).resolve().parents[2] / "shared" / "kitti"


def source_frames() -> tuple[list[np.ndarray], str]:
    files = sorted(SHARED.glob("sequences/00/image_0/*.png"))
    if files:
        return [read_grey(f) for f in files], f"real KITTI 00 frames ({len(files)} cycled)"
    rng = np.random.default_rng(0)
    base = cv2.resize(rng.integers(0, 256, (94, 310), dtype=np.uint8), (1241, 376), interpolation=cv2.INTER_CUBIC)
    return [cv2.add(base, rng.integers(0, 24, base.shape, dtype=np.uint8)) for _ in range(5)], "textured frames"


def build(root: Path, n: int) -> str:
    images, what = source_frames()
    folder = sequence_dir(root, "00") / "image_0"
    folder.mkdir(parents=True)
    encoded = [cv2.imencode(".png", img)[1].tobytes() for img in images]
    for k in range(n):
        (folder / f"{k:06d}.png").write_bytes(encoded[k % len(encoded)])
    h, w = images[0].shape
    K = np.array([[718.856, 0, w / 2], [0, 718.856, h / 2], [0, 0, 1]])
    write_calib(folder.parent / "calib.txt", {"P0": np.hstack([K, np.zeros((3, 1))])})
    write_poses(poses_path(root, "00"), np.repeat(np.eye(4)[None], n, axis=0))
    size = sum(len(e) for e in encoded) / len(encoded) / 1e3
    return f"{n} frames {w}x{h}, {size:.0f} kB PNG each, {what}"


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("frames", nargs="?", type=int, default=600)
    ap.add_argument("--raw", type=Path)
    ap.add_argument("--sequence", default="00")
    args = ap.parse_args()
    tmp = Path(tempfile.mkdtemp(prefix="bench_preprocess."))
    try:
        raw, seq = args.raw, args.sequence
        if raw is None:
            raw, seq = tmp / "raw", "00"
            print(build(raw, args.frames))
        out = tmp / "00.arrow"
        runs, cpu = [], []
        for workers in (0, 0, 0, 1):
            t, c = time.perf_counter(), time.process_time()
            table = preprocess_sequence(raw, seq, out, PreprocessConfig(workers=workers))
            runs.append((workers, len(table) / (time.perf_counter() - t)))
            cpu.append((time.process_time() - c) / len(table))
        parallel = [fps for w, fps in runs if w == 0]
        cores = available_cores()
        print(
            f"preprocess: {statistics.median(parallel):.0f} frames/s with {cores} threads "
            f"(runs {', '.join(f'{f:.0f}' for f in parallel)}), {runs[-1][1]:.0f} frames/s with 1 thread; "
            f"{statistics.median(cpu) * 1e3:.2f} CPU ms a frame, i.e. {cores / statistics.median(cpu):.0f} "
            f"frames/s on {cores} idle cores; load average {os.getloadavg()[0]:.2f}"
        )
    finally:
        shutil.rmtree(tmp, ignore_errors=True)


if __name__ == "__main__":
    main()
