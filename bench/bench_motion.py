"""How the synthetic world drives beside real KITTI: speeds, yaw rates and turn radii per frame pair.

    python bench/bench_motion.py                                  # params.yaml's world vs KITTI 00-10
    python bench/bench_motion.py --turn-radius 12 25 --turn-radius 6 20

Real motion: the ground-truth poses of KITTI 00-10 in ../shared/kitti/poses (the full sequences:
the folder holds every pose file, though only a slice of the frames). Synthetic motion: the
trajectories of data.sequences under data.synthetic of params.yaml (no rendering: seconds), once per
`--turn-radius` given (data.synthetic.turn_radius, the urban sequences' sharp turns), side by side.
Per pair (i, i+1): its length (m), its rotation (deg) and, where it turns by more than 1 deg, the
radius length / angle (m). A held-out pair faster, slower or turning harder than every training pair
asks the pose network to extrapolate (wganvo/evaluation/speed.py measures what that costs).
"""

from __future__ import annotations

import argparse
from dataclasses import replace
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
SHARP = 2.9  # deg per frame: where the calibrated world of 2026-12 stopped (its sharpest pair turned 2.88)


def row(name: str, lengths: np.ndarray, angles: np.ndarray) -> list[str]:
    turning = angles > 1.0
    radius = lengths[turning] / np.radians(angles[turning])
    sharp = angles > SHARP
    return [
        name,
        str(len(lengths)),
        "{:.2f} / {:.2f} / {:.2f}".format(*np.percentile(lengths, [5, 50, 95])),
        "{:.2f} / {:.2f} / {:.2f}".format(*np.percentile(angles, [50, 99, 100])),
        f"{100 * sharp.mean():.2f}",
        f"{lengths[sharp].mean():.2f}" if sharp.any() else "–",
        "{:.1f} / {:.1f}".format(*np.percentile(radius, [5, 50])) if turning.any() else "–",
    ]


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--kitti", type=Path, default=ROOT.parent / "shared" / "kitti", help="real KITTI root")
    parser.add_argument("--params", type=Path, default=ROOT / "params.yaml")
    parser.add_argument(
        "--turn-radius", type=float, nargs=2, action="append", metavar=("LOW", "HIGH"), help="m; repeat to compare"
    )
    args = parser.parse_args()

    from wganvo.config import load_params
    from wganvo.data.kitti import read_poses
    from wganvo.data.synthetic.dataset import make_trajectory_for
    from wganvo.evaluation.speed import step_motion
    from wganvo.evaluation.tables import plain_table

    p = load_params(args.params)
    header = [
        "motion",
        "pairs",
        "length p5 / p50 / p95 (m)",
        "rotation p50 / p99 / max (deg)",
        f"% pairs > {SHARP} deg",
        "length there (m)",
        "turn radius p5 / p50 (m, > 1 deg)",
    ]
    rows = []
    real = [read_poses(path) for path in sorted((args.kitti / "poses").glob("*.txt"))[:11]]
    if real:
        lengths, angles = (np.concatenate(a) for a in zip(*(step_motion(P) for P in real), strict=True))
        rows.append(row(f"KITTI 00-{len(real) - 1:02d} (ground truth)", lengths, angles))
    for radius in args.turn_radius or [p.data.synthetic.turn_radius]:
        cfg = replace(p.data.synthetic, turn_radius=tuple(radius))
        motion = [step_motion(make_trajectory_for(s, cfg).poses) for s in p.data.sequences]
        lengths, angles = (np.concatenate(a) for a in zip(*motion, strict=True))
        name = f"synthetic {', '.join(p.data.sequences[:1])}-{p.data.sequences[-1]}, turn_radius {list(radius)}"
        rows.append(row(name, lengths, angles))
    print(plain_table(header, rows)[0])


if __name__ == "__main__":
    main()
