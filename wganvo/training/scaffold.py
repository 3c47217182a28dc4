"""The one run scaffold: every pretrain and finetune run is `train(job)`.

    check the job and its outputs, join the process group (torchrun), open the fold's training pairs
    draw its batches: uniformly, or with real.share of every batch from real tables (mixing.py)
    seed train.seed; build the modules and optimisers of the job's kind of run (kinds.py)
    resume from the newest compatible checkpoint (resume.py), or start fresh and seed
        train.seed + 1 + rank for the training randomness (noise, interpolation weights,
        dropout, reversed pairs)
    open the MLflow run (rank 0; a resumed run continues its own)
    run the loop (loop.py) over that kind's iteration (a pretrain also keeps generator snapshots)
    export the model, log it, write mlflow_run.json; end the MLflow run FINISHED (or FAILED/KILLED)

Seeds: `train.seed` initialises the weights (the same on every rank) and the batch sampler; the
training randomness comes from torch's generator seeded with seed + 1 + rank. Everything random
is restored on resume. Works unchanged under torchrun (DDP): only rank 0 logs and writes.
"""

from __future__ import annotations

import contextlib
import time
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import torch

from wganvo import tracking
from wganvo.config import TrainConfig, config_hash, flatten
from wganvo.data.identity import frame_digests, pack_digests, short, table_identity
from wganvo.data.pairs import PairDataset
from wganvo.device import check_switches, make_deterministic, maybe_compile
from wganvo.errors import ConfigError
from wganvo.fsutil import atomic_dir, check_outputs, write_csv
from wganvo.models import pyfunc
from wganvo.models.snapshots import prune_snapshots
from wganvo.progress import ProgressFn
from wganvo.timings import process_times
from wganvo.training.distributed import DistContext, init_distributed, wrap
from wganvo.training.feed import Feed
from wganvo.training.job import TrainJob
from wganvo.training.kinds import Pretrain, RunKind, run_kind_for
from wganvo.training.loop import NullLogger, TrainState, run_loop
from wganvo.training.mixing import ShareSampler, training_sampler
from wganvo.training.resume import Notice, resume, resume_keys
from wganvo.training.samples import generated_grid, real_grid
from wganvo.training.steps import StepModules


@dataclass(frozen=True)
class RunResult:
    step: int  # the final step
    resumed_from: int  # 0 when trained from scratch
    seconds: float
    metrics: dict[str, float]  # the last logged window
    run_id: str | None  # the MLflow run (None off rank 0)
    modules: dict[str, torch.nn.Module] = field(default_factory=dict, repr=False)  # the trained models


