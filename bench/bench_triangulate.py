"""Benchmark: `triangulate` throughput (stereo frames/s), this code against an older commit, same run.

Frames: the real KITTI 00 stereo frames 0-99 of ../shared/kitti (linked through the local source,
`data.max_frames` = N), or, without that folder, N copies of a textured plane seen by a KITTI-like
rig. The frames table comes from `preprocess`; then each code version runs `triangulate_sequence`
(decode both images, SIFT, stereo matching, triangulation, cap, write both tables; where the code
has a features stage, its SIFT on both whole images first, then triangulate on the stored
keypoints) in a fresh process with the same params and thread count. The older version is the
commit `--before` (default: the last one before the speed-up), exported with `git archive` into a
temporary folder. Printed per version: stereo frames/s (wall), CPU ms a frame (all threads), the
rate that CPU time allows on idle cores, points per frame; and the CPU, the thread count and the
load average, since the machine may be shared (compare CPU times when it is).

Run: python bench/bench_triangulate.py [frames, default 100] [--threads N] [--before REV | --before none]
"""

from __future__ import annotations

import argparse
import json
import os
import shutil
import subprocess
import sys
import tempfile
from pathlib import Path

import cv2
import numpy as np

from wganvo.config import PreprocessConfig
from wganvo.data.kitti import sequence_dir, write_calib, write_poses, write_times
from wganvo.data.local import link_local
from wganvo.data.preprocess import preprocess_sequence
from wganvo.runtime import available_cores, cpu_name

ROOT = Path(__file__).resolve().parents[1]
SHARED = ROOT.parent / "shared" / "kitti"
BEFORE = "81ef6f8"  # the last commit before the triangulation speed-up

# Runs in a fresh interpreter with the code under test first on sys.path.
# Code with a features stage (data/keypoints.py) runs it first: SIFT there, matching in triangulate.
RUNNER = """
import json, sys, time
sys.path.insert(0, sys.argv[1])
from wganvo.config import TriangulateConfig
from wganvo.data.triangulate import triangulate_sequence
raw, frames, out, workers = sys.argv[2], sys.argv[3], sys.argv[4], int(sys.argv[5])
t, c = time.perf_counter(), time.process_time()
try:
    from wganvo.config import FeaturesConfig
    from wganvo.data.keypoints import detect_sequence
except ImportError:
    args, feats = (), {}
else:
    detect_sequence(raw, "00", out + "/features", FeaturesConfig(workers=workers))
    args = (out + "/features",)
    feats = {"features_wall": time.perf_counter() - t, "features_cpu": time.process_time() - c}
cfg = TriangulateConfig(workers=workers)
points, _ = triangulate_sequence(raw, "00", frames, *args, out + "/p.arrow", out + "/pm.arrow", cfg)
print(json.dumps({"wall": time.perf_counter() - t, "cpu": time.process_time() - c,
                  "counts": points.counts.tolist(), **feats}))
"""


def build_frames(raw: Path, n: int) -> str:
    """A KITTI-layout sequence 00 of n stereo frames under `raw`; returns what it holds."""
    if (SHARED / "sequences/00/image_1").is_dir():
        link_local(SHARED, raw, ["00"], ["image_0", "image_1"], ["00"], max_frames=n)
        return f"the real KITTI 00 stereo frames 0-{n - 1} (../shared/kitti), 1241x376"
    rng = np.random.default_rng(0)
    img = cv2.GaussianBlur(rng.normal(size=(376, 1241)).astype(np.float32), (0, 0), 2.0)
    left = cv2.normalize(img, None, 0, 255, cv2.NORM_MINMAX).astype(np.uint8)
    f, b, z = 718.856, 0.5371, 10.0
    right = cv2.warpAffine(
        left,
        np.float64([[1, 0, f * b / z], [0, 1, 0]]),
        (1241, 376),
        flags=cv2.INTER_LINEAR | cv2.WARP_INVERSE_MAP,
        borderMode=cv2.BORDER_REFLECT,
    )
    K = np.array([[f, 0, 620.0], [0, f, 187.5], [0, 0, 1]])
    folder = sequence_dir(raw, "00")
    for cam, image in (("image_0", left), ("image_1", right)):
        (folder / cam).mkdir(parents=True)
        data = cv2.imencode(".png", image)[1].tobytes()
        for k in range(n):
            (folder / cam / f"{k:06d}.png").write_bytes(data)
    P0, P1 = np.hstack([K, np.zeros((3, 1))]), np.hstack([K, [[-f * b], [0], [0]]])
    write_calib(folder / "calib.txt", {"P0": P0, "P1": P1})
    write_times(folder / "times.txt", np.arange(n) * 0.1)
    write_poses(raw / "poses/00.txt", np.broadcast_to(np.eye(4), (n, 4, 4)))
    return f"{n} copies of a textured plane at 10 m (no ../shared/kitti), 1241x376"


