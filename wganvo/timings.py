"""Where the time of a `dvc repro` goes: every stage's wall and CPU time, and DVC's own between them.

Each stage command appends one record to `<project>/.dvc/tmp/wganvo-timings.jsonl` when it ends
(`record_stage`): the DVC stage, its start and end (Unix seconds), its CPU time (its own and its
worker processes'), and the DVC process that ran it (pid and start time), found by walking up from
the command's parent. `last_repro` groups the records of the newest DVC process (or of the newest `wganvo repro`, whose
stages each run under a `dvc` of their own); `breakdown` turns
them into a table: per stage wall, CPU and CPU/wall (2.0 = both cores busy), and DVC's own time:
from its start to the first stage, and every gap between one stage's end and the next one's start
(hashing outputs, updating dvc.lock). `how_it_ran` says how many stages ran at once (and `wganvo
repro`'s --jobs, which its stages record), `seed_cost` what one training seed of the repro cost.

The log is machine-local (under .dvc/tmp, never committed) and only appended to; lines of runs
that were killed mid-write are skipped.
"""

from __future__ import annotations

import contextlib
import json
import os
import resource
import time
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

LOG = Path(".dvc") / "tmp" / "wganvo-timings.jsonl"
# Set by `wganvo repro` for the stages it runs side by side ("<pid>:<start>:<jobs>"): their records
# make one repro and say its --jobs.
REPRO_ENV = "WGANVO_REPRO"


def _proc_start(pid: int) -> float | None:
    """A process's start time (Unix seconds), from /proc; None where unknown."""
    try:
        fields = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
        ticks = int(fields[19])  # starttime, in clock ticks after boot
        boot = next(
            float(line.split()[1]) for line in Path("/proc/stat").read_text().splitlines() if line.startswith("btime")
        )
        return boot + ticks / os.sysconf("SC_CLK_TCK")
    except (OSError, ValueError, IndexError, StopIteration):
        return None


def _dvc_ancestor() -> tuple[int, float] | None:
    """(pid, start time) of the `dvc` process this command runs under, if any."""
    pid = os.getppid()
    for _ in range(6):  # dvc -> (shell) -> this command
        try:
            cmdline = Path(f"/proc/{pid}/cmdline").read_bytes().split(b"\0")
            stat = Path(f"/proc/{pid}/stat").read_text()
        except OSError:
            return None
        if any(Path(part.decode(errors="replace")).name == "dvc" for part in cmdline[:2]):
            start = _proc_start(pid)
            return (pid, start) if start is not None else None
        pid = int(stat.rsplit(")", 1)[1].split()[1])  # the parent's parent
        if pid <= 1:
            return None
    return None


def process_times() -> tuple[float, float]:
    """(wall seconds since this process started, CPU seconds of it and its finished children)."""
    start = _proc_start(os.getpid())
    wall = time.time() - start if start is not None else time.perf_counter()
    own = resource.getrusage(resource.RUSAGE_SELF)
    kids = resource.getrusage(resource.RUSAGE_CHILDREN)
    return wall, own.ru_utime + own.ru_stime + kids.ru_utime + kids.ru_stime


def record_stage(command: str, ok: bool, root: Path | None = None) -> dict[str, Any] | None:
    """Append this process's record to the project's timing log (nothing outside a DVC project)."""
    root = Path(os.environ.get("DVC_ROOT") or root or Path.cwd())
    if not (root / ".dvc").is_dir():
        return None
    wall, cpu = process_times()
    end = time.time()
    dvc = _dvc_ancestor()
    entry = {
        "stage": os.environ.get("DVC_STAGE", command),
        "command": command,
        "ok": ok,
        "start": end - wall,
        "end": end,
        "wall": wall,
        "cpu": cpu,
        "dvc_pid": dvc[0] if dvc else None,
        "dvc_start": dvc[1] if dvc else None,
    }
    if os.environ.get(REPRO_ENV):  # one of `wganvo repro`'s stages: its own dvc process, one repro
        pid, _, rest = os.environ[REPRO_ENV].partition(":")
        start, _, jobs = rest.partition(":")
        with contextlib.suppress(ValueError):
            entry["dvc_pid"], entry["dvc_start"] = int(pid), float(start)
        with contextlib.suppress(ValueError):
            entry["repro_jobs"] = int(jobs)
    log = root / LOG
    log.parent.mkdir(parents=True, exist_ok=True)
    with open(log, "a") as f:  # one short line, appended: records of concurrent stages do not interleave
        f.write(json.dumps(entry) + "\n")
    return entry


def read_log(path: Path) -> list[dict[str, Any]]:
    out: list[dict[str, Any]] = []
    if not path.is_file():
        return out
    for line in path.read_text().splitlines():
        try:
            out.append(json.loads(line))
        except json.JSONDecodeError:  # a line cut by a kill
            continue
    return out


def last_repro(entries: Sequence[dict[str, Any]]) -> list[dict[str, Any]]:
    """The records of the newest DVC process (by its start time), in start order."""
    runs = [e for e in entries if e.get("dvc_pid") is not None]
    if not runs:
        return []
    newest = max(runs, key=lambda e: e["dvc_start"])
    key = (newest["dvc_pid"], newest["dvc_start"])
    return sorted((e for e in runs if (e["dvc_pid"], e["dvc_start"]) == key), key=lambda e: e["start"])


START_SLACK = 1.0  # s: a stage's start is its process's start after boot, and /proc/stat's btime is whole seconds


