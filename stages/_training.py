"""What the pretrain and finetune commands share: their options, the run itself, a rank-0 progress bar."""

from __future__ import annotations

import contextlib
import os
import subprocess
import sys
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import TYPE_CHECKING, Annotated

import typer

from stages._common import echo, progress_bar

if TYPE_CHECKING:
    from wganvo.training.scaffold import RunResult

FoldOption = Annotated[str, typer.Option("--fold", help="held-out sequence id, e.g. 03")]
FramesOption = Annotated[Path, typer.Option("--frames", help="folder of frames tables (XX.arrow, XXm.arrow)")]
CheckpointsOption = Annotated[Path, typer.Option("--checkpoints", help="folder of this run's checkpoints")]
CurvesOption = Annotated[
    Path | None, typer.Option("--curves", help="output: folder of training curves, <metric>.csv (DVC plots)")
]
ResumeOption = Annotated[
    Path | None, typer.Option("--resume", help="resume from this checkpoint (refused if its config differs)")
]
FreshOption = Annotated[bool, typer.Option("--fresh/--no-fresh", help="ignore and remove existing checkpoints")]
SeedOption = Annotated[
    int | None,
    typer.Option("--seed", help="training seed (default: params train.seed; dvc.yaml passes each of `seeds`)"),
]


def is_main_rank() -> bool:
    """True outside torchrun and on its rank 0 (the one that prints)."""
    return int(os.environ.get("RANK", "0")) == 0


@contextlib.contextmanager
def lazy_progress(description: str, total: int | None) -> Iterator[Callable[[int], None] | None]:
    """A progress callback whose bar appears at the first step (so an input error prints alone);
    None off rank 0."""
    if not is_main_rank():
        yield None
        return
    with contextlib.ExitStack() as stack:
        bar: list[Callable[[int], None]] = []

        def advance(n: int = 1) -> None:
            if not bar:
                bar.append(stack.enter_context(progress_bar(description, total, "it")))
            bar[0](n)

        yield advance


def train_run(
    params: Path,
    *,
    fold: str,
    run: str,
    frames: Path,
    outputs: dict[str, Path | None],
    description: str,
    iterations: int | None,
    device: str | None,
    resume: Path | None,
    fresh: bool,
    seed: int | None = None,
    points: Path | None = None,
    pretrained: Path | None = None,
) -> RunResult:
    """Train one run of a fold as the stages do: params.yaml, the process set up before torch loads
    (wganvo.runtime), the job with the command line's overrides (`outputs`: the fields of
    `training.job.Outputs`), a progress bar on rank 0."""
    from wganvo import runtime
    from wganvo.config import load_params, replace
    from wganvo.fsutil import check_outputs

    files, folders = ("model", "samples", "run_info"), ("checkpoints", "curves", "snapshots")
    check_outputs([outputs.get(k) for k in files], [outputs.get(k) for k in folders])  # before torch loads
    p = load_params(params)
    train_cfg = in_processes(p.train, "pretrain" if run == "pretrain" else "finetune", description)
    p = replace(p, train=replace(train_cfg, threads=runtime.prepare(train_cfg.portable, train_cfg.threads)))
    from wganvo.training.job import PRETRAIN, Outputs, TrainJob
    from wganvo.training.scaffold import train

    job = TrainJob.from_params(
        p,
        fold=fold,
        run=run,
        frames=frames,
        points=points,
        pretrained=pretrained,
        out=Outputs(**outputs),
        iterations=iterations,
        seed=seed,
        device=device,
        resume=resume,
        fresh=fresh,
    )
    total = job.pretrain.iterations if run == PRETRAIN else job.finetune.iterations.get(job.run)
    with lazy_progress(description, total) as advance:
        return train(job, progress=advance, notice=echo if is_main_rank() else None)


def rate(result: RunResult) -> tuple[int, float]:
    """(iterations trained in this process, their rate in it/s)."""
    trained = result.step - result.resumed_from
    return trained, trained / result.seconds if result.seconds > 0 else float("nan")


def in_processes(train, command: str, what: str):
    """`train` for this process under `train.processes` (before torch loads).

    processes > 1 outside torchrun: run this very command line again under `torchrun --standalone
    --nproc-per-node N` and exit with its status (rank 0 writes the outputs). Inside torchrun: the
    thread count of one process, `train.threads` or else the available cores shared out (at least 1).
    """
    from wganvo.config import replace
    from wganvo.runtime import available_cores

    n = train.processes
    if n <= 1:
        return train
    local = int(os.environ.get("LOCAL_WORLD_SIZE", n))
    threads = train.threads or max(1, available_cores() // local)
    if "WORLD_SIZE" in os.environ:  # a rank of the launch below, or of the user's own torchrun
        return replace(train, threads=threads)
    argv = sys.argv[1:]
    if argv[:1] != [command]:
        raise typer.BadParameter(f"train.processes = {n} relaunches the command line, which is not `{command} ...`")
    echo(f"{what}: {n} processes of {threads} thread{'s' * (threads > 1)} (train.processes, torchrun over gloo)")
    env = {**os.environ, "OMP_NUM_THREADS": str(threads)}
    # "--": the command's own options (--run) are not torchrun's, even where they look like an abbreviation
    cmd = [
        sys.executable,
        "-m",
        "torch.distributed.run",
        "--standalone",
        "--nproc-per-node",
        str(n),
        "-m",
        "--",
        "stages.cli",
        *argv,
    ]
    raise typer.Exit(subprocess.run(cmd, env=env).returncode)
