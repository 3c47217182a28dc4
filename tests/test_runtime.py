"""The process before torch: the wait policy, the portable pins (train.portable), the core count."""

from __future__ import annotations

import os
import subprocess
import sys

from wganvo import runtime


def _run(code: str) -> str:
    env = {k: v for k, v in os.environ.items() if k not in (*runtime.PORTABLE_ENV, *runtime.POLICY_KEYS)}
    return subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, env=env, check=True).stdout


def test_prepare_sets_the_policy_the_pins_and_the_threads():
    code = (
        "import os; from wganvo import runtime; t = runtime.prepare(True, 0); import torch; "
        "print(t, os.environ['OMP_WAIT_POLICY'], os.environ['MKL_CBWR'], os.environ['ONEDNN_MAX_CPU_ISA'])"
    )
    assert _run(code).split() == ["2", "PASSIVE", "AVX2,STRICT", "AVX2"]


def test_prepare_pins_nothing_by_default():
    code = "import os; from wganvo import runtime; print(runtime.prepare(False, 3), 'MKL_CBWR' in os.environ)"
    assert _run(code).split() == ["3", "False"]


def test_prepare_refuses_to_come_after_torch():
    code = (
        "import torch\nfrom wganvo import runtime\n"
        "try:\n    runtime.prepare()\nexcept RuntimeError as e:\n    print('refused:', e)"
    )
    assert _run(code).startswith("refused: wganvo.runtime.prepare must run before torch is imported")


def test_prepare_again_after_torch_only_as_prepared():
    # A command run inside a process prepared already (the tests run commands in-process) passes;
    # one asking for pins that came too late does not.
    code = (
        "from wganvo import runtime\nruntime.prepare(False, 0)\nimport torch\n"
        "print(runtime.prepare(False, 4))\n"
        "try:\n    runtime.prepare(True, 0)\nexcept RuntimeError:\n    print('refused')"
    )
    assert _run(code).split() == ["4", "refused"]


def test_available_cores_follows_the_affinity_mask(monkeypatch):
    monkeypatch.setattr(os, "sched_getaffinity", lambda pid: {0, 1, 2})
    monkeypatch.setattr(runtime, "_cgroup_quota", lambda: None)
    assert runtime.available_cores() == 3


def test_a_cgroup_quota_caps_the_count(monkeypatch):
    monkeypatch.setattr(os, "sched_getaffinity", lambda pid: set(range(64)))
    monkeypatch.setattr(runtime, "_cgroup_quota", lambda: 1.5)  # cpu.max "150000 100000"
    assert runtime.available_cores() == 2
    assert runtime.resolve_workers(0) == 2
    assert runtime.resolve_workers(5) == 5