def concurrency(records: Sequence[Mapping[str, Any]]) -> int:
    """The most stages that ran at the same time; one that starts less than START_SLACK before the
    previous one ended (as `dvc repro`'s next stage can appear to) does not overlap it."""
    starts = [min(r["start"] + START_SLACK, r["end"]) for r in records]
    events = sorted([(start, 1) for start in starts] + [(r["end"], -1) for r in records])
    now = most = 0
    for _, step in events:  # an end before a start at the same instant
        now += step
        most = max(most, now)
    return most


SEEDED = ("pretrain", "finetune", "gan_quality", "evaluate")  # the stages each training seed adds


def seed_cost(records: Sequence[Mapping[str, Any]]) -> str:
    """What one training seed cost in this repro: the wall of its stages (SEEDED, every fold and run;
    a matrix instance's seed is the last part of its name, `finetune@03-wganvo_L_beta-0`), the mean over
    the seeds the repro trained, and a finetune run's mean per run, so that the time of more seeds can
    be read off. '' where the repro trained no seed."""
    per_seed: dict[str, dict[str, float]] = {}
    runs: dict[str, list[float]] = {}
    for r in records:
        stage, _, ids = str(r["stage"]).partition("@")
        if stage not in SEEDED or "-" not in ids:
            continue
        parts = ids.split("-")
        walls = per_seed.setdefault(parts[-1], {})
        walls[stage] = walls.get(stage, 0.0) + r["wall"]
        if stage == "finetune" and len(parts) >= 3:
            runs.setdefault("-".join(parts[1:-1]), []).append(r["wall"])
    if not per_seed:
        return ""
    n = len(per_seed)
    mean = {s: sum(w.get(s, 0.0) for w in per_seed.values()) / n for s in SEEDED}
    total = sum(mean.values())
    at_once = concurrency(records)
    stages = ", ".join(f"{s} {mean[s]:.0f}" for s in SEEDED if mean[s])
    each = "; a finetune run: " + ", ".join(f"{k} {sum(v) / len(v):.0f} s" for k, v in runs.items()) if runs else ""
    spread = f", about {total / at_once / 60:.1f} min of wall at {at_once} stages at once" if at_once > 1 else ""
    seeds = ", ".join(sorted(per_seed, key=lambda x: (len(x), x)))
    return (
        f"One training seed (its pretrain, finetune, gan_quality and evaluate stages, every fold and run; "
        f"the mean over seed{'s' * (n != 1)} {seeds} of this repro): {total:.0f} s of stage wall ({stages} s"
        f"{each}){spread}; more seeds add about that much each."
    )


def how_it_ran(records: Sequence[Mapping[str, Any]]) -> str:
    n = len(records)
    stages = f"{n} stage{'s' * (n != 1)}"
    at_once = concurrency(records)
    jobs = {r["repro_jobs"] for r in records if "repro_jobs" in r}
    if len(jobs) == 1:
        ran = f"up to {at_once} at once" if at_once > 1 else "one at a time"
        return f"{stages}, {ran} (`wganvo repro --jobs {jobs.pop()}`)"
    if at_once > 1:
        return f"{stages}, up to {at_once} at once (`wganvo repro`; the timing log does not record its --jobs)"
    return f"{stages}, one at a time (`dvc repro` or `wganvo repro --jobs 1`: the timing log does not say which)"


@dataclass(frozen=True)
class Breakdown:
    rows: list[tuple[str, float, float]]  # (stage or "dvc", wall s, cpu s)
    total: float  # from DVC's start to the last stage's end
    dvc: float  # DVC's own wall time (before the first stage and between stages)

    def table(self) -> str:
        lines = [f"{'stage':34s} {'wall':>8s} {'cpu':>8s} {'cpu/wall':>8s} {'share':>6s}"]
        for name, wall, cpu in self.rows:
            ratio = f"{cpu / wall:8.2f}" if wall > 0 and cpu == cpu else f"{'':8s}"
            cpu_text = f"{cpu:8.1f}" if cpu == cpu else f"{'':8s}"
            lines.append(f"{name:34s} {wall:8.1f} {cpu_text} {ratio} {100 * wall / self.total:5.1f}%")
        lines.append(f"{'total (repro)':34s} {self.total:8.1f}")
        lines.append(f"{'of which DVC itself':34s} {self.dvc:8.1f}  (no stage running)")
        return "\n".join(lines)


def breakdown(records: Iterable[dict[str, Any]], group: bool = True) -> Breakdown:
    """Per stage (or per stage family: `preprocess@03` counts as `preprocess`) wall and CPU time, and
    DVC's own time between the stages, of one repro's records."""
    records = list(records)
    if not records:
        return Breakdown([], 0.0, 0.0)
    start = records[0].get("dvc_start") or records[0]["start"]
    dvc_time, previous = 0.0, start
    sums: dict[str, list[float]] = {}
    for r in records:
        dvc_time += max(0.0, r["start"] - previous)  # DVC between the previous stage and this one
        previous = max(previous, r["end"])
        name = r["stage"].split("@")[0] if group else r["stage"]
        acc = sums.setdefault(name, [0.0, 0.0, 0])
        acc[0] += r["wall"]
        acc[1] += r["cpu"]
    rows = [(name, wall, cpu) for name, (wall, cpu, _) in sums.items()]
    rows.append(("dvc (between stages)", dvc_time, float("nan")))
    return Breakdown(rows, previous - start, dvc_time)
