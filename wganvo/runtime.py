"""The process before torch: how its CPU threads wait, which kernels they may use, how many cores it has.

Every command that loads torch calls `prepare(portable, threads)` first; it refuses to run once
torch is imported, because torch's libraries read their environment once, when they load.

Wait policy. torch's CPU kernels run in OpenMP parallel regions (GNU libgomp in the pip wheels;
MKL's GEMMs too). Between regions, libgomp's idle threads spin by default, up to GOMP_SPINCOUNT =
300k rounds of a pause loop: milliseconds on current x86 cores. A narrow-network step is hundreds of
short regions, so on a machine where anything else runs (another stage, a `dvc exp run --queue`
worker, the test suite) a spinning thread holds its core while the thread it waits for is
descheduled, for up to a scheduler slice per region (bench/bench_train.py and bench/bench_evaluate.py
measure both policies). `prepare` makes idle threads sleep (OMP_WAIT_POLICY=PASSIVE) unless the user
chose a policy (OMP_WAIT_POLICY or GOMP_SPINCOUNT set). The policy changes how threads wait, never
how work is split: results are bitwise the same.

Portable numerics. On one machine, with the same thread count, a run is bitwise reproducible (same
seed, same weights; tests/training). Across CPUs it need not be: oneDNN (convolutions) and MKL
(matrix products) pick their kernels by the instruction set, the caches and the thread count, and
another kernel sums in another order, so the last bits differ. Measured on the tiny test world,
after 10 WGAN-GP iterations: capping oneDNN at AVX2 moves weights by up to 2.4e-4, MKL's AVX2 path by
2.3e-4, one thread instead of two by 2.3e-4; capping at AVX-512 without bf16/AMX changes nothing.
GAN training amplifies such differences (README: Reproducibility). `train.portable: true` pins both
libraries to their AVX2 code paths (MKL's conditional numerical reproducibility, oneDNN's ISA cap)
and the thread count, so that every x86 CPU with AVX2 computes the same bits, at some speed.

Cores. `os.cpu_count()` counts the machine's cores, not the ones a process is allowed: a container
limited to 2 CPUs (cgroup `cpu.max`) or a process pinned with `taskset` still sees all of them, and a
pool of one worker per counted core then oversubscribes the allowed ones many times over.
`available_cores()` takes the smallest of the affinity mask and the cgroup v2 / v1 quota;
`cpu_name()` names the processor, for the benchmarks' figures.

This module imports nothing heavy (no torch, no numpy), so that it can run first.
"""

from __future__ import annotations

import math
import os
import platform
import sys
from pathlib import Path

POLICY_KEYS = ("OMP_WAIT_POLICY", "GOMP_SPINCOUNT")
PORTABLE_ENV = {"MKL_CBWR": "AVX2,STRICT", "ONEDNN_MAX_CPU_ISA": "AVX2"}
PORTABLE_THREADS = 2

_prepared: bool | None = None  # the `portable` of the call that prepared this process before torch loaded


def prepare(portable: bool = False, threads: int = 0) -> int:
    """Set the process up for torch: threads that sleep when idle and, when `portable`, the pinned
    kernels (module docstring). Returns the torch thread count to use (0: torch's default;
    `PORTABLE_THREADS` when portable and none asked for). A user's own OMP_WAIT_POLICY /
    GOMP_SPINCOUNT / MKL_CBWR / ONEDNN_MAX_CPU_ISA are kept.

    Raises RuntimeError once torch is imported, unless this process was prepared the same way
    before torch loaded (a command run inside a process that is set up already, as the tests do).
    """
    global _prepared
    if "torch" in sys.modules:
        if _prepared is None or _prepared != portable:
            raise RuntimeError(
                "wganvo.runtime.prepare must run before torch is imported "
                "(OpenMP, MKL and oneDNN read their settings once, when torch loads)"
            )
    else:
        if not any(k in os.environ for k in POLICY_KEYS):
            os.environ["OMP_WAIT_POLICY"] = "PASSIVE"
        if portable:
            for key, value in PORTABLE_ENV.items():
                os.environ.setdefault(key, value)
        _prepared = portable
    return (threads or PORTABLE_THREADS) if portable else threads


def _cgroup_quota() -> float | None:
    """CPUs allowed by the cgroup quota (v2 `cpu.max`, else v1 `cpu.cfs_quota_us`), None if unlimited."""
    try:
        quota, period = Path("/sys/fs/cgroup/cpu.max").read_text().split()[:2]
        if quota != "max":
            return int(quota) / int(period)
    except (OSError, ValueError):
        pass
    try:
        quota_us = int(Path("/sys/fs/cgroup/cpu/cpu.cfs_quota_us").read_text())
        period_us = int(Path("/sys/fs/cgroup/cpu/cpu.cfs_period_us").read_text())
        if quota_us > 0 and period_us > 0:
            return quota_us / period_us
    except (OSError, ValueError):
        pass
    return None


def available_cores() -> int:
    """Cores this process may run on: min(affinity mask, cgroup quota rounded up), at least 1."""
    try:
        n = len(os.sched_getaffinity(0))
    except (AttributeError, OSError):
        n = os.cpu_count() or 1
    quota = _cgroup_quota()
    if quota is not None:
        n = min(n, max(1, math.ceil(quota)))
    return max(1, n)


def resolve_workers(workers: int) -> int:
    """Thread/process count of a `workers` param: 0 = one per available core."""
    return workers if workers > 0 else available_cores()


def cpu_name() -> str:
    """The processor's model name (/proc/cpuinfo), else what the platform reports."""
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or "unknown CPU"
