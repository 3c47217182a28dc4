"""Run `dvc repro` with independent stages side by side, one per core (the default run's command).

DVC runs one stage at a time. This command reads the pipeline's graph and what `dvc status` finds
changed, then runs every stage that `dvc repro` would run, each as its own `dvc --wait-for-lock
repro -s <stage>` (DVC holds its lock only while it checks and records a stage, not while the command
runs), up to `--jobs` at once, each pinned to its own cores (wganvo.schedule: training and evaluation
always get cores // jobs, so their bits do not depend on what ran beside them). A failed stage stops
everything that needs it; the others finish, and the command exits 1 naming it. Each stage's output
goes to `.dvc/tmp/repro/<stage>.log`; a line says which stages ran. `wganvo timings` reads the run as one repro.

With `--jobs 1` the stages run one by one on all cores, as `dvc repro` itself runs them.
"""

from __future__ import annotations

import os
import subprocess
import sys
import time
from pathlib import Path
from typing import Annotated

import typer

from stages._common import stage

# Stages whose numbers depend on their torch thread count: always the same share of the cores.
FIXED = ("pretrain", "finetune", "evaluate", "cross_evaluate")


def stage_needs(repo) -> dict[str, set[str]]:
    """Every stage of a DVC repo (its `addressing`, 'finetune@03-wganvo_L_beta-0') -> the stages it needs."""
    graph = repo.index.graph  # edges: stage -> a stage it depends on
    needs: dict[str, set[str]] = {s.addressing: set() for s in graph.nodes}
    for a, b in graph.edges:
        needs[a.addressing].add(b.addressing)
    return needs


def _graph(project: Path, targets: list[str]) -> tuple[dict[str, set[str]], set[str]]:
    """Every stage's upstream stages, and the stages `dvc repro [targets]` would run."""
    from dvc.repo import Repo

    from wganvo.schedule import closure, downstream

    with Repo(str(project)) as repo:
        needs = stage_needs(repo)
        graph = repo.index.graph
        wanted = closure(needs, targets) if targets else set(needs)
        changed = set(repo.status(targets=targets or None, with_deps=True)) if targets else set(repo.status())
        always = {s.addressing for s in graph.nodes if s.always_changed}
    unknown = [t for t in targets if t not in needs]
    if unknown:
        from wganvo.errors import ConfigError

        raise ConfigError(f"no stage {unknown[0]!r} in dvc.yaml (`dvc stage list` names them)")
    run = downstream(needs, (changed | always) & wanted) & wanted
    return {n: needs[n] & run for n in needs if n in run}, run


@stage
def main(
    targets: Annotated[list[str] | None, typer.Argument(help="stages to bring up to date (default: all)")] = None,
    jobs: Annotated[int, typer.Option("--jobs", "-j", help="stages at once (0: one per available core)")] = 0,
    project: Annotated[Path, typer.Option("--project", help="the DVC project (holds dvc.yaml)")] = Path("."),
) -> None:
    from wganvo.errors import ConfigError, WganvoError
    from wganvo.runtime import available_cores
    from wganvo.schedule import Scheduler
    from wganvo.timings import REPRO_ENV

    project = project.resolve()
    if not (project / "dvc.yaml").is_file():
        raise ConfigError(f"{project}: no dvc.yaml here (run it in the project, or pass --project)")
    if jobs < 0:
        raise ConfigError(f"--jobs: {jobs}, expected 0 (one per core) or a whole number >= 1")
    cores = sorted(os.sched_getaffinity(0))[: available_cores()]
    needs, run = _graph(project, list(targets or []))
    if not run:
        print("Data and pipelines are up to date.")
        return
    plan = Scheduler(needs, cores, jobs or len(cores), fixed={n for n in needs if n.split("@")[0] in FIXED})
    logs = project / ".dvc" / "tmp" / "repro"
    logs.mkdir(parents=True, exist_ok=True)
    dvc = str(Path(sys.executable).with_name("dvc"))
    if not os.path.exists(dvc):
        dvc = "dvc"
    env = {**os.environ, REPRO_ENV: f"{os.getpid()}:{time.time():.6f}:{plan.jobs}"}
    procs: dict[str, tuple[subprocess.Popen, object]] = {}
    print(f"{len(run)} stages, up to {plan.jobs} at once on {len(cores)} cores ({plan.per_fixed} per training run)")
    from rich.console import Console
    from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeElapsedColumn

    with Progress(
        TextColumn("[bold]stages"),
        BarColumn(),
        MofNCompleteColumn(),
        TimeElapsedColumn(),
        TextColumn("{task.fields[now]}"),
        console=Console(stderr=True),
    ) as bar:
        task = bar.add_task("stages", total=len(run), now="")
        while not plan.over:
            for name, cpus in plan.launch():
                log = open(logs / f"{name.replace('/', '_')}.log", "w")  # closed when it ends
                child_env = {**env, "OMP_NUM_THREADS": str(len(cpus))}
                procs[name] = (
                    subprocess.Popen(
                        [dvc, "--wait-for-lock", "repro", "-s", name],
                        cwd=project,
                        env=child_env,
                        stdout=log,
                        stderr=subprocess.STDOUT,
                        preexec_fn=lambda c=cpus: os.sched_setaffinity(0, c),
                    ),
                    log,
                )
            bar.update(task, now=", ".join(sorted(plan.running)))
            time.sleep(0.2)
            for name in [n for n, (p, _) in procs.items() if p.poll() is not None]:
                proc, log = procs.pop(name)
                log.close()  # type: ignore[attr-defined]
                plan.finished(name, proc.returncode == 0)
                if proc.returncode == 0:
                    bar.advance(task)
                    text = (logs / f"{name}.log").read_text(errors="replace")
                    bar.console.print(f"ran {name}" if f"Running stage '{name}'" in text else f"{name}: up to date")
                else:
                    tail = (logs / f"{name}.log").read_text(errors="replace").strip().splitlines()[-5:]
                    bar.console.print(f"[red]{name} failed[/red] (exit {proc.returncode}):\n  " + "\n  ".join(tail))
    if plan.failed:
        never = sorted(plan.skipped)
        raise WganvoError(
            f"stage {', '.join(sorted(plan.failed))} failed (log: {logs}/); "
            f"{len(never)} stage{'s' * (len(never) != 1)} that need it did not run"
        )
    print(f"{len(run)} stages ran; `wganvo timings` shows where the time went")
