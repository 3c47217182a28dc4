"""Inference speed of the pose network, as the evaluate stage measures it.

Prints, for the CPU profile's width (0.125) and the paper's (1.0): per-frame time at batch 1 (mean
and median ms, after warm-up; synchronised on CUDA) and throughput at batch 256 (pairs/s), each
beside the FLOPs of one pair's forward pass (counted by torch.utils.flop_counter) and the fraction
of the machine's dense fp32 rate (bench_train's matmul and convolution reference, measured in the
same run) that it reaches; "bound" is the batch-1 time that rate would allow.

    python bench/bench_evaluate.py [--device cpu|cuda] [--frames 100]
"""

from __future__ import annotations

import argparse

import numpy as np
import torch
from bench_train import Reference  # noqa: E402  (a script beside this one: python bench/bench_evaluate.py)
from torch.utils.flop_counter import FlopCounterMode

from wganvo.config import ModelConfig
from wganvo.evaluation.evaluate import predict_labels, throughput, time_per_frame
from wganvo.models import Critic


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--device", default="cuda" if torch.cuda.is_available() else "cpu")
    parser.add_argument("--frames", type=int, default=100)
    parser.add_argument("--batch", type=int, default=256)
    args = parser.parse_args()
    device = torch.device(args.device)
    images = np.random.default_rng(0).integers(0, 255, (300, 96, 128), dtype=np.uint8)
    reference = Reference(device)
    reference.measure(3)
    rate = reference.rate()
    print(f"device {device}, torch {torch.__version__}, {torch.get_num_threads()} CPU threads; "
          f"dense fp32 rate {rate / 1e9:.0f} GFLOP/s")  # fmt: skip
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
            f"batch {args.batch}: {fps:8.1f} pairs/s ({fps * flops / rate:.1%} of the rate)"
        )


@torch.inference_mode()
def pair_flops(critic: Critic, device: torch.device) -> float:
    """FLOPs of one pair's pose forward pass, counted at batch 8."""
    x = torch.zeros(8, 2, 96, 128, device=device)
    with FlopCounterMode(display=False) as counter:
        critic(x, heads="pose")
    return counter.get_total_flops() / 8


if __name__ == "__main__":
    main()