def export(rev: str, dest: Path) -> Path | None:
    """The `wganvo` package of commit `rev` under `dest`, or None where git cannot give it."""
    try:
        archive = subprocess.run(["git", "archive", rev, "wganvo"], cwd=ROOT, capture_output=True, check=True)
    except (OSError, subprocess.CalledProcessError) as e:
        print(f"(no older version measured: git archive {rev} failed: {getattr(e, 'stderr', b'').decode().strip()})")
        return None
    dest.mkdir(parents=True)
    subprocess.run(["tar", "-x", "-C", str(dest)], input=archive.stdout, check=True)
    return dest


def measure(code: Path, raw: Path, frames: Path, out: Path, threads: int) -> dict:
    out.mkdir(parents=True, exist_ok=True)
    proc = subprocess.run(
        [sys.executable, "-c", RUNNER, str(code), str(raw), str(frames), str(out), str(threads)],
        capture_output=True,
        text=True,
        cwd=out,
    )
    if proc.returncode != 0:
        raise SystemExit(f"{code}: triangulate failed:\n{proc.stderr}")
    return json.loads(proc.stdout.strip().splitlines()[-1])


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("frames", nargs="?", type=int, default=100)
    ap.add_argument("--threads", type=int, default=available_cores())
    ap.add_argument("--before", default=BEFORE, help="git revision of the older code ('none': skip it)")
    args = ap.parse_args()
    tmp = Path(tempfile.mkdtemp(prefix="bench_triangulate."))
    try:
        what = build_frames(tmp / "raw", args.frames)
        preprocess_sequence(tmp / "raw", "00", tmp / "00.arrow", PreprocessConfig())
        print(f"{what}; {cpu_name()}, {available_cores()} cores available, {args.threads} threads")
        versions = [("this tree", ROOT)]
        if args.before != "none" and (old := export(args.before, tmp / "before")) is not None:
            versions.insert(0, (f"before ({args.before})", old))
        rates = {}
        for name, code in versions:
            load = os.getloadavg()[0]
            r = measure(code, tmp / "raw", tmp / "00.arrow", tmp / name.split()[0], args.threads)
            n = len(r["counts"])
            rates[name] = n / r["wall"], r["cpu"] / n
            print(
                f"{name:>18}: {n / r['wall']:5.1f} stereo frames/s wall, {r['cpu'] / n * 1e3:4.0f} CPU ms a frame "
                f"({args.threads / (r['cpu'] / n):5.1f} frames/s on {args.threads} idle cores), "
                f"points per frame median {np.median(r['counts']):.0f} (min {min(r['counts'])}); "
                f"load average {load:.2f} before"
            )
            if "features_wall" in r:
                print(
                    f"{'':>18}  of which the features stage (SIFT on every left and right image): "
                    f"{r['features_wall'] / r['wall']:.0%} of the wall time, "
                    f"{r['features_cpu'] / n * 1e3:4.0f} CPU ms a frame; "
                    f"triangulate alone {n / (r['wall'] - r['features_wall']):5.1f} frames/s"
                )
        if len(rates) == 2:
            (w0, c0), (w1, c1) = rates.values()
            print(f"speed-up: {w1 / w0:.2f}x wall, {c0 / c1:.2f}x CPU time")
    finally:
        shutil.rmtree(tmp, ignore_errors=True)


if __name__ == "__main__":
    main()