def train(job: TrainJob, progress: ProgressFn | None = None, notice: Notice | None = None) -> RunResult:
    """Run `job` to its last step (resuming where it stopped) and export its model."""
    notice = notice or (lambda _: None)
    out = job.out  # every output checked before the first step, not when the run ends
    check_outputs([out.model, out.samples, out.run_info], [out.checkpoints, out.curves, out.snapshots])
    kind_cls = run_kind_for(job)  # refuses a job without the inputs its run needs
    spec = job.spec
    ctx = _join(job.train)
    dataset = job.dataset(with_points=spec is not None and spec.needs_points)
    _check_batch(job.train, len(dataset), job.fold, ctx)
    sampler, uniform = training_sampler(
        dataset, job.train.batch, job.real.share, job.train.seed, ctx.rank, ctx.world_size
    )
    if uniform:
        notice(uniform)
    torch.manual_seed(job.train.seed)
    kind = kind_cls(job, ctx)
    feed = Feed(dataset, sampler, ctx.device, job.train.channels_last, job.train.prefetch)
    tables = [table_identity(t) for t in dataset.tables] + [table_identity(t) for t in dataset.point_tables or []]
    config = {**job.config(dataset, tables), **kind.config()}
    if isinstance(sampler, ShareSampler):  # recorded only where it changes the batches (share 0: as before)
        config["data"] = {**config["data"], "real_share": sampler.share, "real_per_batch": sampler.k}
    state = TrainState(kind.modules, kind.optimizers, feed, config, resume_keys(config))
    start = resume(state, job.out.checkpoints, job.resume, job.fresh, ctx, notice)
    if not start:
        kind.start_fresh(dataset)
        torch.manual_seed(job.train.seed + 1 + ctx.rank)
    params_hash = config_hash(config)
    run = _open_run(job, config, params_hash, kind, state.extra.get("mlflow_run_id"), ctx)
    if ctx.is_main and run.run_id != state.extra.get("mlflow_run_id"):
        run.log_datasets(tables, "training")  # a new MLflow run (a resumed one has them)
    state.extra["mlflow_run_id"] = run.run_id
    snapshot = _snapshots(job, kind, ctx, start, run.run_id)
    logger = History(run, state.extra.setdefault("history", []))
    try:
        m = step_modules(kind, ctx, job.train, job.model.z_dim)
        schedule = kind.schedule()
        sample = None
        if kind.generator is not None:
            sample = generated_grid(kind.generator, job.pretrain.samples, job.train.seed, ctx.device)
            if ctx.is_main and not start and schedule.sample_every:
                run.log_image(real_grid(dataset, job.pretrain.samples, job.train.seed), "samples/real.png")
        t0 = time.perf_counter()
        with run.system_metrics() if ctx.is_main else contextlib.nullcontext():
            run_loop(
                lambda step: kind.iteration(step, m, feed),
                state,
                schedule,
                ctx,
                job.out.checkpoints,
                logger,
                job.stage if spec is None else f"finetune {spec.name}",
                progress,
                sample,
                snapshot,
            )
        seconds = time.perf_counter() - t0
        if ctx.is_main:
            kind.export(_meta(job, state.step, params_hash, state.extra.get("mlflow_run_id"), dataset, tables))
            run.log_artifact(job.out.model, "model")
            wall, cpu = process_times()  # the whole stage process, start-up included
            run.log_metrics(
                {"train_seconds": seconds, "stage.wall_seconds": wall, "stage.cpu_seconds": cpu}, state.step
            )
            if job.out.curves is not None:
                write_curves(job.out.curves, logger.entries)
            model_uri = None
            if spec is not None:  # the pose model, loadable with mlflow.pyfunc.load_model (models/pyfunc.py)
                model_uri = run.log_pyfunc_model(
                    "pose_model", pyfunc.__name__, job.out.model, pyfunc.signature(), pyfunc.requirements()
                )
            if job.out.run_info is not None:
                tracking.write_run_info(job.out.run_info, run, model_uri)
    except BaseException as e:
        _end(run, "KILLED" if isinstance(e, KeyboardInterrupt) else "FAILED")
        raise
    finally:
        feed.close()
    _end(run, "FINISHED")
    return RunResult(state.step, start, seconds, logger.last, state.extra.get("mlflow_run_id"), state.modules)


def _snapshots(job: TrainJob, kind: RunKind, ctx: DistContext, start: int, run_id: str | None):
    """The loop's snapshot callback of a pretrain run writing snapshots (None otherwise), its folder made
    ready: the snapshots of steps after `start` removed (a fresh run removes them all), so the folder
    ends as an uninterrupted run's (models/snapshots.py)."""
    folder = job.out.snapshots
    if folder is None or not isinstance(kind, Pretrain):
        return None
    if ctx.is_main:
        folder.mkdir(parents=True, exist_ok=True)  # a DVC out even when pretrain.snapshot_every is 0
        prune_snapshots(folder, start)
    meta = {"stage": job.stage, "fold": job.fold, "run": job.run, "seed": job.train.seed, "mlflow_run_id": run_id}
    return lambda step: kind.snapshot(step, meta)


def _join(train: TrainConfig) -> DistContext:
    if train.threads > 0:
        torch.set_num_threads(train.threads)
    make_deterministic(train.deterministic)
    ctx = init_distributed(train.device)
    check_switches(train, ctx.device)
    return ctx


def _check_batch(train: TrainConfig, n: int, fold: str, ctx: DistContext) -> None:
    if train.batch < 1:
        raise ConfigError(f"train.batch: expected a positive batch size, got {train.batch}")
    if train.batch > n:
        raise ConfigError(f"train.batch = {train.batch} is larger than the training set of fold {fold} ({n} pairs)")
    if train.batch % ctx.world_size:
        raise ConfigError(
            f"train.batch = {train.batch} does not split evenly over {ctx.world_size} processes (torchrun)"
        )


def step_modules(kind: RunKind, ctx: DistContext, train: TrainConfig, z_dim: int) -> StepModules:
    """The modules as the steps run them: DDP-wrapped and compiled where asked, the plain critic beside."""
    critic, generator = kind.modules["critic"], kind.generator
    return StepModules(
        critic=maybe_compile(wrap(critic, ctx, find_unused=True), train),  # a step uses one head only
        critic_plain=critic,
        generator=None if generator is None else maybe_compile(wrap(generator, ctx), train),
        opt_critic=kind.optimizers.get("critic"),
        opt_generator=kind.optimizers.get("generator"),
        opt_pose=kind.optimizers.get("pose"),
        z_dim=z_dim,
        device=ctx.device,
        bf16=train.bf16,
        channels_last=train.channels_last,
    )


