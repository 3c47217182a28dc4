"""One optimisation step of each kind: critic (WGAN-GP), generator, pose, and the simultaneous one.

Each function takes the modules as the loop runs them (possibly DDP-wrapped or compiled), does
its forward and backward passes and optimiser step, and returns its losses as 0-d tensors (no
host sync: the loop checks and logs them in batches). Losses are computed in float32 even under
bf16 autocast.

The critic sees real and generated pairs in one forward pass (2B rows; the critic has no batch
statistics, LayerNorm is per sample, so this equals two passes) and the interpolates of the
gradient penalty (losses.gradient_penalty) in a second one.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass

import torch

from wganvo.device import autocast
from wganvo.training.feed import Batch
from wganvo.training.losses import (
    critic_loss,
    generator_loss,
    gradient_penalty,
    pose_loss,
    pose_loss_terms,
    reprojection_loss,
    sample_alpha,
    wasserstein_estimate,
)

Metrics = dict[str, torch.Tensor]


@dataclass
class StepModules:
    """The modules and optimisers of a run, as the steps use them."""

    critic: torch.nn.Module  # the Critic, or its DDP / compiled wrapper
    critic_plain: torch.nn.Module | None = None  # the same, eager and without DDP (penalty, generator step)
    generator: torch.nn.Module | None = None
    opt_critic: torch.optim.Optimizer | None = None  # trunk + value head
    opt_generator: torch.optim.Optimizer | None = None
    opt_pose: torch.optim.Optimizer | None = None  # trunk + pose head (pose head only in simultaneous)
    z_dim: int = 128
    device: torch.device = torch.device("cpu")
    bf16: bool = False
    channels_last: bool = False


@dataclass(frozen=True)
class PoseObjective:
    loss: str  # "L_beta" | "L_p"
    beta: float = 100.0  # L_beta's rotation weight (paper, eq. 3)


def _noise(m: StepModules, n: int) -> torch.Tensor:
    return torch.randn(n, m.z_dim, device=m.device)


def _generate(m: StepModules, n: int) -> torch.Tensor:
    assert m.generator is not None, "a GAN step needs the generator"
    with autocast(m.device, m.bf16):
        fake = m.generator(_noise(m, n))
    fake = fake.float()
    if m.channels_last:
        fake = fake.contiguous(memory_format=torch.channels_last)
    return fake


def _critic_forward(m: StepModules, real: torch.Tensor, heads: str):
    """Scores (and pose) of real and generated pairs, and the gradient penalty at their interpolates."""
    B = real.shape[0]
    with torch.no_grad():
        fake = _generate(m, B)
    alpha = sample_alpha(real)  # (B, 1, 1, 1): one interpolation weight per sample
    with autocast(m.device, m.bf16):
        value, t_hat, q_hat = m.critic(torch.cat([real, fake]), heads=heads)  # (2B, ...)
    value = value.float()
    s_real, s_fake = value[:B], value[B:]
    # The interpolates go through the plain critic: under DDP one wrapped forward per backward (the
    # wrapper tracks which parameters a forward used; the gradients of both passes still reach the
    # same parameters, whose DDP hooks average them over the ranks), and eager because
    # torch.compile'd graphs do not support the penalty's double backward.
    plain = m.critic_plain if m.critic_plain is not None else m.critic

    def score(x: torch.Tensor) -> torch.Tensor:
        with autocast(m.device, m.bf16):
            return plain(x, heads="value")[0].float()

    gp = gradient_penalty(score, real, fake, alpha)
    return s_real, s_fake, gp, t_hat, q_hat


def critic_step(m: StepModules, real: Batch, gp_lambda: float) -> Metrics:
    """One WGAN-GP critic update on a real batch and as many generated pairs."""
    s_real, s_fake, gp, _, _ = _critic_forward(m, real.x, heads="value")
    loss = critic_loss(s_real, s_fake) + gp_lambda * gp
    assert m.opt_critic is not None, "a critic step needs the critic optimiser"
    m.opt_critic.zero_grad(set_to_none=True)
    loss.backward()
    m.opt_critic.step()
    return {
        "critic_loss": loss.detach(),
        "gradient_penalty": gp.detach(),
        "wasserstein_estimate": wasserstein_estimate(s_real, s_fake).detach(),
    }


def generator_step(m: StepModules, batch_size: int) -> Metrics:
    """One generator update: minimise -E[D(G(z))].

    The critic is frozen for the step (no gradients of its weights are computed), and runs
    without its DDP wrapper: only the generator's gradients need averaging over ranks.
    """
    critic = m.critic_plain if m.critic_plain is not None else m.critic
    params = list(critic.parameters())
    before = [p.requires_grad for p in params]
    for p in params:
        p.requires_grad_(False)
    try:
        fake = _generate(m, batch_size)
        with autocast(m.device, m.bf16):
            value, _, _ = critic(fake, heads="value")
        loss = generator_loss(value.float())
        assert m.opt_generator is not None, "a generator step needs the generator optimiser"
        m.opt_generator.zero_grad(set_to_none=True)
        loss.backward()
    finally:
        for p, r in zip(params, before, strict=True):
            p.requires_grad_(r)
    m.opt_generator.step()
    return {"generator_loss": loss.detach()}


def pose_objective(obj: PoseObjective, t_hat: torch.Tensor, q_hat: torch.Tensor, b: Batch) -> Metrics:
    """The pose loss (key 'pose_loss') and its parts, all 0-d tensors."""
    t_hat, q_hat = t_hat.float(), q_hat.float()
    l_x, l_q = pose_loss_terms(t_hat, q_hat, b.t, b.q)
    out = {"translation_error": l_x, "rotation_error": l_q}
    if obj.loss == "L_beta":
        out["pose_loss"] = pose_loss(t_hat, q_hat, b.t, b.q, obj.beta)  # eq. 3
    else:
        assert b.points is not None and b.mask is not None, "L_p needs the batch's points"
        out["pose_loss"] = reprojection_loss(t_hat, q_hat, b.t, b.q, b.K, b.points, b.mask)  # eq. 7
    return out


def pose_step(m: StepModules, b: Batch, obj: PoseObjective) -> Metrics:
    """One supervised update of the trunk and pose head (WGANVO's second phase, Only-VO)."""
    with autocast(m.device, m.bf16):
        _, t_hat, q_hat = m.critic(b.x, heads="pose")
    out = pose_objective(obj, t_hat, q_hat, b)
    assert m.opt_pose is not None, "a pose step needs the pose optimiser"
    m.opt_pose.zero_grad(set_to_none=True)
    out["pose_loss"].backward()
    m.opt_pose.step()
    return {k: v.detach() for k, v in out.items()}


def _labelled_pose_objective(obj: PoseObjective, t_hat: torch.Tensor, q_hat: torch.Tensor, b: Batch) -> Metrics:
    """`pose_objective` over the batch's labelled pairs: an unlabelled pair (real.unlabelled, NaN labels)
    feeds only the adversarial half of a simultaneous step. A batch of labelled pairs is unchanged."""
    labelled = torch.isfinite(b.t).all(dim=1)  # (B,)
    if bool(labelled.all()):
        return pose_objective(obj, t_hat, q_hat, b)
    if not bool(labelled.any()):  # no pose this step: a zero loss that keeps the graph
        zero = (t_hat.float().sum() + q_hat.float().sum()) * 0.0
        return {"translation_error": zero.detach(), "rotation_error": zero.detach(), "pose_loss": zero}
    rows = dataclasses.replace(
        b,
        x=b.x[labelled],
        t=b.t[labelled],
        q=b.q[labelled],
        K=b.K[labelled],
        points=None if b.points is None else b.points[labelled],
        mask=None if b.mask is None else b.mask[labelled],
    )
    return pose_objective(obj, t_hat[labelled], q_hat[labelled], rows)


def simultaneous_step(m: StepModules, b: Batch, obj: PoseObjective, gp_lambda: float) -> Metrics:
    """One critic update on L_WGAN-GP + L_pose in the same step (Simult. GAN+VO, Sec. 4.3).

    The sum is minimised by one backward pass; the critic optimiser moves the trunk and value
    head, the pose optimiser the pose head (disjoint parameters, so nothing moves twice).
    """
    s_real, s_fake, gp, t_hat, q_hat = _critic_forward(m, b.x, heads="all")
    B = b.x.shape[0]
    adversarial = critic_loss(s_real, s_fake) + gp_lambda * gp
    pose = _labelled_pose_objective(obj, t_hat[:B], q_hat[:B], b)
    assert m.opt_critic is not None and m.opt_pose is not None, "a simultaneous step needs both optimisers"
    m.opt_critic.zero_grad(set_to_none=True)
    m.opt_pose.zero_grad(set_to_none=True)
    (adversarial + pose["pose_loss"]).backward()
    m.opt_critic.step()
    m.opt_pose.step()
    out = {k: v.detach() for k, v in pose.items()}
    out.update(
        critic_loss=adversarial.detach(),
        gradient_penalty=gp.detach(),
        wasserstein_estimate=wasserstein_estimate(s_real, s_fake).detach(),
    )
    return out
