"""wganvo.schedule: which stage starts when, on which cores (stages/repro.py runs them)."""

from __future__ import annotations

import pytest

from tests.dvcfile import ROOT
from wganvo.errors import ConfigError
from wganvo.schedule import Scheduler, closure, downstream


def simulate(plan: Scheduler, cost=lambda name: 1.0, fail=()) -> list[tuple[float, str, tuple[int, ...]]]:
    """Run the plan on a virtual clock; every start (time, job, cores). Checks no core is held twice."""
    clock, ends, starts = 0.0, {}, []
    while not plan.over:
        for name, cores in plan.launch():
            starts.append((clock, name, cores))
            ends[name] = clock + cost(name)
        held = [c for cs in plan.running.values() for c in cs]
        assert len(held) == len(set(held)), plan.running
        assert len(plan.running) <= plan.jobs
        name = min(ends, key=lambda n: (ends[n], n))
        clock = ends.pop(name)
        plan.finished(name, name not in fail)
    return starts


def test_a_lone_job_gets_every_core_and_side_by_side_jobs_share_them():
    needs = {"download": set(), "a": {"download"}, "b": {"download"}, "report": {"a", "b"}}
    starts = simulate(Scheduler(needs, cores=[0, 1], jobs=2))
    cores = {name: c for _, name, c in starts}
    assert cores["download"] == (0, 1) and cores["report"] == (0, 1)
    assert {cores["a"], cores["b"]} == {(0,), (1,)}
    times = {name: t for t, name, _ in starts}
    assert times["a"] == times["b"] == 1.0 and times["report"] == 2.0


def test_fixed_jobs_always_get_the_same_share_whatever_runs_beside_them():
    # train_b alone at the end would get both cores if it were not fixed: its thread count (and bits) would
    # then depend on how long train_a took.
    needs = {"data": set(), "train_a": {"data"}, "train_b": {"data"}, "late": {"train_a"}}
    for slow in ("train_a", "train_b"):
        plan = Scheduler(needs, cores=[0, 1, 2, 3], jobs=2, fixed={"train_a", "train_b"})
        starts = simulate(plan, cost=lambda n, s=slow: 5.0 if n == s else 1.0)
        assert all(len(c) == 2 for _, n, c in starts if n.startswith("train"))
    plan = Scheduler({"train": set()}, cores=[0, 1, 2, 3], jobs=2, fixed={"train"})
    assert plan.launch() == [("train", (0, 1))]  # even alone


def test_more_downstream_work_starts_first():
    needs = {"leaf": set(), "root": set(), "x": {"root"}, "y": {"x"}}
    plan = Scheduler(needs, cores=[0], jobs=1)
    assert plan.launch()[0][0] == "root"  # two jobs wait on it, none on leaf
    assert [n for _, n, _ in simulate(Scheduler(needs, cores=[0], jobs=1))] == ["root", "x", "leaf", "y"]


def test_a_failure_stops_what_needs_it_and_lets_the_rest_finish():
    needs = {"a": set(), "b": set(), "a2": {"a"}, "a3": {"a2"}, "b2": {"b"}}
    plan = Scheduler(needs, cores=[0, 1], jobs=2)
    started = [n for _, n, _ in simulate(plan, fail={"a"})]
    assert set(started) == {"a", "b", "b2"} and plan.failed == {"a"} and plan.skipped == {"a2", "a3"}
    assert plan.done == {"b", "b2"}


def test_bad_plans_are_refused():
    with pytest.raises(ConfigError, match="cycle"):
        Scheduler({"a": {"b"}, "b": {"a"}}, cores=[0], jobs=1)
    with pytest.raises(ConfigError, match="--jobs"):
        Scheduler({"a": set()}, cores=[0], jobs=0)
    assert Scheduler({"a": set()}, cores=[0, 1], jobs=8).jobs == 2  # never more jobs than cores


def test_closure_and_downstream_are_what_dvc_repro_would_run():
    needs = {"d": set(), "p": {"d"}, "t": {"p"}, "e": {"t"}, "q": {"d"}}
    assert closure(needs, ["t"]) == {"d", "p", "t"}
    assert downstream(needs, ["p"]) == {"p", "t", "e"}


def test_the_real_pipeline_runs_every_stage_once_in_order():
    from dvc.repo import Repo

    from stages.repro import FIXED, stage_needs

    with Repo(str(ROOT)) as repo:
        needs = stage_needs(repo)
    assert len(needs) > 40 and needs["report"] and not needs["download"]
    fixed = {n for n in needs if n.split("@")[0] in FIXED}
    plan = Scheduler(needs, cores=[0, 1], jobs=2, fixed=fixed)
    starts = simulate(plan)
    assert sorted(n for _, n, _ in starts) == sorted(needs) and plan.done == set(needs)
    when = {n: t for t, n, _ in starts}
    for name, ds in needs.items():
        assert all(when[d] < when[name] for d in ds), name
    assert all(len(c) == 1 for _, n, c in starts if n in fixed)
    assert [c for _, n, c in starts if n == "download"] == [(0, 1)]  # it runs alone: both cores
