"""What each kind of run trains: its modules, its optimisers and one iteration (paper, Sec. 4.3).

    run              modules                         Adam optimisers                      iteration
    pretrain         critic, generator               critic (trunk + value head),         wgan_gp_iteration
                                                     generator
    wganvo_<loss>    critic of the fold's gan.pt     pose (trunk + pose head)             pose_iteration
    only_vo_<loss>   critic, from scratch            pose (trunk + pose head)             pose_iteration
    simultaneous_*   critic and generator, scratch   critic (trunk + value head),         simultaneous_iteration
                                                     pose (pose head), generator

`scaffold.train` runs any of them; a kind of run (`RunKind`) only builds its modules and
optimisers, says what it adds to the resolved config, and names its iteration (a top-level
function below). (A *variant* is the training scheme of a finetune run, runs.py: wganvo, only_vo
or simultaneous; the pretraining is a kind of run but no variant.)

The simultaneous variant ("the adversarial training and the pose regression on the
Discriminator, simultaneously and in the same step"): every step is one critic update on
L_WGAN-GP + L_pose of one real batch, computed in one backward pass (the critic optimiser moves
the trunk and value head, the pose optimiser the pose head), and every n_critic-th step is
followed by a generator update, so a run of N steps makes N critic and N / n_critic generator
updates. The authors' code differs: each of its iterations is a generator update followed by
n_critic critic steps, and in each critic step two Adam optimisers (lr 1e-4, betas (0, 0.9)),
one per loss and each over the whole critic, apply their updates from the same forward pass; so
their 50k iterations are 250k critic steps, and the trunk gets two Adam updates a step.
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path
from typing import Any, cast

import numpy as np
import torch

from wganvo.config import ModelConfig, to_dict
from wganvo.data.pairs import PairDataset
from wganvo.device import prepare_module
from wganvo.errors import ConfigError
from wganvo.fsutil import atomic_paths, write_png
from wganvo.models import Critic, Generator, load_gan, save_gan, save_pose_model
from wganvo.models.snapshots import save_snapshot
from wganvo.training.augment import photometric, random_reversal
from wganvo.training.distributed import DistContext
from wganvo.training.feed import Feed
from wganvo.training.job import TrainJob
from wganvo.training.loop import Schedule
from wganvo.training.samples import generated_grid
from wganvo.training.steps import (
    Metrics,
    PoseObjective,
    StepModules,
    critic_step,
    generator_step,
    pose_step,
    simultaneous_step,
)

# --------------------------------------------------------------------------------------------
# Iterations


def wgan_gp_iteration(m: StepModules, feed: Feed, n_critic: int, gp_lambda: float, batch: int) -> Metrics:
    """One WGAN-GP iteration (Gulrajani et al. 2017, Alg. 1): n_critic critic steps, then a generator step.

    Logged values are the means over the critic steps; `batch` is this process's share of the batch.
    """
    window = [critic_step(m, feed.next_batch(), gp_lambda) for _ in range(n_critic)]
    out = {k: torch.stack([w[k] for w in window]).mean() for k in window[0]}
    out.update(generator_step(m, batch))
    return out


def pose_lr(step: int, total: int, lr: float, warmup: int, decay: bool) -> float:
    """The pose learning rate at `step` (1-based) of `total`: a linear warm-up over at most a quarter of
    the run, then constant or decaying linearly to 0. A pure function of the step, so a resumed run
    needs no scheduler state."""
    warmup = min(warmup, total // 4)
    out = lr * (min(1.0, step / warmup) if warmup > 0 else 1.0)
    if decay:
        out *= 1.0 - (step - 1) / total
    return out


def pose_iteration(
    m: StepModules, feed: Feed, objective: PoseObjective, lr: float, reverse: float, photometric_strength: float
) -> Metrics:
    """One supervised pose step (WGANVO's second phase, Only-VO) on a batch, some pairs played backwards,
    every pair's grey levels changed at `photometric_strength` (augment.py)."""
    assert m.opt_pose is not None, "a pose step needs the pose optimiser"
    _set_lr(m.opt_pose, lr)
    batch = photometric(random_reversal(feed.next_batch(), reverse), photometric_strength)
    return pose_step(m, batch, objective)


def simultaneous_iteration(
    step: int,
    m: StepModules,
    feed: Feed,
    objective: PoseObjective,
    lr: float,
    reverse: float,
    n_critic: int,
    gp_lambda: float,
    batch: int,
) -> Metrics:
    """One critic step on L_WGAN-GP + L_pose, and a generator step every `n_critic` steps (module docstring)."""
    assert m.opt_pose is not None, "a simultaneous step needs the pose optimiser"
    _set_lr(m.opt_pose, lr)
    out = simultaneous_step(m, random_reversal(feed.next_batch(), reverse), objective, gp_lambda)
    if step % n_critic == 0:
        out.update(generator_step(m, batch))
    return out


def _set_lr(opt: torch.optim.Optimizer, lr: float) -> None:
    for group in opt.param_groups:
        group["lr"] = lr


def adam(params, lr: float, betas: Sequence[float], fused: bool = False) -> torch.optim.Adam:
    """Adam; `fused` (train.fused_adam) updates each tensor in one kernel, about 3x faster on the CPU
    profile's 270k parameters, with results that differ in the last bits. Otherwise the for-each
    implementation, which gives bitwise the for-loop's results (torch's CPU default) in fewer calls."""
    betas = (float(betas[0]), float(betas[1]))
    if fused:
        return torch.optim.Adam(params, lr=lr, betas=betas, fused=True)
    return torch.optim.Adam(params, lr=lr, betas=betas, foreach=True)


# --------------------------------------------------------------------------------------------
# Kinds of run


class RunKind:
    """A kind of run: modules and optimisers (built on the device from the job), and its iteration."""

    modules: dict[str, torch.nn.Module]
    optimizers: dict[str, torch.optim.Optimizer]

    def __init__(self, job: TrainJob, ctx: DistContext):
        self.job, self.ctx = job, ctx
        self.share = job.train.batch // ctx.world_size  # this process's part of every batch
        self.pretrained: dict[str, Any] = {}  # what identifies the pretrained GAN a run starts from, if any

    @property
    def generator(self) -> Generator | None:
        return self.modules.get("generator")  # type: ignore[return-value]

    def config(self) -> dict[str, Any]:
        """What this kind of run adds to the job's resolved config."""
        return {}

    def schedule(self) -> Schedule:
        raise NotImplementedError

    def start_fresh(self, dataset: PairDataset) -> None:
        """Set-up of a run that starts from step 0 (not of a resumed one)."""

    def iteration(self, step: int, m: StepModules, feed: Feed) -> Metrics:
        raise NotImplementedError

    def export(self, meta: dict[str, Any]) -> None:
        """Write the run's model (rank 0, after the last step)."""
        raise NotImplementedError


class Pretrain(RunKind):
    """WGANVO's first phase: the WGAN-GP of critic and generator on the fold's pairs."""

    def __init__(self, job: TrainJob, ctx: DistContext):
        super().__init__(job, ctx)
        p = job.pretrain
        critic = prepare_module(Critic(job.model), ctx.device, job.train)
        generator = prepare_module(Generator(job.model), ctx.device, job.train)
        self.modules = {"critic": critic, "generator": generator}
        self.optimizers = {
            "critic": adam(critic.value_parameters(), p.lr, p.betas, job.train.fused_adam),
            "generator": adam(generator.parameters(), p.lr, p.betas, job.train.fused_adam),
        }

    def schedule(self) -> Schedule:
        p = self.job.pretrain
        return Schedule(
            p.iterations,
            max(1, p.log_every),
            max(1, p.checkpoint_every),
            p.sample_every,
            self.job.train.keep_checkpoints,
            p.snapshot_every if self.job.out.snapshots is not None else 0,
        )

    def snapshot(self, step: int, meta: dict[str, Any]) -> None:
        """Keep the generator of `step` in the snapshots folder (rank 0; draws no random numbers)."""
        assert self.job.out.snapshots is not None and self.generator is not None
        save_snapshot(self.job.out.snapshots, step, self.generator, self.job.model, meta)

    def iteration(self, step: int, m: StepModules, feed: Feed) -> Metrics:
        p = self.job.pretrain
        return wgan_gp_iteration(m, feed, p.n_critic, p.gp_lambda, self.share)

    def export(self, meta: dict[str, Any]) -> None:
        """The GAN and its samples belong together: written aside, renamed into place as a set (the
        GAN last, the commit point), so a failure never leaves new samples beside an old GAN."""
        out = self.job.out
        if out.samples is None:
            save_gan(out.model, self.modules["critic"], self.modules["generator"], self.job.model, meta)
            return
        with atomic_paths([out.samples, out.model]) as (tmp_samples, tmp_model):
            save_gan(tmp_model, self.modules["critic"], self.modules["generator"], self.job.model, meta)
            assert self.generator is not None, "a pretrain run has a generator"
            sample = generated_grid(self.generator, self.job.pretrain.samples, self.job.train.seed, self.ctx.device)
            write_png(tmp_samples, sample())


class PoseRegression(RunKind):
    """Supervised pose regression of the critic: `wganvo` from the fold's pretrained critic, `only_vo`
    from scratch (the same network, never trained adversarially)."""

    def __init__(self, job: TrainJob, ctx: DistContext):
        super().__init__(job, ctx)
        spec = job.spec
        assert spec is not None, "a pose regression job has a run spec"
        self.total = job.finetune.iterations[spec.name]
        self.objective = PoseObjective(spec.loss, job.finetune.beta)
        critic = Critic(job.model)  # drawn even when replaced: the RNG then stands where it always does
        if spec.needs_pretrain:
            assert job.pretrained is not None, f"{spec.name} starts from a pretrained GAN"
            critic, self.pretrained = load_pretrained(job.pretrained, job.model, job.fold)
        critic = prepare_module(critic, ctx.device, job.train)
        self.modules = {"critic": critic}
        fused = job.train.fused_adam
        self.optimizers = {"pose": adam(critic.pose_parameters(), job.finetune.lr, job.finetune.betas, fused)}

    def config(self) -> dict[str, Any]:
        if not self.pretrained:
            return {}
        return {"pretrained": {k: v for k, v in self.pretrained.items() if k != "mlflow_run_id"}}

    def schedule(self) -> Schedule:
        f = self.job.finetune
        return Schedule(self.total, max(1, f.log_every), max(1, f.checkpoint_every), 0, self.job.train.keep_checkpoints)

    def start_fresh(self, dataset: PairDataset) -> None:
        if self.job.finetune.init_bias:
            # Adam moves a bias by about lr per step: from zero, learning the mean forward motion
            # alone would take ~1/lr steps. Start the translation output there instead (reversed
            # pairs move backwards: -R^T t ~ -t, so the expected mean shrinks by 1 - 2p).
            t = np.nanmean(dataset.t, axis=0) if dataset.unlabelled else dataset.t.mean(0)  # NaN: unlabelled
            mean = torch.from_numpy(t) * (1.0 - 2.0 * self.job.finetune.reverse_pairs)
            with torch.no_grad():
                head = cast(Critic, self.modules["critic"]).pose_head
                cast(torch.nn.Linear, head[-1]).bias[:3] = mean.to(self.ctx.device)

    def lr(self, step: int) -> float:
        f = self.job.finetune
        return pose_lr(step, self.total, f.lr, f.warmup, f.lr_decay)

    def iteration(self, step: int, m: StepModules, feed: Feed) -> Metrics:
        ft = self.job.finetune
        return pose_iteration(m, feed, self.objective, self.lr(step), ft.reverse_pairs, ft.photometric)

    def export(self, meta: dict[str, Any]) -> None:
        save_pose_model(self.job.out.model, self.modules["critic"], self.job.model, meta)


class Simultaneous(PoseRegression):
    """Simult. GAN+VO: adversarial and pose losses in the same critic step, from scratch (module docstring)."""

    def __init__(self, job: TrainJob, ctx: DistContext):
        super().__init__(job, ctx)
        p, f = job.pretrain, job.finetune
        critic = cast(Critic, self.modules["critic"])
        generator = prepare_module(Generator(job.model), ctx.device, job.train)
        self.modules["generator"] = generator
        self.optimizers = {
            "critic": adam(critic.value_parameters(), p.lr, p.betas, job.train.fused_adam),
            "generator": adam(generator.parameters(), p.lr, p.betas, job.train.fused_adam),
            "pose": adam(critic.pose_head.parameters(), f.lr, f.betas, job.train.fused_adam),
        }

    def schedule(self) -> Schedule:
        f = self.job.finetune
        return Schedule(
            self.total, max(1, f.log_every), max(1, f.checkpoint_every), f.sample_every, self.job.train.keep_checkpoints
        )

    def iteration(self, step: int, m: StepModules, feed: Feed) -> Metrics:
        p = self.job.pretrain
        return simultaneous_iteration(
            step,
            m,
            feed,
            self.objective,
            self.lr(step),
            self.job.finetune.reverse_pairs,
            p.n_critic,
            p.gp_lambda,
            self.share,
        )


def run_kind_for(job: TrainJob) -> type[RunKind]:
    """The kind of the job's run, once the job is checked to have the inputs it needs."""
    spec = job.spec
    if spec is None:
        return Pretrain
    if spec.needs_points and job.data.points_dir is None:
        raise ConfigError(
            f"run {spec.name} uses L_p, which needs triangulated points (--points: the triangulate stage's output)"
        )
    if spec.name not in job.finetune.iterations:
        raise ConfigError(f"finetune.iterations: no entry for run {spec.name!r}")
    if spec.needs_pretrain and job.pretrained is None:
        raise ConfigError(
            f"run {spec.name} starts from the pretrained GAN: pass --pretrained (the pretrain stage's gan.pt)"
        )
    return Simultaneous if spec.adversarial else PoseRegression


def load_pretrained(path: Path, model: ModelConfig, fold: str) -> tuple[Critic, dict[str, Any]]:
    """The pretrained critic of `fold` and what identifies it; refuses another model or fold."""
    critic, _, cfg, meta = load_gan(path)
    if cfg != model:
        da, db = to_dict(cfg), to_dict(model)
        diffs = [f"model.{k} ({da[k]!r} -> {db.get(k)!r})" for k in da if da[k] != db.get(k)]
        raise ConfigError(f"{path}: pretrained with a different model config: {', '.join(diffs)}")
    if meta.get("fold") != fold:
        raise ConfigError(f"{path}: pretrained for fold {meta.get('fold')!r}, this run is fold {fold!r}")
    return critic, {
        "config_hash": meta.get("config_hash"),
        "step": meta.get("step"),
        "mlflow_run_id": meta.get("mlflow_run_id"),
    }
