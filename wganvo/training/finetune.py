"""The finetune runs: one `<variant>_<loss>` pose run of a held-out fold, written as the pose model.

wganvo starts from the pretrained critic (the pretrain stage's gan.pt), only_vo and simultaneous
from scratch (simultaneous also trains a generator). The pose lr warms up and decays as a pure
function of the step; `finetune.reverse_pairs` trains some pairs backwards (augment.py).
"""

from __future__ import annotations

import time
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import torch

from wganvo.config import (
    FinetuneConfig,
    ModelConfig,
    PretrainConfig,
    TrackingConfig,
    TrainConfig,
    config_hash,
    to_dict,
)
from wganvo.data.pairs import BatchSampler
from wganvo.errors import ConfigError
from wganvo.models import Critic, Generator, load_gan, save_pose_model
from wganvo.progress import ProgressFn
from wganvo.training import loop as loop_mod
from wganvo.training.augment import random_reversal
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
from wganvo.training.runs import RunSpec, parse_run
from wganvo.training.steps import (
    PoseObjective,
    StepModules,
    generator_step,
    pose_step,
    simultaneous_step,
)

# --------------------------------------------------------------------------------------------
# Finetune: one <variant>_<loss> run of a fold


def iterations_of(spec: RunSpec, finetune: FinetuneConfig) -> int:
    """The run's step count: wganvo's pose phase, only_vo's or simultaneous' whole training."""
    try:
        return finetune.iterations[spec.name]
    except KeyError:
        raise ConfigError(f"finetune.iterations: no entry for run {spec.name!r}") from None


