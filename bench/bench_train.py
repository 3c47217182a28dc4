"""Training speed against the machine's own dense rate: how near the hardware's limit does each step run?

    python bench/bench_train.py [--params params.yaml] [--frames data/frames] [--rounds 5] [--seconds 1.5]
                                [--config KEY=VALUE,...] ... [--only pretrain,pose,simultaneous] [--pipeline]

For every iteration kind of the profile in --params (model, train, pretrain and finetune sections, read
with `wganvo.config.load_params`), run through the training's own iteration functions (wganvo.training.kinds):

    pretrain      wgan_gp_iteration: n_critic critic steps (each with the gradient penalty's double
                  backward), then a generator step
    pose          pose_iteration: one supervised step (wganvo_L_beta and only_vo_L_beta train the same)
    simultaneous  simultaneous_iteration: one critic step on L_WGAN-GP + L_pose, a generator step every
                  n_critic-th

it prints iterations/s (wall, and the process's CPU seconds per iteration beside it: the machine may be
shared), the FLOPs of one iteration (counted by torch.utils.flop_counter.FlopCounterMode, the double
backward included; a simultaneous iteration is the mean over n_critic of them), the GFLOP/s they make,
and that as a fraction of the machine's dense rate measured in the same rounds: the best of a 2048^3
fp32 matmul and a large 5x5 stride-2 convolution (the paper-width critic's second layer, batch 32),
each on all the CPUs this process may use. Everything is timed in interleaved rounds (reference,
config A, config B, ..., then again) and the medians are printed, so contention hits all alike.

Each --config is a set of train.* overrides (e.g. `--config threads=1 --config threads=2,channels_last=true`);
without one, the params as they are. --pipeline adds, per kind, the same iteration fed from batches
already in memory: the input pipeline's share. Without --frames (or when it holds no tables), a
temporary set of 4 random sequences x 150 frames (and mirrors) is written first. Set
ONEDNN_MAX_CPU_ISA=AVX512_CORE ATEN_CPU_CAPABILITY=avx512 to emulate a CPU without bf16 instructions.

--levers today,1-thread,ddp-2x1,2-runs-x1,bf16,compile,2-runs-x1-bf16,fused-adam,2-runs-x1-fused,channels-last,
2-runs-x1-cl,2-runs-x1-cl-fused compares
ways of using the machine instead: each lever runs as worker processes of this script (fresh
interpreters, so thread counts and OMP_NUM_THREADS hold from the start), in interleaved rounds: today's
set-up (one process, train.threads of params, 0 = one thread per core), one thread, one run as two DDP
processes of one thread (torchrun, gloo, the batch split in two: train.processes: 2), two independent
runs at once of one thread each, bf16 autocast, torch.compile, Adam's fused kernel (train.fused_adam:
the last bits differ), NHWC convolutions (train.channels_last), and those combined. Per kind it prints
the it/s of one run, of all the lever's runs together, that against today's, training runs per hour of
the profile's iterations, and the CPU time per iteration of one process; then the wall time of the
whole profile's training work (every fold x seed) under each lever, against today's: the figure that
says whether a lever pays for the run. The runs of a lever start timing together (a file barrier).
"""

from __future__ import annotations

import argparse
import contextlib
import json
import os
import statistics
import subprocess
import sys
import tempfile
import time
from dataclasses import dataclass
from pathlib import Path

from wganvo import runtime

runtime.prepare()  # before torch loads, as the training commands set the process up

# isort: split
import numpy as np  # noqa: E402
import torch  # noqa: E402
from torch.utils.flop_counter import FlopCounterMode  # noqa: E402

