"""Benchmark: `triangulate` throughput (stereo frames/s) on this machine.

Builds a KITTI-layout sequence of N stereo frames (default 48) in a temporary folder: the real
stereo pair of KITTI 06 frame 12 from ../shared/kitti cycled, or, without that folder, a textured
plane seen by a KITTI-like rig. Then runs `triangulate_sequence` (decode both images, SIFT in the
crop's search regions, ratio test, rectified checks, triangulation, cap, write both tables) with
one thread per core, and prints stereo frames/s, points per frame and the load average.
Run: python bench/bench_triangulate.py [frames, default 48] [--features N]
"""

from __future__ import annotations

import argparse
import os
import shutil
import sys
import tempfile
import time
from pathlib import Path

import cv2
import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from wganvo.config import PreprocessConfig, TriangulateConfig  # noqa: E402
from wganvo.cores import available_cores  # noqa: E402
from wganvo.data.kitti import read_calib, sequence_dir, write_calib  # noqa: E402
from wganvo.data.preprocess import preprocess_sequence  # noqa: E402
from wganvo.data.triangulate import triangulate_sequence  # noqa: E402

SHARED = Path(__file__).resolve().parents[2] / "shared" / "kitti" / "sequences" / "06"


def source_pair() -> tuple[np.ndarray, np.ndarray, dict[str, np.ndarray], str]:
    if (SHARED / "image_1" / "000012.png").is_file():
        left = cv2.imread(str(SHARED / "image_0/000012.png"), cv2.IMREAD_GRAYSCALE)
        right = cv2.imread(str(SHARED / "image_1/000012.png"), cv2.IMREAD_GRAYSCALE)
        calib = read_calib(SHARED / "calib.txt")
        return left, right, {"P0": calib["P0"], "P1": calib["P1"]}, "the real KITTI 06 stereo pair 12"
    rng = np.random.default_rng(0)
    img = cv2.GaussianBlur(rng.normal(size=(376, 1241)).astype(np.float32), (0, 0), 2.0)
    left = cv2.normalize(img, None, 0, 255, cv2.NORM_MINMAX).astype(np.uint8)
    f, b, z = 718.856, 0.5371, 10.0
    right = cv2.warpAffine(left, np.float64([[1, 0, f * b / z], [0, 1, 0]]), (1241, 376),
                           flags=cv2.INTER_LINEAR | cv2.WARP_INVERSE_MAP, borderMode=cv2.BORDER_REFLECT)  # fmt: skip
    K = np.array([[f, 0, 620.0], [0, f, 187.5], [0, 0, 1]])
    P0, P1 = np.hstack([K, np.zeros((3, 1))]), np.hstack([K, [[-f * b], [0], [0]]])
    return left, right, {"P0": P0, "P1": P1}, "a textured plane at 10 m"


def build(root: Path, n: int) -> str:
    left, right, calib, what = source_pair()
    folder = sequence_dir(root, "06")
    for cam, img in (("image_0", left), ("image_1", right)):
        (folder / cam).mkdir(parents=True)
        data = cv2.imencode(".png", img)[1].tobytes()
        for k in range(n):
            (folder / cam / f"{k:06d}.png").write_bytes(data)
    write_calib(folder / "calib.txt", calib)
    return f"{n} stereo frames {left.shape[1]}x{left.shape[0]}, {what}"


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("frames", nargs="?", type=int, default=48)
    ap.add_argument("--features", type=int, default=TriangulateConfig().features)
    args = ap.parse_args()
    tmp = Path(tempfile.mkdtemp(prefix="bench_triangulate."))
    try:
        print(build(tmp / "raw", args.frames))
        preprocess_sequence(tmp / "raw", "06", tmp / "06.arrow", PreprocessConfig())
        cfg = TriangulateConfig(features=args.features)
        t, c = time.perf_counter(), time.process_time()
        points, _ = triangulate_sequence(tmp / "raw", "06", tmp / "06.arrow", tmp / "p.arrow", tmp / "pm.arrow", cfg)
        fps = len(points) / (time.perf_counter() - t)
        cpu = (time.process_time() - c) / len(points)
        cores = available_cores()
        print(f"triangulate: {fps:.1f} stereo frames/s with {cores} threads, SIFT features {cfg.features}, "
              f"{np.median(points.counts):.0f} points per frame (cap {cfg.max_points}); {cpu * 1e3:.0f} CPU ms a "
              f"frame, i.e. {cores / cpu:.1f} frames/s on {cores} idle cores; "
              f"load average {os.getloadavg()[0]:.2f}")  # fmt: skip
    finally:
        shutil.rmtree(tmp, ignore_errors=True)


if __name__ == "__main__":
    main()
