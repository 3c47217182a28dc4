"""Rendering rate of the synthetic KITTI-format world, in stereo frames per second, and where the time goes.

    python bench/bench_render.py                       # a sample: 3 sequences x 40 frames, all cores
    python bench/bench_render.py --full                # the default dataset of params.yaml (11 x 300)
    python bench/bench_render.py --baseline 97d66fa    # also time the renderer of another commit, same run
    python bench/bench_render.py --workers 1           # one process

Prints
1. the share of each step, measured in one process on the first sequence of the sample: building
   the world, the traffic's quads, the sky, the ground, the quads (static world and traffic), the
   sensor model (blur, exposure, noise), PNG encoding and writing the file;
2. the rate of render_dataset (everything above, in parallel over --workers processes, 0 = one per
   core): wall-clock stereo frames/s, and the rate its CPU time gives on as many idle cores (the
   machine may be shared: CPU time depends little on the other processes, wall time does);
3. with --baseline REV: the same render_dataset run of that commit's package (git archive into a
   temporary folder, its own default params), and the ratio of the two rates.
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]

# Run in the baseline's folder: its render_dataset on the same sequences, its default world and camera.
_BASELINE = """
import json, resource, sys, tempfile, time
from pathlib import Path
from wganvo.config import SyntheticConfig
from wganvo.data.synthetic import render_dataset
sequences, frames, workers = json.loads(sys.argv[1])
def cpu():
    own, kids = resource.getrusage(resource.RUSAGE_SELF), resource.getrusage(resource.RUSAGE_CHILDREN)
    return own.ru_utime + own.ru_stime + kids.ru_utime + kids.ru_stime
with tempfile.TemporaryDirectory(prefix="bench_render_base_") as tmp:
    c, t = cpu(), time.perf_counter()
    render_dataset(Path(tmp), sequences, ["image_0", "image_1"], SyntheticConfig(frames=frames, workers=workers))
    print(json.dumps({"wall": time.perf_counter() - t, "cpu": cpu() - c}))
