"""Speed and accuracy of the classical baselines on one synthetic sequence at native resolution (1241x376).

Renders a sequence of the default synthetic world into a temporary folder, detects SIFT as the
features stage does, runs every baseline as the baselines stage does (temporal matches shared),
and prints the detection's and the baselines' time, and per method the mean time per frame
(detection included), frames per second and the KITTI scores.

    python bench/bench_baselines.py [--frames 120] [--sequence 03] [--features 2000]
"""

from __future__ import annotations

import argparse
import tempfile
import time
from pathlib import Path

import numpy as np

from wganvo.config import SyntheticConfig
from wganvo.data.features import DetectOptions
from wganvo.data.kitti import read_sequence
from wganvo.data.synthetic import render_dataset
from wganvo.evaluation.baselines import REPORTED_ALIGNMENT, mean_relative_motion, run_baselines
from wganvo.evaluation.baselines.sequence import detect_features
from wganvo.evaluation.scoring import score_method


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--frames", type=int, default=120)
    parser.add_argument("--sequence", default="03")
    parser.add_argument("--features", type=int, default=2000)
    args = parser.parse_args()
    with tempfile.TemporaryDirectory() as tmp:
        root = Path(tmp)
        t0 = time.perf_counter()
        render_dataset(root, [args.sequence], ["image_0", "image_1"], SyntheticConfig(frames=args.frames))
        print(f"rendered {args.frames} stereo frames of sequence {args.sequence} in {time.perf_counter() - t0:.1f} s")
        seq = read_sequence(root, args.sequence, ("image_0", "image_1"), require_poses=True)
        gt = seq.poses()
        t0 = time.perf_counter()
        features = detect_features(seq, DetectOptions(args.features))
        detection = time.perf_counter() - t0
        results = run_baselines(seq, mean_relative_motion([gt]), features)
        total = time.perf_counter() - t0
        print(
            f"all baselines: {total:.1f} s, {args.frames / total:.1f} frames/s (detection shared); "
            f"SIFT {detection:.1f} s of it (the features stage's part), the rest {total - detection:.1f} s"
        )
        for name, res in results.items():
            score = score_method(gt, res.poses, name, REPORTED_ALIGNMENT[name]).headline
            timing = (
                f"{res.seconds.mean() * 1e3:7.1f} ms/frame ({1 / res.seconds.mean():5.1f} frames/s)"
                if len(res.seconds)
                else "      - ms/frame"
            )
            print(
                f"{name:17s} {timing}; t_rel {score.t_rel:6.2f} %, r_rel {score.r_rel:6.2f} deg/100m "
                f"({REPORTED_ALIGNMENT[name]}), {res.counts.get('failures', 0)} failures; "
                f"path {np.linalg.norm(np.diff(gt[:, :3, 3], axis=0), axis=1).sum():.0f} m"
            )


if __name__ == "__main__":
    main()