from wganvo.config import Params, TrainConfig, load_params, replace  # noqa: E402
from wganvo.data.frames import write_frames  # noqa: E402
from wganvo.data.pairs import BatchSampler, PairDataset  # noqa: E402
from wganvo.device import check_switches, native_bf16, resolve_device  # noqa: E402
from wganvo.models.critic import images_to_input  # noqa: E402
from wganvo.runs import parse_run  # noqa: E402
from wganvo.runtime import available_cores, cpu_name  # noqa: E402
from wganvo.training.distributed import DistContext  # noqa: E402
from wganvo.training.feed import Batch, Feed, batch_to_device  # noqa: E402
from wganvo.training.job import PRETRAIN, Outputs, TrainData, TrainJob  # noqa: E402
from wganvo.training.kinds import RunKind, run_kind_for  # noqa: E402
from wganvo.training.scaffold import step_modules  # noqa: E402
from wganvo.training.steps import StepModules  # noqa: E402

KINDS = {"pretrain": PRETRAIN, "pose": "only_vo_L_beta", "simultaneous": "simultaneous_L_beta"}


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
            write_frames(
                path,
                sequence=f"{s:02d}",
                images=np.ascontiguousarray(imgs),
                K=K,
                native_size=(128, 96),
                crop_box=(0, 0, 128, 96),
                poses=poses,
                mirrored=name.endswith("m"),
            )
            paths.append(path)
    return paths


class ResidentFeed:
    """A Feed stand-in cycling through a few batches already on the device (uint8, converted per call
    exactly as the memory-mapped path converts them): the same iteration without the input pipeline."""

    def __init__(self, feed: Feed, n: int = 8):
        pbs = [feed.dataset.batch(next(feed.sampler)) for _ in range(n)]
        self.batches = [batch_to_device(pb, feed.device, feed.channels_last) for pb in pbs]
        self.images = [torch.from_numpy(pb.images).to(feed.device) for pb in pbs]
        if feed.channels_last:
            self.images = [i.contiguous(memory_format=torch.channels_last) for i in self.images]
        self.k = 0

    def next_batch(self) -> Batch:
        self.k = (self.k + 1) % len(self.batches)
        b = self.batches[self.k]
        return Batch(x=images_to_input(self.images[self.k]), t=b.t, q=b.q, K=b.K, points=b.points, mask=b.mask)


@dataclass
class Runner:
    """One iteration kind under one config: the run kind's modules, its StepModules and a feed."""

    train: TrainConfig
    kind: RunKind
    m: StepModules
    feed: Feed
    step: int = 0

    def threads(self) -> contextlib.AbstractContextManager:
        return _threads(self.train.threads or DEFAULT_THREADS)

    def iterate(self, feed=None) -> None:
        self.step += 1
        out = self.kind.iteration(self.step, self.m, feed or self.feed)
        for v in out.values():  # the loop checks losses in batches; a host read here ends the step's work
            v.item()


DEFAULT_THREADS = torch.get_num_threads()


@contextlib.contextmanager
def _threads(n: int):
    before = torch.get_num_threads()
    torch.set_num_threads(n)
    try:
        yield
    finally:
        torch.set_num_threads(before)


def build(
    params: Params,
    train: TrainConfig,
    kind: str,
    dataset: PairDataset,
    frames: Path,
    tmp: Path,
    ctx: DistContext | None = None,
) -> Runner:
    run = KINDS[kind]
    job = TrainJob(
        fold="99",
        run=run,
        data=TrainData(frames, None, ("99",)),
        out=Outputs(tmp / "model.pt", tmp / "ckpt"),
        model=params.model,
        train=train,
        pretrain=params.pretrain,
        finetune=params.finetune,
        tracking=params.tracking,
    )
    if ctx is None:
        ctx = DistContext(rank=0, world_size=1, local_rank=0, device=resolve_device(train.device))
    check_switches(train, ctx.device)
    torch.manual_seed(train.seed)
    kind = run_kind_for(job)(job, ctx)
    kind.start_fresh(dataset)
    sampler = BatchSampler(len(dataset), train.batch, train.seed, ctx.rank, ctx.world_size)
    feed = Feed(dataset, sampler, ctx.device, train.channels_last, train.prefetch)
    return Runner(train, kind, step_modules(kind, ctx, train, params.model.z_dim), feed)