"""


def main() -> None:
    from wganvo.config import KITTI_SEQUENCES, SyntheticConfig, load_section, replace
    from wganvo.data.synthetic import render_dataset
    from wganvo.runtime import cpu_name, resolve_workers

    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--full", action="store_true", help="render the default dataset (params.yaml)")
    parser.add_argument("--sequences", type=int, default=3, help="sample: this many sequences ('00' on)")
    parser.add_argument("--frames", type=int, default=40, help="sample: frames per sequence")
    parser.add_argument("--workers", type=int, default=0, help="processes (0: one per core)")
    parser.add_argument("--baseline", default=None, help="a git revision whose renderer to time in the same run")
    parser.add_argument("--params", type=Path, default=ROOT / "params.yaml")
    args = parser.parse_args()

    data = load_section("data", args.params) if args.params.is_file() else None
    cfg = data.synthetic if data is not None else SyntheticConfig()
    sequences = list(data.sequences) if data is not None else list(KITTI_SEQUENCES)
    cameras = ("image_0", "image_1")
    if not args.full:
        sequences = sequences[: args.sequences]
        cfg = replace(cfg, frames=args.frames)
    cfg = replace(cfg, workers=args.workers)
    workers = resolve_workers(cfg.workers)
    total = len(sequences) * cfg.frames
    print(f"CPU: {cpu_name()}; {os.cpu_count()} logical CPUs, {workers} render processes")

    _shares(sequences[0], cfg)

    with tempfile.TemporaryDirectory(prefix="bench_render_") as tmp:
        cpu0, t = _cpu_seconds(), time.perf_counter()
        render_dataset(Path(tmp), sequences, cameras, cfg)
        wall, cpu = time.perf_counter() - t, _cpu_seconds() - cpu0
        size = sum(p.stat().st_size for p in Path(tmp).rglob("*.png"))
    new = _report("this tree", total, workers, wall, cpu)
    print(f"  {len(sequences)} sequences x {cfg.frames} frames, {size / total / 1e6:.2f} MB a stereo frame on disk")
    if args.baseline:
        old = _baseline(args.baseline, sequences, cfg.frames, cfg.workers)
        base = _report(f"baseline {args.baseline}", total, workers, old["wall"], old["cpu"])
        print(f"speed-up: {new[0] / base[0]:.2f}x wall, {new[1] / base[1]:.2f}x CPU-time based")
    print(f"1-min load average {os.getloadavg()[0]:.1f} (other processes share the cores when it exceeds {workers})")


def _report(label: str, total: int, workers: int, wall: float, cpu: float) -> tuple[float, float]:
    rate, cpu_rate = total / wall, total * workers / cpu
    print(
        f"{label}: {total} stereo frames in {wall:.1f} s wall, {cpu:.1f} s CPU: {rate:.1f} stereo frames/s wall, "
        f"{cpu_rate:.1f} stereo frames/s on {workers} idle cores (CPU time)"
    )
    return rate, cpu_rate


def _shares(sequence: str, cfg) -> None:
    """Time every step of rendering one sequence in this process (CPU time), and print the shares."""
    import cv2

    from wganvo.data.synthetic import dataset, make_sequence, render, sensor
    from wganvo.data.synthetic import scene as scene_mod

    cv2.setNumThreads(1)
    steps: dict[str, float] = {}

    def timed(name, fn):
        def wrapper(*a, **k):
            t = time.process_time()
            try:
                return fn(*a, **k)
            finally:
                steps[name] = steps.get(name, 0.0) + time.process_time() - t

        return wrapper

    patched = [
        (render, "_sky"),
        (render, "_draw_ground"),
        (render, "_draw_quads"),
        (sensor, "expose"),
        (scene_mod.Scene, "quads_at"),
    ]
    saved = [(obj, name, getattr(obj, name)) for obj, name in patched]
    try:
        render._sky = timed("sky", render._sky)
        render._draw_ground = timed("ground", render._draw_ground)
        render._draw_quads = timed("quads (static world and traffic)", render._draw_quads)
        sensor.expose = timed("sensor (blur, exposure, vignetting, noise)", sensor.expose)
        scene_mod.Scene.quads_at = timed("traffic (its quads at the frame)", scene_mod.Scene.quads_at)
        t = time.process_time()
        seq = make_sequence(sequence, cfg)
        build = time.process_time() - t
        n = cfg.frames
        frame = png = write = 0.0
        flags = [cv2.IMWRITE_PNG_COMPRESSION, cfg.png_compression]
        if cfg.png_compression == 0:
            flags += [cv2.IMWRITE_PNG_FILTER, cv2.IMWRITE_PNG_FILTER_NONE]
        with tempfile.TemporaryDirectory(prefix="bench_render_steps_") as tmp:
            for i in range(n):
                t = time.process_time()
                images = dataset.render_frame(seq, i, ["image_0", "image_1"], cfg)
                frame += time.process_time() - t
                for cam, img in images.items():
                    t = time.process_time()
                    ok, buf = cv2.imencode(".png", img, flags)
                    png += time.process_time() - t
                    t = time.process_time()
                    (Path(tmp) / f"{cam}_{i:06d}.png").write_bytes(buf.tobytes())
                    write += time.process_time() - t
    finally:
        for obj, name, fn in saved:
            setattr(obj, name, fn)
    rest = frame - sum(steps.values())
    parts = {
        "world (built once per sequence)": build,
        **steps,
        "rest of render_frame (buffers, set-up)": rest,
        "PNG encoding": png,
        "writing files": write,
    }
    total = sum(parts.values())
    print(
        f"one process, sequence {sequence}, {n} stereo frames: {total / n * 1e3:.1f} ms CPU a stereo frame "
        f"({n / total:.1f} stereo frames per CPU-second), of which"
    )
    for name, sec in parts.items():
        print(f"  {name:44s} {sec / n * 1e3:7.2f} ms  {100 * sec / total:5.1f} %")


def _baseline(rev: str, sequences: list[str], frames: int, workers: int) -> dict[str, float]:
    with tempfile.TemporaryDirectory(prefix="bench_render_rev_") as tmp:
        archive = subprocess.run(["git", "-C", str(ROOT), "archive", rev, "wganvo"], check=True, capture_output=True)
        subprocess.run(["tar", "-x", "-C", tmp], input=archive.stdout, check=True)
        env = {**os.environ, "PYTHONPATH": tmp}
        out = subprocess.run(
            [sys.executable, "-c", _BASELINE, json.dumps([sequences, frames, workers])],
            cwd=tmp,
            env=env,
            check=True,
            capture_output=True,
            text=True,
        )
        return json.loads(out.stdout.strip().splitlines()[-1])


def _cpu_seconds() -> float:
    """CPU time of this process and of its finished children (the render workers)."""
    import resource

    own = resource.getrusage(resource.RUSAGE_SELF)
    kids = resource.getrusage(resource.RUSAGE_CHILDREN)
    return own.ru_utime + own.ru_stime + kids.ru_utime + kids.ru_stime


if __name__ == "__main__":  # the guard matters: render_dataset spawns worker processes
    main()
