"""Benchmark: the KITTI sources on KITTI-sized frames (1241x376 grey PNGs), on this machine.

Builds the four archives in memory (grey ZIP64, deflated), serves them on 127.0.0.1 and prints
  - range-request fetch of one sequence of two (MB/s of member bytes, requests made),
  - the whole-file fallback on a server that ignores Range (MB/s of archive bytes),
  - local validation: structural PNG checks per second against a full OpenCV decode,
  - validating and linking a local folder (frames per second).
Loopback has no network limit, so the MB/s figures are the client's own cost (HTTP, span files,
inflate, CRC-32, links). Run: python bench/bench_download.py [frames per camera, default 60]
"""

from __future__ import annotations

import shutil
import sys
import tempfile
import time
from pathlib import Path

import cv2
import numpy as np

# The repo root, for the test suite's KITTI archive server (tests/ is not installed; wganvo is).
sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from tests.data._kitti_archives import ServerConfig, build_archives, make_kitti_tree, serve
from wganvo.data.download import GRAY, fetch_kitti, plan_kitti
from wganvo.data.local import link_local, png_size


def kitti_like_frames(root: Path, frames: int) -> None:
    """Replace the tiny test frames by 1241x376 textured grey frames (about KITTI's PNG size)."""
    rng = np.random.default_rng(0)
    base = cv2.resize(rng.integers(0, 256, (94, 310), dtype=np.uint8), (1241, 376), interpolation=cv2.INTER_CUBIC)
    for png in root.rglob("image_*/*.png"):
        noise = rng.integers(0, 24, base.shape, dtype=np.uint8)
        png.write_bytes(cv2.imencode(".png", cv2.add(base, noise))[1].tobytes())


def main() -> None:
    frames = int(sys.argv[1]) if len(sys.argv) > 1 else 60
    tmp = Path(tempfile.mkdtemp(prefix="bench_download."))
    try:
        tree = make_kitti_tree(tmp / "kitti", {"00": frames, "01": frames}, cameras=("image_0", "image_1"))
        kitti_like_frames(tree, frames)
        files = sorted(tree.rglob("image_*/*.png"))
        t = time.perf_counter()
        archives = build_archives(tree)
        print(
            f"{len(files)} frames of 1241x376, {sum(p.stat().st_size for p in files) / len(files) / 1e3:.0f} kB "
            f"each; grey archive {len(archives[GRAY]) / 1e6:.1f} MB (built in {time.perf_counter() - t:.1f} s)"
        )

        cfg = ServerConfig(files=archives)
        with serve(cfg) as url:
            t = time.perf_counter()
            plan = plan_kitti(url, ["01"], ["image_0", "image_1"], tmp / "cache")
            fetch_kitti(plan, tmp / "raw")
            dt = time.perf_counter() - t
        grey = [s for s in cfg.log if s.path == GRAY]
        print(
            f"range fetch, 1 of 2 sequences: {plan.fetch_bytes / 1e6:.1f} MB in {dt:.2f} s = "
            f"{plan.fetch_bytes / 1e6 / dt:.0f} MB/s; {len(grey)} requests to the grey archive "
            f"({cfg.sent(GRAY) / len(archives[GRAY]):.0%} of its bytes)"
        )

        shutil.rmtree(tmp / "cache")
        cfg = ServerConfig(files=archives, honour_range=False)
        with serve(cfg) as url:
            t = time.perf_counter()
            plan = plan_kitti(url, ["01"], ["image_0", "image_1"], tmp / "cache")
            fetch_kitti(plan, tmp / "raw")
            dt = time.perf_counter() - t
        mb = plan.fetch_bytes / 1e6
        print(f"whole-file fallback: {mb:.1f} MB in {dt:.2f} s = {mb / dt:.0f} MB/s")

        t = time.perf_counter()
        for p in files:
            png_size(p)
        structural = len(files) / (time.perf_counter() - t)
        t = time.perf_counter()
        for p in files:
            cv2.imdecode(np.frombuffer(p.read_bytes(), np.uint8), cv2.IMREAD_UNCHANGED)  # from bytes, as the stages do
        decode = len(files) / (time.perf_counter() - t)
        print(
            f"PNG check: structural {structural:,.0f} files/s, full decode {decode:,.0f} files/s "
            f"({structural / decode:.0f}x); all 87k KITTI grey frames: {87104 / structural:.1f} s vs "
            f"{87104 / decode / 60:.0f} min"
        )

        big = make_kitti_tree(tmp / "big", {"00": 5000}, cameras=("image_0", "image_1"))  # tiny frames, many
        t = time.perf_counter()
        link_local(big, tmp / "linked", ["00"], ["image_0", "image_1"], ["00"])
        dt = time.perf_counter() - t
        print(
            f"local link tree of 10,000 frames (validation included): {10000 / dt:,.0f} frames/s; "
            f"all 87k KITTI grey frames: {87104 / (10000 / dt):.0f} s"
        )
    finally:
        shutil.rmtree(tmp, ignore_errors=True)


if __name__ == "__main__":
    main()