def timed(fn, n: int) -> tuple[float, float]:
    """(wall, CPU) seconds per call of fn over n calls."""
    w0, c0 = time.perf_counter(), time.process_time()
    for _ in range(n):
        fn()
    return (time.perf_counter() - w0) / n, (time.process_time() - c0) / n


class _NoModules:
    """FlopCounterMode's per-module tracker, replaced by one that counts everything as 'Global': its
    backward hooks break autograd.grad on a leaf, which the gradient penalty is."""

    parents = frozenset({"Global"})

    def __enter__(self):
        return self

    def __exit__(self, *args):
        return None


def count_flops(runner: Runner, kind: str, n_critic: int) -> float:
    n = n_critic if kind == "simultaneous" else 1  # a generator step every n_critic-th
    counter = FlopCounterMode(display=False)
    counter.mod_tracker = _NoModules()
    with counter:
        for _ in range(n):
            runner.iterate()
    return counter.get_total_flops() / n


class Reference:
    """The machine's dense fp32 rate: a large matmul and a large convolution on all its CPUs."""

    def __init__(self, device: torch.device):
        self.device = device
        self.threads = len(os.sched_getaffinity(0)) if device.type == "cpu" else DEFAULT_THREADS
        g = torch.Generator().manual_seed(0)
        self.a = torch.randn(2048, 2048, generator=g).to(device)
        self.b = torch.randn(2048, 2048, generator=g).to(device)
        self.x = torch.randn(32, 64, 48, 64, generator=g).to(device)
        self.w = torch.randn(128, 64, 5, 5, generator=g).to(device)
        self.mm_flops = 2 * 2048**3
        self.conv_flops = 2 * 32 * 128 * 24 * 32 * 64 * 25
        self.rates: dict[str, list[float]] = {"matmul": [], "conv": []}
        self.measure(1)  # warm-up: oneDNN builds its kernels

    def _sync(self) -> None:
        if self.device.type == "cuda":
            torch.cuda.synchronize()

    @torch.inference_mode()
    def measure(self, n: int = 3) -> None:
        with _threads(self.threads):
            for name, fn, flops in (
                ("matmul", lambda: torch.mm(self.a, self.b), self.mm_flops),
                ("conv", lambda: torch.nn.functional.conv2d(self.x, self.w, stride=2, padding=2), self.conv_flops),
            ):
                fn()
                self._sync()
                wall, _ = timed(lambda fn=fn: (fn(), self._sync()), n)
                self.rates[name].append(flops / wall)

    def rate(self) -> float:
        return max(statistics.median(v) for v in self.rates.values())


def parse_config(text: str) -> dict[str, object]:
    out: dict[str, object] = {}
    for item in filter(None, text.split(",")):
        key, _, value = item.partition("=")
        key = key.strip().removeprefix("train.")
        low = value.strip().lower()
        out[key] = low == "true" if low in ("true", "false") else int(value) if value.strip().isdigit() else value
    return out


@dataclass(frozen=True)
class Lever:
    """A way to run training on the machine: `runs` independent training runs at once, each of
    `processes` DDP processes (torchrun, gloo) of `threads` torch threads, with train.* `config`."""

    name: str
    runs: int = 1
    processes: int = 1
    threads: int = 0  # 0: torch's default (one per available core), as params.yaml's train.threads: 0
    config: str = ""


