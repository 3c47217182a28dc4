"""The pretrain run: WGAN-GP of one held-out fold (WGANVO's first phase), written as the GAN.

`run_pretrain` trains on `training_split` (every sequence but the held-out one and its mirror)
for `pretrain.iterations` generator steps, each after `n_critic` critic steps, resumes from its
newest compatible checkpoint, tracks into one MLflow run (rank 0) and works unchanged under
torchrun (DDP).
"""

from __future__ import annotations

import time
from pathlib import Path

import torch

from wganvo.config import (
    ModelConfig,
    PretrainConfig,
    TrackingConfig,
    TrainConfig,
    config_hash,
    to_dict,
)
from wganvo.data.pairs import BatchSampler
from wganvo.models import Critic, Generator, save_gan
from wganvo.progress import ProgressFn
from wganvo.training import loop as loop_mod
from wganvo.training.common import (
    LastMetrics,
    Notice,
    RunResult,
    TrainingData,
    adam,
    check_batch,
    data_fingerprint,
    finish,
    fold_dataset,
    identity,
    real_grid,
    resume_state,
    run_tags_for,
    sample_fn,
    setup_run,
    start_tracking,
    train_dict,
)
from wganvo.training.device import maybe_compile, prepare_module
from wganvo.training.distributed import wrap
from wganvo.training.feed import Feed
from wganvo.training.samples import write_png
from wganvo.training.steps import (
    StepModules,
    critic_step,
    generator_step,
)

# --------------------------------------------------------------------------------------------
# Pretrain: WGAN-GP on the fold's training pairs


def run_pretrain(
    *,
    data: TrainingData,
    fold: str,
    model_path: Path,
    checkpoint_dir: Path,
    samples_path: Path | None,
    model: ModelConfig,
    train: TrainConfig,
    pretrain: PretrainConfig,
    tracking: TrackingConfig,
    progress: ProgressFn | None = None,
    notice: Notice | None = None,
    resume: Path | None = None,
    fresh: bool = False,
) -> RunResult:
    """WGAN-GP for `pretrain.iterations` generator steps, each after `n_critic` critic steps."""
    notice = notice or (lambda _: None)
    ctx = setup_run(train)
    dataset = fold_dataset(data, fold, train, with_points=False)
    check_batch(train, len(dataset), fold, ctx)
    torch.manual_seed(train.seed)
    critic = prepare_module(Critic(model), ctx.device, train)
    generator = prepare_module(Generator(model), ctx.device, train)
    opt_c = adam(critic.value_parameters(), pretrain.lr, pretrain.betas)
    opt_g = adam(generator.parameters(), pretrain.lr, pretrain.betas)
    sampler = BatchSampler(len(dataset), train.batch, train.seed, ctx.rank, ctx.world_size)
    feed = Feed(dataset, sampler, ctx.device, train.channels_last, train.prefetch)
    config = {
        "stage": "pretrain",
        "fold": fold,
        "run": "pretrain",
        "data": {"train_tables": dataset.names, "strides": list(data.strides), "pairs": len(dataset),
                 "fingerprint": data_fingerprint(dataset)},
        "model": to_dict(model),
        "train": train_dict(train),
        "pretrain": to_dict(pretrain),
    }
    state = loop_mod.TrainState(
        modules={"critic": critic, "generator": generator},
        optimizers={"critic": opt_c, "generator": opt_g},
        feed=feed,
        config=config,
        identity=identity(config),
    )
    start = resume_state(state, checkpoint_dir, resume, fresh, ctx, notice)
    if not start:
        torch.manual_seed(train.seed + 1 + ctx.rank)
    params_hash = config_hash(config)
    tags = run_tags_for("pretrain", fold, "wganvo", "none", "pretrain", params_hash)
    run = start_tracking(tracking, config, tags, f"pretrain-{fold}", state.extra.get("mlflow_run_id"), ctx)
    state.extra["mlflow_run_id"] = getattr(run, "run_id", None)
    try:
        m = StepModules(
            critic=maybe_compile(wrap(critic, ctx, find_unused=True), train),
            critic_plain=critic,
            generator=maybe_compile(wrap(generator, ctx), train),
            opt_critic=opt_c,
            opt_generator=opt_g,
            z_dim=model.z_dim,
            device=ctx.device,
            bf16=train.bf16,
            channels_last=train.channels_last,
        )
        share = train.batch // ctx.world_size

        def iteration(step: int) -> dict[str, torch.Tensor]:
            window = [critic_step(m, feed.next_batch(), pretrain.gp_lambda) for _ in range(pretrain.n_critic)]
            out = {k: torch.stack([w[k] for w in window]).mean() for k in window[0]}
            out.update(generator_step(m, share))
            return out

        schedule = loop_mod.Schedule(
            total=pretrain.iterations,
            log_every=max(1, pretrain.log_every),
            checkpoint_every=max(1, pretrain.checkpoint_every),
            sample_every=pretrain.sample_every,
            keep_checkpoints=train.keep_checkpoints,
        )
        sample = sample_fn(generator, pretrain.samples, train.seed, ctx.device)
        if ctx.is_main and not start and pretrain.sample_every:
            run.log_image(real_grid(dataset, pretrain.samples, train.seed), "samples/real.png")
        t0 = time.perf_counter()
        logger = LastMetrics(run)
        loop_mod.run_loop(iteration, state, schedule, ctx, checkpoint_dir, logger, "pretrain", progress, sample)
        seconds = time.perf_counter() - t0
        if ctx.is_main:
            meta = {
                "stage": "pretrain",
                "fold": fold,
                "step": state.step,
                "config_hash": params_hash,
                "mlflow_run_id": state.extra.get("mlflow_run_id"),
                "train_tables": dataset.names,
            }
            save_gan(model_path, critic, generator, model, meta)
            if samples_path is not None:
                write_png(samples_path, sample())
            run.log_artifact(model_path, "model")
            run.log_metrics({"train_seconds": seconds}, state.step)
    except BaseException as e:
        finish(run, "KILLED" if isinstance(e, KeyboardInterrupt) else "FAILED")
        raise
    finally:
        feed.close()
    finish(run, "FINISHED")
    return RunResult(state.step, start, seconds, logger.last, state.extra.get("mlflow_run_id"), state.modules)
