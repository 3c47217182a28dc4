"""The synthetic world beside real KITTI, on what matters to visual odometry (wganvo.evaluation.realism).

    python bench/bench_realism.py                      # synthetic '00' (params.yaml's world) vs KITTI 00
    python bench/bench_realism.py --sequence 03 --figure realism.png --json realism.json

Real frames: the KITTI slice in ../shared/kitti (sequence 00: 300 left frames, the first 100 with
their right partner). The synthetic sequence is rendered in memory with the same number of left
and right frames, from data.synthetic of params.yaml. Prints both sets' statistics and whether
each meets its target (image statistics within 25 % of KITTI's, distances between distributions
at most a quarter of KITTI's spread, baseline errors within a factor of 2), and writes a figure
with both sets' histograms and sample frames side by side. Takes a few minutes (SIFT on every
frame, both baselines).
"""

from __future__ import annotations

import argparse
import json
import pickle
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--kitti", type=Path, default=ROOT.parent / "shared" / "kitti", help="real KITTI root")
    parser.add_argument("--real-sequence", default="00")
    parser.add_argument("--sequence", default="00", help="synthetic sequence id")
    parser.add_argument("--frames", type=int, default=0, help="left frames (0: as many as the real slice)")
    parser.add_argument("--params", type=Path, default=ROOT / "params.yaml")
    parser.add_argument("--figure", type=Path, default=Path("realism.png"))
    parser.add_argument("--json", type=Path, default=None, help="also write the table as JSON")
    parser.add_argument("--features", type=int, default=2000, help="SIFT features of the baselines")
    parser.add_argument("--real-cache", type=Path, default=None, help="keep the real slice's measurement here")
    args = parser.parse_args()

    import cv2

    from wganvo.config import SyntheticConfig, load_section
    from wganvo.evaluation.realism import (
        draw_realism_figure,
        format_table,
        kitti_frames,
        measure,
        realism_table,
        synthetic_frames,
        table_records,
    )

    cv2.setNumThreads(2)
    say = lambda msg: print(f"[{time.perf_counter() - t0:6.1f} s] {msg}", flush=True)  # noqa: E731
    t0 = time.perf_counter()
    real = kitti_frames(args.kitti, args.real_sequence, args.frames or None)
    say(f"{real.name}: {len(real.left)} left frames ({len(real.right)} with the right frame)")

    cfg = load_section("data", args.params).synthetic if args.params.is_file() else SyntheticConfig()
    n, s = len(real.left), len(real.right)
    synthetic = synthetic_frames(cfg, args.sequence, n, s)
    say(f"{synthetic.name}: rendered {n} frames ({s} stereo)")

    if args.real_cache is not None and args.real_cache.is_file():
        m_real = pickle.loads(args.real_cache.read_bytes())  # the real frames do not change
    else:
        m_real = measure(real, args.features, progress=say)
        if args.real_cache is not None:
            args.real_cache.write_bytes(pickle.dumps(m_real))
    m_syn = measure(synthetic, args.features, progress=say)
    rows = realism_table(m_real, m_syn)
    print()
    for m in (m_real, m_syn):
        print(f"{m.name}: path {m.path_length:.0f} m ({m.stereo_path_length:.0f} m with stereo frames)")
    print(format_table(rows, "KITTI", "synthetic"))
    _ground_truth_noise(args.kitti, args.real_sequence, len(real.right))
    met = [r.ok for r in rows if r.ok is not None]
    print(f"targets met: {sum(met)} of {len(met)}")
    draw_realism_figure(args.figure, [real, synthetic], [m_real, m_syn])
    print(f"figure: {args.figure}")
    if args.json:
        args.json.write_text(json.dumps(table_records(rows), indent=1, default=float) + "\n")


def _ground_truth_noise(root: Path, sequence: str, frames: int) -> None:
    """Per-frame RPE and 20-80 m errors of the published trajectories of the real slice (README of
    ../shared/kitti): stereo SLAM and LiDAR odometry that score 0.5-0.7 % over the whole sequence,
    so on these frames what they show is mostly the ground truth's own error."""
    import numpy as np

    from wganvo.data.kitti import read_poses
    from wganvo.evaluation.kitti_metric import score_trajectory, segment_errors
    from wganvo.evaluation.realism import SHORT_LENGTHS

    gt_path = root / "poses" / f"{sequence}.txt"
    for label, folder in (("ORB-SLAM2 stereo", "d"), ("LiDAR odometry", "c")):
        path = root / "trajectories" / folder / f"{sequence}.txt"
        if not (path.is_file() and gt_path.is_file()) or frames < 2:
            continue
        gt, est = read_poses(gt_path)[:frames], read_poses(path)[:frames]
        score = score_trajectory(gt, est, align="none")
        short = segment_errors(score.gt_anchored, score.est_aligned, lengths=SHORT_LENGTHS)
        step = float(np.linalg.norm(np.diff(gt[:, :3, 3], axis=0), axis=1).mean())
        print(
            f"published {label} on these {frames} real frames: RPE {100 * score.rpe_t / step:.2f} % of the step, "
            f"{score.rpe_r:.4f} deg; 20-80 m t_rel {short.t_rel():.2f} %, r_rel {short.r_rel():.2f} deg/100m"
        )


if __name__ == "__main__":
    main()
