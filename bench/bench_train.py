"""Training speed: is the memory-mapped input pipeline a bottleneck, and how fast does each step run?

    python bench/bench_train.py [--params params.yaml] [--frames data/frames] [--steps 30]

1. The same training step (pose regression, and a WGAN-GP critic step) fed from the memory-mapped
   PairDataset (gather + host-to-device copy every step, as training runs) and fed from batches
   already on the device; prints both times and their ratio (the aim: within 10%).
2. Iterations per second of the profile in --params: pretrain (n_critic critic steps and one
   generator step), finetune pose steps (wganvo / only_vo) and simultaneous steps.

Without --frames (or when it holds no tables), a temporary set of 4 random sequences x 150 frames
(and mirrors) is written first. Uses the model and train sections of --params (width, batch,
device, channels_last, bf16, prefetch).
"""

from __future__ import annotations

import argparse
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
import torch

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from wganvo.config import load_section  # noqa: E402
from wganvo.data.frames import write_frames  # noqa: E402
from wganvo.data.pairs import BatchSampler, PairDataset  # noqa: E402
from wganvo.models import Critic, Generator  # noqa: E402
from wganvo.models.critic import images_to_input  # noqa: E402
from wganvo.training.device import prepare_module, resolve_device, to_device  # noqa: E402
from wganvo.training.feed import Batch, Feed, batch_to_device  # noqa: E402
from wganvo.training.steps import (  # noqa: E402
    PoseObjective,
    StepModules,
    critic_step,
    generator_step,
    pose_step,
    simultaneous_step,
)


def random_tables(folder: Path, sequences: int = 4, frames: int = 150) -> list[Path]:
    import cv2

    rng = np.random.default_rng(0)
    K = np.array([[184.0, 0, 63.5], [0, 184.0, 47.5], [0, 0, 1]])
    paths = []
    for s in range(sequences):
        images = np.stack(
            [cv2.GaussianBlur(rng.integers(0, 256, (96, 128), dtype=np.uint8), (5, 5), 0) for _ in range(frames)]
        )
        poses = np.tile(np.eye(4), (frames, 1, 1))
        poses[:, 2, 3] = np.arange(frames) * 1.2
        for name, imgs in ((f"{s:02d}", images), (f"{s:02d}m", images[:, :, ::-1])):
            path = folder / f"{name}.arrow"
            write_frames(path, sequence=f"{s:02d}", images=np.ascontiguousarray(imgs), K=K, native_size=(128, 96),
                         crop_box=(0, 0, 128, 96), poses=poses, mirrored=name.endswith("m"))  # fmt: skip
            paths.append(path)
    return paths


