"""Benchmark: KITTI segment errors of sequences 00-10, vectorised vs the per-segment loop.

Uses the real ground truth and the published LiDAR-odometry estimate of all eleven sequences in
../shared/kitti (trajectories/c); without that folder, synthetic trajectories of the same lengths.
Prints poses per second of both, and the speed-up. Run: python bench/bench_kitti_metric.py
"""

from __future__ import annotations

import time
from pathlib import Path

import numpy as np

from wganvo.data.kitti import read_pose_file, read_poses
from wganvo.evaluation.kitti_metric import segment_errors, segment_errors_naive
from wganvo.geometry.quaternion import quaternion_to_matrix
from wganvo.geometry.se3 import accumulate, make_pose

SHARED = Path(__file__).resolve().parents[1].parent / "shared" / "kitti"
KITTI_LENGTHS = (4541, 1101, 4661, 801, 271, 2761, 1101, 1101, 4071, 1591, 1201)


def load() -> list[tuple[np.ndarray, np.ndarray]]:
    if (SHARED / "trajectories" / "c").is_dir():
        pairs = []
        for seq in range(11):
            gt = read_poses(SHARED / "poses" / f"{seq:02d}.txt")
            est = read_pose_file(SHARED / "trajectories" / "c" / f"{seq:02d}.txt").poses
            pairs.append((gt, est))
        return pairs
    rng = np.random.default_rng(0)
    pairs = []
    for n in KITTI_LENGTHS:
        q = np.concatenate([np.ones((n - 1, 1)), rng.normal(0, 0.002, (n - 1, 3))], 1)
        rel = make_pose(quaternion_to_matrix(q), rng.normal([0, 0, 1.0], 0.05, (n - 1, 3)))
        gt = accumulate(rel)
        noisy = rel.copy()
        noisy[:, :3, 3] *= 1.02
        pairs.append((gt, accumulate(noisy)))
    return pairs


def timed(fn, pairs, repeat: int) -> tuple[float, int]:
    best = float("inf")
    for _ in range(repeat):
        t0 = time.perf_counter()
        segments = sum(len(fn(gt, est)) for gt, est in pairs)
        best = min(best, time.perf_counter() - t0)
    return best, segments


def main() -> None:
    pairs = load()
    poses = sum(len(gt) for gt, _ in pairs)
    source = "shared/kitti trajectories/c" if (SHARED / "trajectories" / "c").is_dir() else "synthetic"
    t_vec, s_vec = timed(segment_errors, pairs, repeat=20)
    t_naive, s_naive = timed(segment_errors_naive, pairs, repeat=1)
    assert s_vec == s_naive, (s_vec, s_naive)
    print(f"data: sequences 00-10 ({source}), {poses} poses, {s_vec} segments")
    print(f"naive loop:  {t_naive * 1e3:8.1f} ms  {poses / t_naive:12,.0f} poses/s")
    print(f"vectorised:  {t_vec * 1e3:8.1f} ms  {poses / t_vec:12,.0f} poses/s")
    print(f"speed-up:    {t_naive / t_vec:8.1f}x")


if __name__ == "__main__":
    main()
