"""Rendering rate of the synthetic KITTI-format world, in stereo frames per second.

    python bench/bench_render.py                  # a sample: 3 sequences x 40 frames, all cores
    python bench/bench_render.py --full           # the default dataset of params.yaml (11 x 300)
    python bench/bench_render.py --workers 1      # one process

Prints the single-process rate of the renderer alone (no PNG), then the rate and wall time of
render_dataset (rendering, PNG encoding and writing, in parallel over --workers processes,
0 = one per core, world building included), its CPU time and the rate that CPU time gives on
idle cores (the machine may be shared), and, for a sample, the time the default dataset would
take.
"""

from __future__ import annotations

import argparse
import os
import tempfile
import time
from pathlib import Path


def main() -> None:
    from wganvo.config import KITTI_SEQUENCES, SyntheticConfig, load_section, replace
    from wganvo.cores import resolve_workers
    from wganvo.data.synthetic import make_sequence, render_dataset, render_stereo

    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--full", action="store_true", help="render the default dataset (params.yaml)")
    parser.add_argument("--sequences", type=int, default=3, help="sample: this many sequences ('00' on)")
    parser.add_argument("--frames", type=int, default=40, help="sample: frames per sequence")
    parser.add_argument("--workers", type=int, default=0, help="processes (0: one per core)")
    parser.add_argument("--params", type=Path, default=Path(__file__).resolve().parents[1] / "params.yaml")
    args = parser.parse_args()

    data = load_section("data", args.params) if args.params.is_file() else None
    cfg = data.synthetic if data is not None else SyntheticConfig()
    sequences = list(data.sequences) if data is not None else list(KITTI_SEQUENCES)
    cameras = tuple(data.cameras) if data is not None else ("image_0", "image_1")
    default_frames = len(sequences) * cfg.frames
    if not args.full:
        sequences = sequences[: args.sequences]
        cfg = replace(cfg, frames=args.frames)
    cfg = replace(cfg, workers=args.workers)

    import cv2
    import numpy as np

    cv2.setNumThreads(1)
    seq = make_sequence(sequences[0], cfg)
    render_stereo(seq.scene, seq.trajectory.poses[0], cameras)  # warm-up
    n = min(20, cfg.frames)
    t = time.perf_counter()
    for i in np.linspace(0, cfg.frames - 1, n).astype(int):
        render_stereo(seq.scene, seq.trajectory.poses[i], cameras)
    one = n / (time.perf_counter() - t)
    print(f"renderer alone, one process, sequence {sequences[0]}: {one:.1f} stereo frames/s")

    total = len(sequences) * cfg.frames
    workers = resolve_workers(cfg.workers)
    with tempfile.TemporaryDirectory(prefix="bench_render_") as tmp:
        cpu0 = _cpu_seconds()
        t = time.perf_counter()
        render_dataset(Path(tmp), sequences, cameras, cfg)
        wall = time.perf_counter() - t
        cpu = _cpu_seconds() - cpu0
        size = sum(p.stat().st_size for p in Path(tmp).rglob("*.png"))
    rate = total / wall
    load = os.getloadavg()[0]
    print(
        f"render_dataset: {len(sequences)} sequences x {cfg.frames} frames, {len(cameras)} cameras, "
        f"{workers} processes: {wall:.1f} s, {rate:.1f} stereo frames/s, {size / total / 1e6:.2f} MB a frame"
    )
    # On a shared machine the wall time depends on the others; CPU time does not (much).
    print(
        f"  CPU time {cpu:.1f} s ({total / cpu:.1f} stereo frames per CPU-second); on {workers} idle cores: "
        f"{cpu / workers:.1f} s, {total * workers / cpu:.1f} stereo frames/s; 1-min load average {load:.1f}"
    )
    if not args.full:
        print(
            f"default dataset ({default_frames} stereo frames): {default_frames / rate:.0f} s at the measured rate, "
            f"{default_frames * cpu / total / workers:.0f} s on {workers} idle cores (an upper bound: a small "
            f"sample spends more of its time building worlds and on an uneven split of sequences; --full measures it)"
        )


def _cpu_seconds() -> float:
    """CPU time of this process and of its finished children (the render workers)."""
    import resource

    own = resource.getrusage(resource.RUSAGE_SELF)
    kids = resource.getrusage(resource.RUSAGE_CHILDREN)
    return own.ru_utime + own.ru_stime + kids.ru_utime + kids.ru_stime


if __name__ == "__main__":  # the guard matters: render_dataset spawns worker processes
    main()