def run_finetune(
    *,
    data: TrainingData,
    fold: str,
    run_name: str,
    pretrained: Path | None,
    model_path: Path,
    run_info_path: Path,
    checkpoint_dir: Path,
    model: ModelConfig,
    train: TrainConfig,
    pretrain: PretrainConfig,
    finetune: FinetuneConfig,
    tracking: TrackingConfig,
    progress: ProgressFn | None = None,
    notice: Notice | None = None,
    resume: Path | None = None,
    fresh: bool = False,
) -> RunResult:
    """Train the pose regression of run `run_name` ('wganvo_L_beta', ...) on the fold's pairs.

    wganvo starts from the pretrained critic (`pretrained`, the pretrain stage's gan.pt); only_vo
    and simultaneous start from scratch (simultaneous also trains a generator, with the pretrain
    section's WGAN-GP settings).
    """
    notice = notice or (lambda _: None)
    spec = parse_run(run_name)
    if spec.needs_points and data.points_dir is None:
        raise ConfigError(
            f"run {run_name} uses L_p, which needs triangulated points (--points: the triangulate stage's output)"
        )
    if spec.needs_pretrain and pretrained is None:
        raise ConfigError(
            f"run {run_name} starts from the pretrained GAN: pass --pretrained (the pretrain stage's gan.pt)"
        )
    ctx = setup_run(train)
    dataset = fold_dataset(data, fold, train, with_points=spec.needs_points)
    check_batch(train, len(dataset), fold, ctx)
    total = iterations_of(spec, finetune)

    torch.manual_seed(train.seed)
    critic = Critic(model)
    pretrained_info: dict[str, Any] = {}
    if spec.needs_pretrain:
        critic, pretrained_info = _load_pretrained(pretrained, model, fold)
    critic = prepare_module(critic, ctx.device, train)
    generator = prepare_module(Generator(model), ctx.device, train) if spec.adversarial else None
    modules: dict[str, torch.nn.Module] = {"critic": critic}
    optimizers: dict[str, torch.optim.Optimizer] = {}
    if spec.adversarial:
        modules["generator"] = generator
        optimizers["critic"] = adam(critic.value_parameters(), pretrain.lr, pretrain.betas)
        optimizers["generator"] = adam(generator.parameters(), pretrain.lr, pretrain.betas)
        optimizers["pose"] = adam(critic.pose_head.parameters(), finetune.lr, finetune.betas)
    else:
        optimizers["pose"] = adam(critic.pose_parameters(), finetune.lr, finetune.betas)
    sampler = BatchSampler(len(dataset), train.batch, train.seed, ctx.rank, ctx.world_size)
    feed = Feed(dataset, sampler, ctx.device, train.channels_last, train.prefetch)

    config = {
        "stage": "finetune",
        "fold": fold,
        "run": spec.name,
        "variant": spec.variant,
        "loss": spec.loss,
        "data": {
            "train_tables": dataset.names,
            "strides": list(data.strides),
            "pairs": len(dataset),
            "fingerprint": data_fingerprint(dataset),
        },
        "model": to_dict(model),
        "train": train_dict(train),
        "finetune": {k: v for k, v in to_dict(finetune).items() if k != "runs"},
        "schedule": {"iterations": total},
    }
    if spec.adversarial:
        config["pretrain"] = {k: to_dict(pretrain)[k] for k in ("n_critic", "gp_lambda", "lr", "betas")}
    if pretrained_info:
        config["pretrained"] = {k: v for k, v in pretrained_info.items() if k != "mlflow_run_id"}
    state = loop_mod.TrainState(modules=modules, optimizers=optimizers, feed=feed, config=config,
                                identity=identity(config))  # fmt: skip
    start = resume_state(state, checkpoint_dir, resume, fresh, ctx, notice)
    if not start:
        if finetune.init_bias:
            # Adam moves a bias by about lr per step: from zero, learning the mean forward motion
            # alone would take ~1/lr steps. Start the translation output there instead (reversed
            # pairs move backwards: -R^T t ~ -t, so the expected mean shrinks by 1 - 2p).
            mean = torch.from_numpy(dataset.t.mean(0)) * (1.0 - 2.0 * finetune.reverse_pairs)
            with torch.no_grad():
                critic.pose_head[-1].bias[:3] = mean.to(ctx.device)
        torch.manual_seed(train.seed + 1 + ctx.rank)
    params_hash = config_hash(config)
    tags = run_tags_for("finetune", fold, spec.variant, spec.loss, spec.name, params_hash)
    if pretrained_info.get("mlflow_run_id"):
        tags["pretrain_run_id"] = str(pretrained_info["mlflow_run_id"])
    run = start_tracking(tracking, config, tags, f"{spec.name}-{fold}", state.extra.get("mlflow_run_id"), ctx)
    state.extra["mlflow_run_id"] = getattr(run, "run_id", None)
    try:
        m = StepModules(
            critic=maybe_compile(wrap(critic, ctx, find_unused=True), train),
            critic_plain=critic,
            generator=None if generator is None else maybe_compile(wrap(generator, ctx), train),
            opt_critic=optimizers.get("critic"),
            opt_generator=optimizers.get("generator"),
            opt_pose=optimizers["pose"],
            z_dim=model.z_dim,
            device=ctx.device,
            bf16=train.bf16,
            channels_last=train.channels_last,
        )
        objective = PoseObjective(spec.loss, finetune.beta)
        share = train.batch // ctx.world_size

        warmup = min(finetune.warmup, total // 4)  # a short run warms up over a quarter at most

        def pose_batch(step: int):
            # The lr is a pure function of the step, so a resumed run needs no scheduler state.
            lr = finetune.lr * (min(1.0, step / warmup) if warmup > 0 else 1.0)
            if finetune.lr_decay:
                lr *= 1.0 - (step - 1) / total
            for group in optimizers["pose"].param_groups:
                group["lr"] = lr
            return random_reversal(feed.next_batch(), finetune.reverse_pairs)

        if spec.adversarial:

            def iteration(step: int) -> dict[str, torch.Tensor]:
                out = simultaneous_step(m, pose_batch(step), objective, pretrain.gp_lambda)
                if step % pretrain.n_critic == 0:  # WGAN-GP: a generator step every n_critic critic steps
                    out.update(generator_step(m, share))
                return out

            sample = sample_fn(generator, pretrain.samples, train.seed, ctx.device)
        else:

            def iteration(step: int) -> dict[str, torch.Tensor]:
                return pose_step(m, pose_batch(step), objective)

            sample = None
        schedule = loop_mod.Schedule(
            total=total,
            log_every=max(1, finetune.log_every),
            checkpoint_every=max(1, finetune.checkpoint_every),
            sample_every=finetune.sample_every if spec.adversarial else 0,
            keep_checkpoints=train.keep_checkpoints,
        )
        t0 = time.perf_counter()
        logger = LastMetrics(run)
        loop_mod.run_loop(iteration, state, schedule, ctx, checkpoint_dir, logger, f"finetune {spec.name}",
                          progress, sample)  # fmt: skip
        seconds = time.perf_counter() - t0
        if ctx.is_main:
            meta = {
                "stage": "finetune",
                "fold": fold,
                "run": spec.name,
                "variant": spec.variant,
                "loss": spec.loss,
                "step": state.step,
                "config_hash": params_hash,
                "mlflow_run_id": state.extra.get("mlflow_run_id"),
                "train_tables": dataset.names,
            }
            save_pose_model(model_path, critic, model, meta)
            run.log_artifact(model_path, "model")
            run.log_metrics({"train_seconds": seconds}, state.step)
            from wganvo.tracking import write_run_info

            write_run_info(run_info_path, run)
    except BaseException as e:
        finish(run, "KILLED" if isinstance(e, KeyboardInterrupt) else "FAILED")
        raise
    finally:
        feed.close()
    finish(run, "FINISHED")
    return RunResult(state.step, start, seconds, logger.last, state.extra.get("mlflow_run_id"), state.modules)


def _load_pretrained(path: Path, model: ModelConfig, fold: str) -> tuple[Critic, dict[str, Any]]:
    """The pretrained critic of `fold` and what identifies it; refuses another model or fold."""
    critic, _, cfg, meta = load_gan(path)
    if cfg != model:
        diffs = [f"model.{k} ({a!r} -> {b!r})" for k, a, b in _field_diffs(cfg, model)]
        raise ConfigError(f"{path}: pretrained with a different model config: {', '.join(diffs)}")
    if meta.get("fold") != fold:
        raise ConfigError(f"{path}: pretrained for fold {meta.get('fold')!r}, this run is fold {fold!r}")
    return critic, {
        "config_hash": meta.get("config_hash"),
        "step": meta.get("step"),
        "mlflow_run_id": meta.get("mlflow_run_id"),
    }


def _field_diffs(a: Any, b: Any) -> Sequence[tuple[str, Any, Any]]:
    da, db = to_dict(a), to_dict(b)
    return [(k, da[k], db.get(k)) for k in da if da[k] != db.get(k)]
