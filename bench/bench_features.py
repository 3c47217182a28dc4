"""Benchmark: the features stage's SIFT on whole frames against triangulation's windows, side by side.

Renders sequences of the default synthetic world (`--sequences`, `--frames` stereo frames each; or
`--real`: the real KITTI 00 stereo frames of ../shared/kitti), preprocesses them (the crop box), then
per sequence runs `detect_sequence` twice in this process with the same thread count: on whole
frames (what a fold gets: the baselines read it) and in the triangulation windows (data/windows.py:
what every other sequence gets). Printed per sequence: CPU ms an image (process time, all threads,
PNG decoding included) and the detection's own ms an image per camera; keypoints an image; then
triangulation (the default params) from either table: points per frame and how many of the windowed
table's points the whole-frame table gives too, bit for bit. Last, the features CPU of the default
run (11 sequences, 2 folds) as measured here per stereo frame: today (whole frames everywhere),
windows everywhere plus whole frames for the folds, and whole frames for the folds with windows
elsewhere (the choice, data/keypoints.py). The CPU, the thread count and the load average are printed:
the machine may be shared, so compare CPU times, not wall times.

    python bench/bench_features.py [--sequences 00,01,03] [--frames 40] [--threads 2] [--real]
"""

from __future__ import annotations

import argparse
import dataclasses
import os
import shutil
import tempfile
import time
from pathlib import Path

import numpy as np

from wganvo.config import FeaturesConfig, PreprocessConfig, SyntheticConfig, TriangulateConfig
from wganvo.data.keypoints import detect_sequence, sequence_windows
from wganvo.data.local import link_local
from wganvo.data.points import open_points
from wganvo.data.preprocess import preprocess_sequence
from wganvo.data.synthetic import render_dataset
from wganvo.data.triangulate import triangulate_sequence
from wganvo.runtime import available_cores, cpu_name

ROOT = Path(__file__).resolve().parents[1]
SHARED = ROOT.parent / "shared" / "kitti"
DEFAULT_RUN = (11, 2)  # sequences, folds of the default params.yaml


def detect(raw: Path, seq: str, out: Path, cfg: FeaturesConfig, windows) -> dict:
    c0, t0 = time.process_time(), time.perf_counter()
    tables = detect_sequence(raw, seq, out, cfg, windows=windows)
    cpu, wall = time.process_time() - c0, time.perf_counter() - t0
    images = sum(len(t) for t in tables.values())
    return {
        "cpu_ms": cpu / images * 1e3,
        "wall": wall,
        "images": images,
        "stereo": len(tables["image_1"]),
        "detect_ms": {c: float(np.mean(t.seconds)) * 1e3 for c, t in tables.items() if len(t)},
        "keypoints": {c: float(np.diff(t.offsets).mean()) for c, t in tables.items() if len(t)},
    }


def triangulate(raw: Path, seq: str, frames: Path, features: Path, out: Path, cfg: TriangulateConfig):
    triangulate_sequence(raw, seq, frames, features, out / "p.arrow", out / "pm.arrow", cfg)
    table = open_points(out / "p.arrow")
    return [np.asarray(table.points(k)) for k in range(len(table))]