LEVERS = {
    "today": Lever("today"),
    "1-thread": Lever("1-thread", threads=1),
    "ddp-2x1": Lever("ddp-2x1", processes=2, threads=1),
    "2-runs-x1": Lever("2-runs-x1", runs=2, threads=1),
    "bf16": Lever("bf16", config="bf16=true"),
    "compile": Lever("compile", config="compile=true"),
    "2-runs-x1-bf16": Lever("2-runs-x1-bf16", runs=2, threads=1, config="bf16=true"),
    "fused-adam": Lever("fused-adam", config="fused_adam=true"),
    "2-runs-x1-fused": Lever("2-runs-x1-fused", runs=2, threads=1, config="fused_adam=true"),
    "channels-last": Lever("channels-last", config="channels_last=true"),
    "2-runs-x1-cl": Lever("2-runs-x1-cl", runs=2, threads=1, config="channels_last=true"),
    "2-runs-x1-cl-fused": Lever("2-runs-x1-cl-fused", runs=2, threads=1, config="channels_last=true,fused_adam=true"),
}


def run_iterations(params: Params, kind: str) -> int:
    """Iterations of one training run of `kind` in the profile."""
    if kind == "pretrain":
        return params.pretrain.iterations
    return params.finetune.iterations[KINDS[kind]]


def profile_work(params: Params) -> dict[str, int]:
    """Training iterations of each kind in the whole profile (every fold x seed): one GAN
    pretraining per fold and seed when a wganvo run needs it, the pose steps of the non-adversarial
    runs (L_p's timed as L_beta's), the simultaneous runs' steps."""
    specs = [parse_run(r) for r in params.runs]
    n = len(params.folds) * len(params.seeds)
    return {
        "pretrain": n * params.pretrain.iterations * any(s.needs_pretrain for s in specs),
        "pose": n * sum(params.finetune.iterations[s.name] for s in specs if not s.adversarial),
        "simultaneous": n * sum(params.finetune.iterations[s.name] for s in specs if s.adversarial),
    }


def worker(args) -> None:
    """One process of one lever: build each kind, warm it up, wait for the peers (other runs or ranks),
    time it for about --seconds and write {kind: iterations/s} to --out (rank 0)."""
    from wganvo.training.distributed import init_distributed

    params = load_params(args.params)
    train = replace(params.train, **parse_config(args.config[0] if args.config else ""))
    ctx = init_distributed(train.device)
    if train.threads:
        torch.set_num_threads(train.threads)
    dataset = PairDataset(sorted(Path(args.frames).glob("*.arrow")))
    out: dict[str, float] = {}
    with tempfile.TemporaryDirectory() as tmp:
        for kind in [k for k in args.only.split(",") if k]:
            r = build(params, train, kind, dataset, Path(args.frames), Path(tmp) / kind, ctx)
            n_critic = params.pretrain.n_critic if kind == "simultaneous" else 1
            for _ in range(2 * n_critic):  # compiles, builds oneDNN kernels
                r.iterate()
            wall, _ = timed(r.iterate, n_critic)
            n = max(n_critic, round(args.seconds / wall / n_critic) * n_critic)
            if ctx.distributed:  # every rank runs the same n
                t = torch.tensor([n])
                torch.distributed.broadcast(t, 0)
                n = int(t)
            _barrier(Path(args.ready), f"{kind}-{os.getpid()}", args.peers, ctx)
            wall, cpu = timed(r.iterate, n)
            out[kind] = 1 / wall
            out[f"{kind}.cpu"] = cpu  # this process's CPU seconds per iteration
            r.feed.close()
    if ctx.is_main:
        Path(args.out).write_text(json.dumps(out))
    if ctx.distributed:
        torch.distributed.destroy_process_group()


def _barrier(folder: Path, name: str, peers: int, ctx: DistContext) -> None:
    """Wait until `peers` processes (independent runs) have each marked `name`'s kind ready."""
    if ctx.distributed:
        torch.distributed.barrier()
    if peers > 1 and ctx.is_main:
        (folder / name).touch()
        kind = name.split("-")[0]
        while len(list(folder.glob(f"{kind}-*"))) < peers:
            time.sleep(0.01)