def timed(fn, steps: int, device: torch.device) -> float:
    """Seconds per call of fn, after two warm-up calls."""
    for _ in range(2):
        fn()
    if device.type == "cuda":
        torch.cuda.synchronize()
    t0 = time.perf_counter()
    for _ in range(steps):
        fn()
    if device.type == "cuda":
        torch.cuda.synchronize()
    return (time.perf_counter() - t0) / steps


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--params", default="params.yaml")
    ap.add_argument("--frames", default="data/frames")
    ap.add_argument("--steps", type=int, default=30)
    args = ap.parse_args()
    model_cfg = load_section("model", args.params)
    train = load_section("train", args.params)
    pretrain = load_section("pretrain", args.params)
    finetune = load_section("finetune", args.params)
    device = resolve_device(train.device)
    if train.threads > 0:
        torch.set_num_threads(train.threads)

    tmp = None
    tables = sorted(Path(args.frames).glob("*.arrow")) if Path(args.frames).is_dir() else []
    if not tables:
        tmp = tempfile.TemporaryDirectory()
        tables = random_tables(Path(tmp.name))
    dataset = PairDataset(tables)
    print(f"device {device}, torch threads {torch.get_num_threads()}, width {model_cfg.width}, batch {train.batch}, "
          f"{len(dataset)} pairs from {len(tables)} tables ({'random' if tmp else args.frames})")  # fmt: skip

    torch.manual_seed(0)
    critic = prepare_module(Critic(model_cfg), device, train)
    generator = prepare_module(Generator(model_cfg), device, train)
    m = StepModules(
        critic=critic,
        critic_plain=critic,
        generator=generator,
        opt_critic=torch.optim.Adam(critic.value_parameters(), lr=1e-4, betas=(0.0, 0.9)),
        opt_generator=torch.optim.Adam(generator.parameters(), lr=1e-4, betas=(0.0, 0.9)),
        opt_pose=torch.optim.Adam(critic.pose_parameters(), lr=1e-4),
        z_dim=model_cfg.z_dim,
        device=device,
        bf16=train.bf16,
        channels_last=train.channels_last,
    )
    objective = PoseObjective("L_beta", finetune.beta)
    feed = Feed(dataset, BatchSampler(len(dataset), train.batch, 0), device, train.channels_last, train.prefetch)
    # The same kind of batches, as tensors already in (device) memory: uint8 images like the
    # tables', converted to [-1, 1] inside the step exactly as the memory-mapped path does.
    sampler = BatchSampler(len(dataset), train.batch, 1)
    resident = []
    for _ in range(8):
        pb = dataset.batch(next(sampler))
        images = to_device(torch.from_numpy(pb.images), device, train.channels_last)
        resident.append((images, batch_to_device(pb, device, train.channels_last)))
    k = [0]

    def from_memory() -> Batch:
        k[0] = (k[0] + 1) % len(resident)
        images, b = resident[k[0]]
        return Batch(x=images_to_input(images), t=b.t, q=b.q, K=b.K, points=b.points, mask=b.mask)

    print("\n1. input pipeline: the same step fed from the memory map vs from tensors in memory")
    rounds = 5
    for name, step in (
        ("pose step", lambda b: pose_step(m, b, objective)),
        ("critic step (WGAN-GP)", lambda b: critic_step(m, b, pretrain.gp_lambda)),
    ):
        n = max(3, (args.steps if name == "pose step" else args.steps // 3) // rounds)
        mapped, memory = [], []
        for _ in range(rounds):  # interleaved, so both see the same machine load
            mapped.append(timed(lambda step=step: step(feed.next_batch()), n, device))
            memory.append(timed(lambda step=step: step(from_memory()), n, device))
        gather = timed(lambda: feed.next_batch(), args.steps, device)
        a, b = float(np.median(mapped)), float(np.median(memory))
        print(f"   {name:22s} memory-mapped {a * 1e3:7.1f} ms   in memory {b * 1e3:7.1f} ms   "
              f"ratio {a / b:.3f}   (gather + copy + convert alone {gather * 1e3:.2f} ms)")  # fmt: skip

    print("\n2. iterations per second of this profile")
    share = train.batch

    def gan_iteration():
        for _ in range(pretrain.n_critic):
            critic_step(m, feed.next_batch(), pretrain.gp_lambda)
        generator_step(m, share)

    it = 1 / timed(gan_iteration, max(3, args.steps // 10), device)
    print(f"   pretrain        {it:8.2f} it/s  ({pretrain.iterations} iterations: {pretrain.iterations / it:6.0f} s)")
    it = 1 / timed(lambda: pose_step(m, feed.next_batch(), objective), args.steps, device)
    n_wganvo, n_vo = finetune.iterations["wganvo_L_beta"], finetune.iterations["only_vo_L_beta"]
    print(f"   finetune pose   {it:8.2f} it/s  (wganvo_L_beta {n_wganvo}: {n_wganvo / it:6.0f} s, "
          f"only_vo_L_beta {n_vo}: {n_vo / it:6.0f} s)")  # fmt: skip
    count = [0]

    def simultaneous():
        count[0] += 1
        simultaneous_step(m, feed.next_batch(), objective, pretrain.gp_lambda)
        if count[0] % pretrain.n_critic == 0:
            generator_step(m, share)

    it = 1 / timed(simultaneous, max(5, args.steps // 3), device)
    n = finetune.iterations["simultaneous_L_beta"]
    print(f"   simultaneous    {it:8.2f} it/s  ({n} iterations: {n / it:6.0f} s)")
    feed.close()
    if tmp is not None:
        tmp.cleanup()


if __name__ == "__main__":
    main()
