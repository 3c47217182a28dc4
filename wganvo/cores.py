"""How many CPU cores this process may really use, and thread limits that follow from it.

`os.cpu_count()` counts the machine's cores, not the ones a process is allowed: a container
limited to 2 CPUs (cgroup `cpu.max`) or a process pinned with `taskset` still sees all of them,
and a pool of one worker per counted core then oversubscribes the allowed ones many times over.
`available_cores()` takes the smallest of the affinity mask and the cgroup v2 / v1 quota.
`cpu_name()` names the processor, for the benchmarks' figures.
"""

from __future__ import annotations

import math
import os
import platform
from pathlib import Path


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