def launch(lever: Lever, args, frames: Path, rounds_dir: Path) -> list[dict[str, float]]:
    """Run `lever` once: its runs at once, each a worker (under torchrun when processes > 1)."""
    ready = rounds_dir / "ready"
    ready.mkdir(parents=True, exist_ok=True)
    for f in ready.iterdir():
        f.unlink()
    env = {**os.environ}
    if lever.threads:
        env["OMP_NUM_THREADS"] = str(lever.threads)
    config = ",".join(filter(None, [lever.config, f"threads={lever.threads}" if lever.threads else ""]))
    procs, outs = [], []
    for i in range(lever.runs):
        out = rounds_dir / f"{lever.name}-{i}.json"
        out.unlink(missing_ok=True)
        script = [
            str(Path(__file__).resolve()),
            "--worker",
            "--params",
            args.params,
            "--frames",
            str(frames),
            "--only",
            args.only,
            "--seconds",
            str(args.seconds),
            "--ready",
            str(ready),
            "--peers",
            str(lever.runs),
            "--out",
            str(out),
            "--config",
            config,
        ]
        if lever.processes > 1:
            port = 29500 + 17 * i + os.getpid() % 1000
            cmd = [
                sys.executable,
                "-m",
                "torch.distributed.run",
                "--nnodes",
                "1",
                "--nproc-per-node",
                str(lever.processes),
                "--master-port",
                str(port),
                *script,
            ]
        else:
            cmd = [sys.executable, *script]
        procs.append(subprocess.Popen(cmd, env=env, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True))
        outs.append(out)
    for proc in procs:
        _, err = proc.communicate()
        if proc.returncode:
            raise SystemExit(f"bench_train: lever {lever.name} failed:\n{err[-3000:]}")
    return [json.loads(o.read_text()) for o in outs]


