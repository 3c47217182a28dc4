"""Jobs of a dependency graph side by side on a machine's cores (`wganvo repro --jobs N`).

A job starts once every job it needs has finished, on cores no running job holds (its CPU affinity).
Two kinds of job share the cores differently:

- a *fixed* job (training, evaluation: its numbers depend on its thread count) always gets
  `len(cores) // jobs` cores, so that a run's bits never depend on what happened to run beside it;
- any other job (rendering, preprocessing, SIFT: the same output on any number of workers) shares
  the free cores with the other jobs that can start now, so a job that runs alone gets them all.

Among the jobs that can start, those with more work downstream (more jobs waiting on them, directly or
not) start first; ties keep the order given. The library decides; the caller runs the processes
(stages/repro.py) and reports each end with `finished`.
"""

from __future__ import annotations

from collections.abc import Collection, Iterable, Mapping, Sequence
from dataclasses import dataclass, field

from wganvo.errors import ConfigError


def _descendants(dependents: Mapping[str, set[str]], name: str, memo: dict[str, frozenset[str]]) -> frozenset[str]:
    if name not in memo:
        out: set[str] = set()
        for d in dependents[name]:
            out.add(d)
            out |= _descendants(dependents, d, memo)
        memo[name] = frozenset(out)
    return memo[name]


@dataclass
class Scheduler:
    """needs: job -> the jobs it waits for (a job outside the mapping counts as done);
    cores: the CPU ids to hand out; jobs: at most this many at once; fixed: the fixed-thread jobs."""

    needs: Mapping[str, Collection[str]]
    cores: Sequence[int]
    jobs: int
    fixed: Collection[str] = ()
    done: set[str] = field(default_factory=set)
    failed: set[str] = field(default_factory=set)
    running: dict[str, tuple[int, ...]] = field(default_factory=dict)

    def __post_init__(self) -> None:
        if self.jobs < 1:
            raise ConfigError(f"--jobs: {self.jobs}, expected a whole number >= 1")
        if not self.cores:
            raise ConfigError("no CPU to run on (the affinity mask is empty)")
        self.jobs = min(self.jobs, len(self.cores))
        self._order = list(self.needs)
        self._needs = {n: {d for d in self.needs[n] if d in self.needs} for n in self._order}
        dependents: dict[str, set[str]] = {n: set() for n in self._order}
        for n, ds in self._needs.items():
            for d in ds:
                dependents[d].add(n)
        self._check_acyclic()
        memo: dict[str, frozenset[str]] = {}
        self._weight = {n: len(_descendants(dependents, n, memo)) for n in self._order}
        self._dependents = dependents

    def _check_acyclic(self) -> None:
        state: dict[str, int] = {}
        for root in self._order:
            stack = [(root, iter(sorted(self._needs[root])))]
            state[root] = state.get(root, 0) or 1
            if state[root] == 2:
                continue
            while stack:
                node, it = stack[-1]
                nxt = next(it, None)
                if nxt is None:
                    state[node] = 2
                    stack.pop()
                elif state.get(nxt) == 1:
                    raise ConfigError(f"the stages form a cycle through {nxt!r}")
                elif not state.get(nxt):
                    state[nxt] = 1
                    stack.append((nxt, iter(sorted(self._needs[nxt]))))

    @property
    def per_fixed(self) -> int:
        """Cores of every fixed job."""
        return max(1, len(self.cores) // self.jobs)

    @property
    def skipped(self) -> set[str]:
        """Jobs that will never start: something they need failed."""
        return _reach(self._dependents, self.failed) - self.failed

    def ready(self) -> list[str]:
        """Jobs that can start now, most downstream work first."""
        started = self.done | self.failed | set(self.running)
        skipped = self.skipped
        ready = [n for n in self._order if n not in started and n not in skipped and self._needs[n] <= self.done]
        return sorted(ready, key=lambda n: -self._weight[n])  # stable: ties keep the given order

    def launch(self) -> list[tuple[str, tuple[int, ...]]]:
        """The jobs to start now, each with its cores (marked running)."""
        held = {c for cs in self.running.values() for c in cs}
        free = [c for c in self.cores if c not in held]
        out: list[tuple[str, tuple[int, ...]]] = []
        ready = self.ready()
        while ready and free and len(self.running) < self.jobs:
            name = ready.pop(0)
            if name in self.fixed:
                if len(free) < self.per_fixed:
                    continue  # waits for a whole share; a shared job may still use what is free
                n = self.per_fixed
            else:
                starters = min(len(ready) + 1, self.jobs - len(self.running))
                n = max(1, len(free) // starters)
            cores, free = tuple(free[:n]), free[n:]
            self.running[name] = cores
            out.append((name, cores))
        return out

    def finished(self, name: str, ok: bool) -> None:
        self.running.pop(name)
        (self.done if ok else self.failed).add(name)

    @property
    def over(self) -> bool:
        """Nothing runs and nothing more can start."""
        return not self.running and not self.ready()


def _reach(edges: Mapping[str, Iterable[str]], start: Iterable[str]) -> set[str]:
    """The start nodes and every node their edges lead to, directly or not."""
    out: set[str] = set()
    frontier = list(start)
    while frontier:
        n = frontier.pop()
        if n not in out:
            out.add(n)
            frontier.extend(edges.get(n, ()))
    return out


def closure(needs: Mapping[str, Iterable[str]], targets: Iterable[str]) -> set[str]:
    """The targets and everything they need, directly or not."""
    return _reach(needs, targets)


def downstream(needs: Mapping[str, Iterable[str]], changed: Iterable[str]) -> set[str]:
    """The changed jobs and every job that needs one of them, directly or not."""
    dependents: dict[str, set[str]] = {}
    for n, ds in needs.items():
        for d in ds:
            dependents.setdefault(d, set()).add(n)
    return _reach(dependents, changed)