def same_points(a: np.ndarray, b: np.ndarray, tol: float = 1e-3) -> int:
    """How many of the points a (n, 3) have one of b within tol metres (keypoints of a window sit a
    float32 rounding away from the whole image's: the window's offset is added after detection)."""
    if len(a) == 0 or len(b) == 0:
        return 0
    d = np.abs(a[:, None, :] - b[None, :, :]).max(axis=2)
    return int((d.min(axis=1) < tol).sum())


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--sequences", default="00,01,03")
    ap.add_argument("--frames", type=int, default=40)
    ap.add_argument("--threads", type=int, default=2)
    ap.add_argument("--real", action="store_true", help="the real KITTI 00 stereo frames 0-99 of ../shared/kitti")
    args = ap.parse_args()
    tmp = Path(tempfile.mkdtemp(prefix="bench_features."))
    try:
        raw = tmp / "raw"
        if args.real:
            seqs = ["00"]
            link_local(SHARED, raw, seqs, ["image_0", "image_1"], seqs, max_frames=min(args.frames, 100))
            what = f"real KITTI 00, stereo frames 0-{min(args.frames, 100) - 1}"
        else:
            seqs = args.sequences.split(",")
            raw.mkdir()
            world = dataclasses.replace(SyntheticConfig(), frames=args.frames)
            render_dataset(raw, seqs, ["image_0", "image_1"], world)
            what = f"synthetic sequences {', '.join(seqs)} (default world), {args.frames} stereo frames each"
        print(f"{what}, 1241x376; {cpu_name()}, {available_cores()} cores available, {args.threads} threads")
        print("(a shared machine: compare CPU times; load average before each run in brackets)")
        cfg = FeaturesConfig(workers=args.threads)
        tri = TriangulateConfig()
        per_frame = {"whole": [], "windows": []}
        for seq in seqs:
            frames = tmp / f"{seq}.arrow"
            preprocess_sequence(raw, seq, frames, PreprocessConfig(workers=1))
            windows = sequence_windows(raw, seq, frames, tri.min_depth, tri.max_dy)
            runs = {}
            for kind, win in (("whole", None), ("windows", windows)):
                load = os.getloadavg()[0]
                r = detect(raw, seq, tmp / kind / seq, cfg, win)
                runs[kind] = r
                per_frame[kind].append(r["cpu_ms"] * r["images"] / r["stereo"])
                det = ", ".join(f"{c} {ms:.0f} ms {r['keypoints'][c]:.0f} kp" for c, ms in r["detect_ms"].items())
                seconds = r["cpu_ms"] * r["images"] / 1e3
                print(
                    f"{seq} {kind:>7}: {r['cpu_ms']:5.1f} CPU ms an image, {seconds:6.1f} CPU s the sequence "
                    f"({r['images']} images, {r['wall']:.1f} s wall); detection {det} [{load:.2f}]"
                )
            w, v = runs["whole"]["cpu_ms"], runs["windows"]["cpu_ms"]
            print(f"{seq} windows: {v / w:.0%} of the whole frames' CPU ({(w - v) / w:.0%} less); windows {windows}")
            counts, pts = {}, {}
            for k in runs:  # the default cap (max_points), and every point (to compare them one by one)
                for cap, cfg_t in (("cap", dataclasses.replace(tri, workers=args.threads)), ("all", None)):
                    cfg_t = cfg_t or dataclasses.replace(tri, workers=args.threads, max_points=10**6)
                    got = triangulate(raw, seq, frames, tmp / k / seq, tmp / f"p_{k}_{cap}_{seq}", cfg_t)
                    counts[k, cap] = np.array([len(p) for p in got])
                    pts[k, cap] = got
            shared = sum(same_points(a, b) for a, b in zip(pts["whole", "all"], pts["windows", "all"], strict=True))
            wa, va, wc, vc = (
                counts[k] for k in (("whole", "all"), ("windows", "all"), ("whole", "cap"), ("windows", "cap"))
            )
            print(
                f"{seq} points a frame, whole frames -> windows: uncapped median {np.median(wa):.0f} -> "
                f"{np.median(va):.0f} (mean {wa.mean():.1f} -> {va.mean():.1f}), {shared / max(wa.sum(), 1):.1%} "
                f"of the whole frames' points found from the windows (within 1 mm); with max_points {tri.max_points}: "
                f"median {np.median(wc):.0f} -> {np.median(vc):.0f}, min {wc.min()} -> {vc.min()}"
            )
        whole, win = float(np.mean(per_frame["whole"])), float(np.mean(per_frame["windows"]))
        n, f = DEFAULT_RUN
        frames_each = SyntheticConfig().frames
        today = n * whole
        print(
            f"the default run's features CPU ({n} sequences x {frames_each} stereo frames, {f} folds), "
            f"from the CPU per stereo frame measured here:"
        )
        for name, cost in (
            ("today: whole frames everywhere", today),
            ("(a) windows everywhere + whole frames for the folds", n * win + f * whole),
            ("(b) whole frames for the folds, windows elsewhere (the choice)", (n - f) * win + f * whole),
        ):
            print(f"  {name:>62}: {cost * frames_each / 1e3:6.0f} CPU s, {1 - cost / today:4.0%} less than today")
    finally:
        shutil.rmtree(tmp, ignore_errors=True)


if __name__ == "__main__":
    main()
