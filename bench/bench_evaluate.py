"""Inference speed of the pose network, as the evaluate stage measures it.

Prints, for the CPU profile's width (0.125) and the paper's (1.0): per-frame time at batch 1 (mean
and median ms, after warm-up; synchronised on CUDA) and throughput at batch 256 (pairs/s), each
beside the FLOPs of one pair's forward pass (counted by torch.utils.flop_counter) and the fraction
of the machine's dense fp32 rate (bench_train's matmul and convolution reference, measured in the
same run) that it reaches; "bound" is the batch-1 time that rate would allow.

    python bench/bench_evaluate.py [--device cpu|cuda] [--frames 100] [--threads N]
                                   [--policy passive|unset|active[,...]] [--rounds R]

The process is set up as the evaluate stage sets it up (wganvo.runtime.prepare): --policy passive,
the default, lets idle OpenMP threads sleep. `unset` is libgomp's own default, what evaluate ran
with before it called prepare (threads spin up to GOMP_SPINCOUNT = 300k rounds, set explicitly here
so that prepare keeps it); `active` spins on. OpenMP reads its policy once, when torch loads, so
more than one policy runs each in a process of its own, the policies alternating for --rounds rounds,
and the figures are printed side by side.
"""

from __future__ import annotations

import argparse
import os
import subprocess
import sys

from wganvo import runtime

# What each policy sets before torch loads; prepare() keeps a policy the environment sets.
POLICIES = {"passive": {}, "unset": {"GOMP_SPINCOUNT": "300000"}, "active": {"OMP_WAIT_POLICY": "ACTIVE"}}


def parse_args() -> argparse.Namespace:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--device", default=None, help="cpu or cuda (default: cuda when present)")
    parser.add_argument("--frames", type=int, default=100)
    parser.add_argument("--batch", type=int, default=256)
    parser.add_argument("--threads", type=int, default=0, help="torch CPU threads (0: torch's default)")
    parser.add_argument("--policy", default="passive", help="OpenMP wait policies, comma-separated")
    parser.add_argument("--rounds", type=int, default=1, help="rounds of the policies, alternating")
    args = parser.parse_args()
    args.policies = [p.strip() for p in args.policy.split(",") if p.strip()]
    unknown = [p for p in args.policies if p not in POLICIES]
    if unknown or not args.policies:
        parser.error(f"--policy: expected some of {', '.join(POLICIES)}, got {args.policy!r}")
    return args


def compare(args: argparse.Namespace) -> None:
    """Each policy in a process of its own, alternating; every child's figures labelled by policy."""
    env = {k: v for k, v in os.environ.items() if k not in runtime.POLICY_KEYS}
    passed = ["--frames", str(args.frames), "--batch", str(args.batch), "--threads", str(args.threads)]
    passed += ["--device", args.device] if args.device else []
    for r in range(args.rounds):
        for policy in args.policies:
            out = subprocess.run(
                [sys.executable, __file__, *passed, "--policy", policy],
                env=env,
                check=True,
                capture_output=True,
                text=True,
            ).stdout
            for line in out.splitlines():
                print(f"round {r + 1} {policy:8s} {line}", flush=True)


def measure(args: argparse.Namespace) -> None:
    (policy,) = args.policies
    os.environ.update(POLICIES[policy])
    threads = runtime.prepare(threads=args.threads)  # before torch loads, as the evaluate stage does
    import numpy as np
    import torch
    from bench_train import Reference  # a script beside this one: python bench/bench_evaluate.py

    from wganvo.config import ModelConfig
    from wganvo.evaluation.evaluate import predict_labels, throughput, time_per_frame
    from wganvo.models import Critic

    if threads:
        torch.set_num_threads(threads)
    device = torch.device(args.device or ("cuda" if torch.cuda.is_available() else "cpu"))
    images = np.random.default_rng(0).integers(0, 255, (300, 96, 128), dtype=np.uint8)
    reference = Reference(device)
    reference.measure(3)
    rate = reference.rate()
    wait = ", ".join(f"{k}={os.environ[k]}" for k in runtime.POLICY_KEYS if k in os.environ)
    print(
        f"device {device} ({runtime.cpu_name()}), torch {torch.__version__}, {torch.get_num_threads()} CPU "
        f"threads, {wait}; dense fp32 rate {rate / 1e9:.0f} GFLOP/s; "
        f"load average {os.getloadavg()[0]:.2f}"
    )
    for width in (ModelConfig().width, 1.0):  # the CPU profile's and the paper's
        torch.manual_seed(0)
        critic = Critic(ModelConfig(width=width)).to(device).eval()
        params = sum(p.numel() for p in critic.parameters()) / 1e6
        seconds = time_per_frame(critic, images, device, args.frames, warmup=10)
        fps = throughput(critic, images, device, args.batch)
        predict_labels(critic, images[:65], 64, device)  # the evaluate stage's batched path runs too
        flops = pair_flops(critic, device)
        print(
            f"width {width:<5g} ({params:5.2f} M params, {flops / 1e9:.3f} GFLOP/pair): "
            f"batch 1 {seconds.mean() * 1e3:6.2f} ms/frame mean, {np.median(seconds) * 1e3:6.2f} median "
            f"({1 / seconds.mean():6.1f} frames/s, bound {flops / rate * 1e3:.2f} ms, "
            f"{np.median(seconds) * rate / flops:.1f}x it); "
            f"batch {args.batch}: {fps:8.1f} pairs/s ({fps * flops / rate:.1%} of the rate)",
            flush=True,
        )


def pair_flops(critic, device) -> float:
    """FLOPs of one pair's pose forward pass, counted at batch 8."""
    import torch
    from torch.utils.flop_counter import FlopCounterMode

    x = torch.zeros(8, 2, 96, 128, device=device)
    with torch.inference_mode(), FlopCounterMode(display=False) as counter:
        critic(x, heads="pose")
    return counter.get_total_flops() / 8


def main() -> None:
    args = parse_args()
    if len(args.policies) > 1 or args.rounds > 1:
        compare(args)
    else:
        measure(args)


if __name__ == "__main__":
    main()
