import os

from wganvo import cores


def test_available_cores_follows_the_affinity_mask(monkeypatch):
    monkeypatch.setattr(os, "sched_getaffinity", lambda pid: {0, 1, 2})
    monkeypatch.setattr(cores, "_cgroup_quota", lambda: None)
    assert cores.available_cores() == 3


def test_a_cgroup_quota_caps_the_count(monkeypatch):
    monkeypatch.setattr(os, "sched_getaffinity", lambda pid: set(range(64)))
    monkeypatch.setattr(cores, "_cgroup_quota", lambda: 1.5)  # cpu.max "150000 100000"
    assert cores.available_cores() == 2
    assert cores.resolve_workers(0) == 2
    assert cores.resolve_workers(5) == 5
