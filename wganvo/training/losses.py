"""The training losses, as small pure functions.

- WGAN-GP (Gulrajani et al. 2017): the critic minimises E[D(fake)] - E[D(real)] + lambda * GP, the
  generator minimises -E[D(fake)]; GP = E[(||grad_x D(x_hat)||_2 - 1)^2] on per-sample random
  interpolates x_hat between real and generated pairs.
- Pose (paper, eq. 1-3): L_beta = ||t - t_hat||_2 + beta ||q - q_hat||_2, with the target quaternion's
  sign aligned to the estimate (q and -q are the same rotation).
- Reprojection (paper, eq. 7-9, after Kendall & Cipolla 2017): L_p = mean over the points G_n of
  frame n of || pi(K (R x + t)) - pi(K (R_hat x + t_hat)) ||_2, in pixels of the 128x96 image.

Every function returns the batch mean as a 0-d tensor; none changes its inputs.
"""

from __future__ import annotations

from collections.abc import Callable

import torch

from wganvo.geometry.torch_ops import align_quaternion_sign, project, quaternion_to_matrix, transform_points


def critic_loss(real_scores: torch.Tensor, fake_scores: torch.Tensor) -> torch.Tensor:
    """E[D(fake)] - E[D(real)] (the WGAN critic's loss, without the penalty): (B, 1), (B, 1) -> ()."""
    return fake_scores.mean() - real_scores.mean()


def generator_loss(fake_scores: torch.Tensor) -> torch.Tensor:
    """-E[D(G(z))]: (B, 1) -> ()."""
    return -fake_scores.mean()


def wasserstein_estimate(real_scores: torch.Tensor, fake_scores: torch.Tensor) -> torch.Tensor:
    """E[D(real)] - E[D(fake)], the critic's estimate of the Wasserstein-1 distance: () ."""
    return real_scores.mean() - fake_scores.mean()


def interpolate(real: torch.Tensor, fake: torch.Tensor, alpha: torch.Tensor) -> torch.Tensor:
    """alpha real + (1 - alpha) fake, per sample: (B, C, H, W) x2, alpha (B, 1, 1, 1) -> (B, C, H, W)."""
    return alpha * real + (1.0 - alpha) * fake


def sample_alpha(real: torch.Tensor, generator: torch.Generator | None = None) -> torch.Tensor:
    """One U(0, 1) interpolation weight per sample: (B, ...) -> (B, 1, 1, 1)."""
    shape = (real.shape[0],) + (1,) * (real.dim() - 1)
    return torch.rand(shape, generator=generator, device=real.device, dtype=real.dtype)


def gradient_penalty(
    critic_value: Callable[[torch.Tensor], torch.Tensor],
    real: torch.Tensor,
    fake: torch.Tensor,
    alpha: torch.Tensor | None = None,
) -> torch.Tensor:
    """E[(||grad D(x_hat)||_2 - 1)^2] over interpolates x_hat (WGAN-GP, Gulrajani et al. 2017, Alg. 1).

    `critic_value` maps (B, C, H, W) to scores (B, 1); `alpha` (B, 1, 1, 1) defaults to one U(0, 1)
    draw per sample. The norm is over each sample's whole flattened gradient. The result keeps its
    graph (create_graph), so the penalty trains the critic.
    """
    if alpha is None:
        alpha = sample_alpha(real)
    x_hat = interpolate(real.detach(), fake.detach(), alpha).requires_grad_(True)
    scores = critic_value(x_hat)
    (grad,) = torch.autograd.grad(scores.sum(), x_hat, create_graph=True)
    norms = grad.flatten(1).norm(2, dim=1)  # (B,)
    return ((norms - 1.0) ** 2).mean()


def pose_loss_terms(
    t_hat: torch.Tensor, q_hat: torch.Tensor, t: torch.Tensor, q: torch.Tensor
) -> tuple[torch.Tensor, torch.Tensor]:
    """(L_x, L_q) batch means (paper, eq. 1-2): (B, 3), (B, 4), (B, 3), (B, 4) -> (), ().

    The target q is sign-aligned to q_hat first, so an estimate near -q is not penalised.
    """
    q_target = align_quaternion_sign(q, q_hat.detach())
    l_x = (t - t_hat).norm(2, dim=-1).mean()
    l_q = (q_target - q_hat).norm(2, dim=-1).mean()
    return l_x, l_q


def pose_loss(
    t_hat: torch.Tensor, q_hat: torch.Tensor, t: torch.Tensor, q: torch.Tensor, beta: float = 100.0
) -> torch.Tensor:
    """L_beta = L_x + beta L_q (paper, eq. 3; beta = 100 in the paper): batch mean, ()."""
    l_x, l_q = pose_loss_terms(t_hat, q_hat, t, q)
    return l_x + beta * l_q


def reprojection_loss(
    t_hat: torch.Tensor,
    q_hat: torch.Tensor,
    t: torch.Tensor,
    q: torch.Tensor,
    K: torch.Tensor,
    points: torch.Tensor,
    mask: torch.Tensor,
    min_depth: float = 0.1,
) -> torch.Tensor:
    """L_p (paper, eq. 7-9): mean reprojection distance in pixels, averaged over the batch.

    t, q (B, 3), (B, 4) are the true T_i_j = [R | t], t_hat, q_hat the estimate; K (B, 3, 3) is the
    128x96 image's calibration; points (B, P, 3) are frame j's triangulated points in camera-j
    coordinates (the set G_n), padded, with mask (B, P) true for real points. Each pair's loss is
    the mean over its own points; pairs without points are left out of the batch mean (they add
    nothing). Depths of the moved points are clamped at `min_depth` metres, so a wild estimate
    cannot divide by zero.
    """
    # Padded slots may hold anything (zeros, NaN): move them to a harmless point in front of the
    # camera, so that neither the loss nor its gradient sees them.
    safe = points.new_tensor([0.0, 0.0, 10.0])
    points = torch.where(mask[..., None], points, safe)
    R = quaternion_to_matrix(q)
    R_hat = quaternion_to_matrix(q_hat)
    uv = project(K, transform_points(R, t, points), min_depth)  # (B, P, 2)
    uv_hat = project(K, transform_points(R_hat, t_hat, points), min_depth)  # (B, P, 2)
    dist = (uv - uv_hat).norm(2, dim=-1)  # (B, P)
    m = mask.to(dist.dtype)
    dist = dist * m
    counts = m.sum(-1)  # (B,)
    per_pair = dist.sum(-1) / counts.clamp_min(1.0)
    has_points = (counts > 0).to(dist.dtype)
    return (per_pair * has_points).sum() / has_points.sum().clamp_min(1.0)