def _open_run(
    job: TrainJob,
    config: Mapping[str, Any],
    params_hash: str,
    kind: RunKind,
    resume_id: str | None,
    ctx: DistContext,
):
    """The run's MLflow run (rank 0), created or continued; a logger that drops everything elsewhere."""
    if not ctx.is_main:
        return NullLogger()
    spec = job.spec
    variant_name, loss = ("wganvo", "none") if spec is None else (spec.variant, spec.loss)  # pretrain feeds wganvo
    tags = tracking.run_tags(
        stage=job.stage,
        fold=job.fold,
        variant=variant_name,
        loss=loss,
        method=job.run,
        params_hash=params_hash,
        root=tracking.project_root(),
        seed=job.train.seed,
    )
    pretrain_run = kind.pretrained.get("mlflow_run_id")
    if pretrain_run:
        tags["pretrain_run_id"] = str(pretrain_run)
    uri = tracking.tracking_uri(configured=job.tracking.uri)
    experiment_id = tracking.init_store(uri, job.tracking.experiment)
    name = tracking.run_name(job.fold, job.run, seed=job.train.seed)
    run = tracking.start_run(uri, experiment_id, name, tags, resume_run_id=resume_id)
    stale = {k: tags[k] for k in ("stage", "fold", "method", "seed", "dvc_exp")}
    tracking.finish_stale_runs(uri, experiment_id, stale, keep=run.run_id)  # of a process killed before its checkpoint
    run.log_params(flatten(config))
    return run


def _meta(
    job: TrainJob, step: int, params_hash: str, run_id: str | None, dataset: PairDataset, tables: list[dict]
) -> dict[str, Any]:
    """What an exported model says about the run that trained it, and what it was trained on: the
    content identity of every table (evaluate refuses a model that saw the sequence it scores)."""
    meta: dict[str, Any] = {"stage": job.stage, "fold": job.fold, "run": job.run, "seed": job.train.seed}
    if job.spec is not None:
        meta.update(variant=job.spec.variant, loss=job.spec.loss)
    meta.update(
        step=step,
        config_hash=params_hash,
        mlflow_run_id=run_id,
        train_tables=dataset.names,
        tables=[short(t) for t in tables],
    )
    # Every frame it saw, by content: evaluate refuses a table sharing any of them, whatever its metadata says.
    seen = np.unique(np.concatenate([frame_digests(t.images) for t in dataset.tables] or [np.zeros(0, np.uint64)]))
    meta["frame_digests"] = pack_digests(seen)
    return meta


def _end(run: tracking.TrackedRun | NullLogger, status: str) -> None:
    try:
        run.end(status)
    except Exception:  # never hide the training error behind a tracking one
        pass


class History:
    """A logger wrapper keeping every logged window (`entries`, saved in the checkpoints with the
    state's `extra`, so a resumed run still has its whole history) and the last one."""

    def __init__(self, inner, entries: list[dict[str, Any]]):
        self.inner = inner
        self.entries = entries  # [{"step": s, metric: value, ...}]
        self.last: dict[str, float] = {k: v for k, v in entries[-1].items() if k != "step"} if entries else {}

    def log_metrics(self, metrics: Mapping[str, float], step: int) -> None:
        self.last = {k: float(v) for k, v in metrics.items()}
        self.entries.append({"step": int(step), **self.last})
        self.inner.log_metrics(metrics, step)

    def log_image(self, image: np.ndarray, artifact_file: str) -> None:
        self.inner.log_image(image, artifact_file)

    def flush(self) -> None:
        self.inner.flush()


def write_curves(folder: Path, entries: list[dict[str, Any]]) -> None:
    """One <metric>.csv (step, value) per logged metric, as one folder (atomically, stale ones gone)."""
    keys = sorted({k for e in entries for k in e if k not in ("step", "iterations_per_s")})
    with atomic_dir(folder) as tmp:
        for key in keys:
            rows = [(e["step"], e[key]) for e in entries if key in e]
            write_csv(tmp / f"{key}.csv", {"step": [r[0] for r in rows], "value": [r[1] for r in rows]})