def compare_levers(args) -> None:
    """Today's set-up against each lever, in interleaved rounds (every lever once per round)."""
    params = load_params(args.params)
    kinds = [k for k in args.only.split(",") if k]
    names = [n for n in args.levers.split(",") if n]
    unknown = [n for n in names if n not in LEVERS]
    if unknown:
        raise SystemExit(f"bench_train: unknown lever(s) {unknown}; known: {', '.join(LEVERS)}")
    if "today" not in names:
        names.insert(0, "today")
    tmp = tempfile.TemporaryDirectory()
    frames = Path(args.frames)
    tables = sorted(frames.glob("*.arrow")) if frames.is_dir() else []
    source = str(frames)
    if not tables:
        random_tables(Path(tmp.name))
        frames, source = Path(tmp.name), "random"
        tables = sorted(frames.glob("*.arrow"))
    cores = available_cores()
    print(
        f"{cpu_name()}, {cores} available cores, torch {torch.__version__}, ATen "
        f"{torch.backends.cpu.get_cpu_capability()}, native bf16 {native_bf16(torch.device('cpu'))}; width "
        f"{params.model.width}, batch {params.train.batch}, n_critic {params.pretrain.n_critic}; "
        f"{len(tables)} tables ({source}); OMP_WAIT_POLICY {os.environ.get('OMP_WAIT_POLICY', '-')}; "
        f"{args.rounds} interleaved rounds of {', '.join(names)}, about {args.seconds} s per kind"
    )
    results: dict[str, list[list[dict[str, float]]]] = {n: [] for n in names}
    for r in range(args.rounds):
        for name in names:
            w0 = time.perf_counter()
            runs = launch(LEVERS[name], args, frames, Path(tmp.name) / "rounds")
            results[name].append(runs)
            got = ", ".join(f"{k} {sum(run[k] for run in runs):.3f}" for k in kinds)
            print(f"  round {r + 1} {name} ({time.perf_counter() - w0:.0f} s): it/s of all its runs: {got}", flush=True)

    def rate(name: str, kind: str) -> tuple[float, float, float]:
        """(median it/s of one run, median iterations/s of all the lever's runs together, median CPU
        seconds per iteration of one process)."""
        one = statistics.median(statistics.mean(run[kind] for run in rnd) for rnd in results[name])
        together = statistics.median(sum(run[kind] for run in rnd) for rnd in results[name])
        cpu = statistics.median(statistics.mean(run[f"{kind}.cpu"] for run in rnd) for rnd in results[name])
        return one, together, cpu

    print(
        f"{'lever':16s} {'kind':13s} {'runs':>4s} {'procs':>5s} {'threads':>7s} {'it/s run':>9s} "
        f"{'it/s all':>9s} {'x today':>7s} {'runs/h':>7s} {'cpu ms/it':>9s}"
    )
    for kind in kinds:
        base = rate("today", kind)[1]
        for name in names:
            lv = LEVERS[name]
            one, together, cpu = rate(name, kind)
            per_hour = 3600 * together / run_iterations(params, kind)
            print(
                f"{name:16s} {kind:13s} {lv.runs:4d} {lv.processes:5d} {lv.threads or cores:7d} {one:9.2f} "
                f"{together:9.2f} {together / base:7.2f} {per_hour:7.2f} {cpu * 1e3:9.1f}"
            )
    print(
        "it/s run: iterations/s of one training run; it/s all: of all the lever's runs together on the "
        f"{cores} cores; runs/h: training runs of the profile's iterations per hour (training only); cpu ms/it: "
        "CPU time of one process (rank 0) per iteration"
    )
    work = profile_work(params)
    if set(kinds) == set(work):
        print(
            f"the profile's training ({len(params.folds)} folds x {len(params.seeds)} seeds: "
            + ", ".join(f"{n} {k}" for k, n in work.items())
            + " iterations; wall at each kind's it/s all, start-up and the runs' pairing left out):"
        )
        base = sum(n / rate("today", k)[1] for k, n in work.items() if n)
        for name in names:
            wall = sum(n / rate(name, k)[1] for k, n in work.items() if n)
            print(f"  {name:20s} {wall / 60:6.1f} min  {base / wall:5.2f}x today")
    tmp.cleanup()


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--params", default="params.yaml")
    ap.add_argument("--frames", default="data/frames")
    ap.add_argument("--rounds", type=int, default=5)
    ap.add_argument("--seconds", type=float, default=1.5, help="about this long per measurement")
    ap.add_argument("--config", action="append", default=[], help="train.* overrides, KEY=VALUE,...")
    ap.add_argument("--only", default=",".join(KINDS), help="iteration kinds, comma-separated")
    ap.add_argument("--pipeline", action="store_true", help="also time each kind fed from memory")
    ap.add_argument("--levers", default=None, help=f"compare today's set-up with these: {','.join(LEVERS)}")
    ap.add_argument("--worker", action="store_true", help=argparse.SUPPRESS)
    ap.add_argument("--ready", help=argparse.SUPPRESS)
    ap.add_argument("--peers", type=int, default=1, help=argparse.SUPPRESS)
    ap.add_argument("--out", help=argparse.SUPPRESS)
    args = ap.parse_args()
    if args.worker:
        return worker(args)
    if args.levers is not None:
        return compare_levers(args)
    params = load_params(args.params)
    kinds = [k for k in args.only.split(",") if k]
    configs = [parse_config(c) for c in args.config] or [{}]
    trains = [replace(params.train, **c) for c in configs]
    labels = [",".join(f"{k}={v}" for k, v in c.items()) or "params" for c in configs]

    tmp = tempfile.TemporaryDirectory()
    tables = sorted(Path(args.frames).glob("*.arrow")) if Path(args.frames).is_dir() else []
    source = args.frames
    if not tables:
        tables, source = random_tables(Path(tmp.name)), "random"
    dataset = PairDataset(tables)
    device = resolve_device(params.train.device)
    ref = Reference(device)
    name = f"{runtime.cpu_name()}, {os.cpu_count()} CPUs" if device.type == "cpu" else torch.cuda.get_device_name()
    print(
        f"device {device} ({name}), torch "
        f"{torch.__version__}, ATen {torch.backends.cpu.get_cpu_capability()}, ONEDNN_MAX_CPU_ISA "
        f"{os.environ.get('ONEDNN_MAX_CPU_ISA', '-')}; width {params.model.width}, batch {params.train.batch}, "
        f"n_critic {params.pretrain.n_critic}; {len(dataset)} pairs from {len(tables)} tables ({source}); "
        f"OMP_WAIT_POLICY {os.environ.get('OMP_WAIT_POLICY', '-')}"
    )

    runners = {}
    for label, train in zip(labels, trains, strict=True):
        for kind in kinds:
            r = build(params, train, kind, dataset, Path(tmp.name), Path(tmp.name) / f"{label}-{kind}")
            with r.threads():
                w0 = time.perf_counter()
                r.iterate()  # compiles, builds oneDNN kernels
                first = time.perf_counter() - w0
                wall, _ = timed(r.iterate, 2)
            n = max(2, round(args.seconds / wall))
            if kind == "simultaneous":
                n = max(params.pretrain.n_critic, n - n % params.pretrain.n_critic)
            runners[label, kind] = (r, n, ResidentFeed(r.feed) if args.pipeline else None, first)
    flops = {}
    for kind in kinds:  # counted in eager fp32 (the switches change the kernels, not the work)
        r = build(
            params,
            replace(params.train, compile=False, bf16=False),
            kind,
            dataset,
            Path(tmp.name),
            Path(tmp.name) / f"flops-{kind}",
        )
        flops[kind] = count_flops(r, kind, params.pretrain.n_critic)
        r.feed.close()

    times: dict[tuple[str, str, str], list[tuple[float, float]]] = {}
    for _ in range(args.rounds):
        ref.measure()
        for (label, kind), (r, n, resident, _) in runners.items():
            with r.threads():
                times.setdefault((label, kind, "feed"), []).append(timed(r.iterate, n))
                if resident is not None:
                    times.setdefault((label, kind, "memory"), []).append(timed(lambda r=r, f=resident: r.iterate(f), n))

    rate = ref.rate()
    mm, conv = (statistics.median(ref.rates[k]) / 1e9 for k in ("matmul", "conv"))
    print(
        f"machine's dense fp32 rate ({ref.threads} threads, medians of {args.rounds} rounds): matmul 2048^3 "
        f"{mm:.0f} GFLOP/s, conv 5x5/2 64->128 at 48x64 (batch 32) {conv:.0f} GFLOP/s: {rate / 1e9:.0f}"
    )
    print(
        f"{'config':34s} {'kind':13s} {'threads':>7s} {'it/s':>8s} {'wall ms':>8s} {'cpu ms':>8s} "
        f"{'GFLOP/it':>8s} {'GFLOP/s':>8s} {'of rate':>7s}  first (s)" + ("  in memory ms" if args.pipeline else "")
    )
    for (label, kind), (r, _, _, first) in runners.items():
        samples = times[label, kind, "feed"]
        wall = statistics.median(s[0] for s in samples)
        cpu = statistics.median(s[1] for s in samples)
        achieved = flops[kind] / wall
        line = (
            f"{label:34s} {kind:13s} {r.train.threads or DEFAULT_THREADS:7d} {1 / wall:8.2f} {wall * 1e3:8.1f} "
            f"{cpu * 1e3:8.1f} {flops[kind] / 1e9:8.3f} {achieved / 1e9:8.1f} {achieved / rate:7.1%}  "
            f"{first:6.1f}"
        )
        if args.pipeline:
            line += f"  {statistics.median(s[0] for s in times[label, kind, 'memory']) * 1e3:8.1f}"
        print(line)
    for r, *_ in runners.values():
        r.feed.close()
    tmp.cleanup()


if __name__ == "__main__":
    main()
