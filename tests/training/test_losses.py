"""The losses: WGAN-GP terms, the per-sample gradient penalty, L_beta (eq. 1-3) and L_p (eq. 7-9)."""

from __future__ import annotations

import math

import pytest
import torch

from wganvo.config import ModelConfig
from wganvo.geometry.quaternion import matrix_to_quaternion
from wganvo.models import Critic, Generator
from wganvo.training.feed import Batch
from wganvo.training.losses import (
    critic_loss,
    generator_loss,
    gradient_penalty,
    interpolate,
    pose_loss,
    pose_loss_terms,
    reprojection_loss,
    sample_alpha,
    wasserstein_estimate,
)
from wganvo.training.steps import StepModules, _critic_forward

# The 128x96 image's intrinsics of a KITTI-like camera (f ~ 184 px after crop and resize).
K128 = torch.tensor([[184.0, 0.0, 63.5], [0.0, 184.0, 47.5], [0.0, 0.0, 1.0]])


def test_wgan_terms():
    real = torch.tensor([[2.0], [4.0]])
    fake = torch.tensor([[-1.0], [0.0]])
    assert critic_loss(real, fake).item() == pytest.approx(-0.5 - 3.0)
    assert generator_loss(fake).item() == pytest.approx(0.5)
    assert wasserstein_estimate(real, fake).item() == pytest.approx(3.5)


def test_alpha_is_one_draw_per_sample():
    real = torch.zeros(6, 2, 4, 5)
    alpha = sample_alpha(real, torch.Generator().manual_seed(0))
    assert alpha.shape == (6, 1, 1, 1)
    assert len(set(alpha.flatten().tolist())) == 6
    fake = torch.ones_like(real)
    x = interpolate(real, fake, alpha)
    # Every pixel of sample b sits at the same point of the segment between its real and fake pair.
    torch.testing.assert_close(x, (1 - alpha).expand_as(x))


def test_gradient_penalty_of_a_linear_critic_is_exact():
    # D(x) = <w, x>: the gradient is w everywhere, so GP = (||w|| - 1)^2 whatever the interpolates.
    w = torch.randn(2, 3, 4, generator=torch.Generator().manual_seed(0))
    real, fake = torch.randn(5, 2, 3, 4), torch.randn(5, 2, 3, 4)
    gp = gradient_penalty(lambda x: (x * w).flatten(1).sum(1, keepdim=True), real, fake)
    assert gp.item() == pytest.approx((w.norm().item() - 1) ** 2, rel=1e-5)


def test_gradient_penalty_norm_is_over_the_whole_flattened_sample():
    # D(x) = sum(x^2) / 2: grad = x_hat. The norm must be over all of a sample's C*H*W values; a norm
    # over the channel axis only (a common bug) gives another number.
    real = torch.randn(4, 2, 3, 5, generator=torch.Generator().manual_seed(1))
    fake = torch.randn(4, 2, 3, 5, generator=torch.Generator().manual_seed(2))
    alpha = torch.rand(4, 1, 1, 1, generator=torch.Generator().manual_seed(3))
    gp = gradient_penalty(lambda x: 0.5 * (x**2).flatten(1).sum(1, keepdim=True), real, fake, alpha)
    x_hat = interpolate(real, fake, alpha)
    expected = ((x_hat.flatten(1).norm(dim=1) - 1) ** 2).mean()
    wrong = ((x_hat.norm(dim=1) - 1) ** 2).mean()
    assert gp.item() == pytest.approx(expected.item(), rel=1e-6)
    assert abs(gp.item() - wrong.item()) > 1e-3


def test_gradient_penalty_trains_the_critic():
    critic = Critic(ModelConfig(width=0.125))
    real, fake = torch.rand(2, 2, 96, 128), torch.rand(2, 2, 96, 128)
    gp = gradient_penalty(lambda x: critic(x, heads="value")[0], real, fake)
    gp.backward()
    assert critic.trunk[0].weight.grad is not None and critic.trunk[0].weight.grad.abs().sum() > 0


def test_training_step_penalty_equals_the_reference_function():
    torch.manual_seed(0)
    cfg = ModelConfig(width=0.125)
    critic, gen = Critic(cfg), Generator(cfg)
    m = StepModules(critic=critic, generator=gen)
    real = torch.rand(3, 2, 96, 128) * 2 - 1
    state = torch.get_rng_state()
    _, _, got, _, _ = _critic_forward(m, real, heads="value")
    torch.set_rng_state(state)  # the same fake pairs and alphas again
    with torch.no_grad():
        fake = gen(torch.randn(3, cfg.z_dim))
    alpha = sample_alpha(real)
    reference = gradient_penalty(lambda x: critic(x, heads="value")[0], real, fake, alpha)
    assert got.item() == pytest.approx(reference.item(), rel=1e-5)


def _yaw_quaternion(angle: float) -> torch.Tensor:
    return torch.tensor([math.cos(angle / 2), 0.0, math.sin(angle / 2), 0.0])


def test_pose_loss_is_l_beta():
    t = torch.tensor([[0.0, 0.0, 1.0]])
    t_hat = torch.tensor([[0.0, 0.3, 1.4]])  # 0.5 m off
    q = _yaw_quaternion(0.1)[None]
    q_hat = _yaw_quaternion(0.12)[None]
    l_x, l_q = pose_loss_terms(t_hat, q_hat, t, q)
    assert l_x.item() == pytest.approx(0.5)
    assert l_q.item() == pytest.approx((q - q_hat).norm().item())
    assert pose_loss(t_hat, q_hat, t, q, beta=100.0).item() == pytest.approx(0.5 + 100 * l_q.item())


def test_pose_loss_treats_q_and_minus_q_as_one_rotation():
    t = torch.zeros(1, 3)
    q = _yaw_quaternion(0.05)[None]
    same = pose_loss(t, -q, t, q)
    assert same.item() == pytest.approx(0.0, abs=1e-7)
    # An estimate 0.02 rad off costs the same whichever sign it comes with, and that cost is the
    # distance to the nearer sign, not the ~2 of the far one.
    q_hat = _yaw_quaternion(0.07)[None]
    near = pose_loss(t, q_hat, t, q, beta=100.0).item()
    assert pose_loss(t, -q_hat, t, q, beta=100.0).item() == pytest.approx(near)
    assert near == pytest.approx(100 * (q - q_hat).norm().item()) and 0 < near < 10


def test_pose_loss_is_a_batch_mean():
    t = torch.zeros(2, 3)
    t_hat = torch.tensor([[1.0, 0, 0], [3.0, 0, 0]])
    q = torch.tensor([[1.0, 0, 0, 0]]).repeat(2, 1)
    assert pose_loss(t_hat, q, t, q).item() == pytest.approx(2.0)


def test_reprojection_loss_of_a_translation_error_in_pixels():
    # A point 10 m ahead; the estimate is 1 m off sideways: its projection moves by f * 1 / 10 px.
    points = torch.tensor([[[0.0, 0.0, 10.0]]])
    mask = torch.ones(1, 1, dtype=torch.bool)
    q = torch.tensor([[1.0, 0, 0, 0]])
    t = torch.tensor([[0.0, 0.0, 0.0]])
    t_hat = torch.tensor([[1.0, 0.0, 0.0]])
    loss = reprojection_loss(t_hat, q, t, q, K128[None], points, mask)
    assert loss.item() == pytest.approx(18.4, rel=1e-5)
    assert reprojection_loss(t, q, t, q, K128[None], points, mask).item() == pytest.approx(0.0)
    # The calibration matters: a camera of twice the focal length sees twice the pixel error.
    K2 = K128.clone()
    K2[0, 0] *= 2
    K2[1, 1] *= 2
    assert reprojection_loss(t_hat, q, t, q, K2[None], points, mask).item() == pytest.approx(36.8, rel=1e-5)


def test_reprojection_loss_moves_frame_j_points_by_T_i_j():
    # Points of frame j in camera-j coordinates are moved into camera i by the true T_i_j = [R | t]:
    # with the estimate equal to the inverse motion the loss is large, with the true one zero.
    R = torch.tensor([[math.cos(0.2), 0.0, math.sin(0.2)], [0.0, 1.0, 0.0], [-math.sin(0.2), 0.0, math.cos(0.2)]])
    q = torch.from_numpy(matrix_to_quaternion(R.double().numpy())).float()[None]
    t = torch.tensor([[0.2, 0.0, 1.5]])
    q_inv = torch.from_numpy(matrix_to_quaternion(R.T.double().numpy())).float()[None]
    t_inv = -(R.T @ t[0])[None]
    points = torch.tensor([[[1.0, 0.5, 12.0], [-2.0, -0.3, 20.0], [0.5, 1.0, 8.0]]])
    mask = torch.ones(1, 3, dtype=torch.bool)
    assert reprojection_loss(t, q, t, q, K128[None], points, mask).item() == pytest.approx(0.0, abs=1e-4)
    assert reprojection_loss(t_inv, q_inv, t, q, K128[None], points, mask).item() > 20.0


def test_reprojection_loss_ignores_padding_and_pairs_without_points():
    q = torch.tensor([[1.0, 0, 0, 0]]).repeat(3, 1)
    t = torch.zeros(3, 3)
    t_hat = torch.tensor([[1.0, 0, 0], [0.5, 0, 0], [2.0, 0, 0]], requires_grad=True)
    points = torch.tensor(
        [
            [[0.0, 0.0, 10.0], [float("nan"), float("nan"), float("nan")]],  # one real point, one NaN pad
            [[0.0, 0.0, 5.0], [0.0, 0.0, 10.0]],  # two real points
            [[0.0, 0.0, 0.0], [0.0, 0.0, 0.0]],  # no points at all (a zero-depth pad)
        ]
    )
    mask = torch.tensor([[True, False], [True, True], [False, False]])
    loss = reprojection_loss(t_hat, q, t, q, K128.expand(3, 3, 3), points, mask)
    pair0 = 18.4
    pair1 = (184.0 * 0.5 / 5 + 184.0 * 0.5 / 10) / 2  # mean over its own points
    assert loss.item() == pytest.approx((pair0 + pair1) / 2, rel=1e-5)  # the empty pair adds nothing
    loss.backward()
    assert torch.isfinite(t_hat.grad).all()
    assert t_hat.grad[2].abs().sum() == 0


def test_pose_objectives_on_a_batch():
    from wganvo.training.steps import PoseObjective, pose_objective

    b = Batch(
        x=torch.zeros(1, 2, 96, 128),
        t=torch.tensor([[0.0, 0.0, 1.0]]),
        q=torch.tensor([[1.0, 0, 0, 0]]),
        K=K128[None],
        points=torch.tensor([[[0.0, 0.0, 10.0]]]),
        mask=torch.ones(1, 1, dtype=torch.bool),
    )
    t_hat, q_hat = torch.tensor([[1.0, 0.0, 1.0]]), torch.tensor([[1.0, 0, 0, 0]])
    beta = pose_objective(PoseObjective("L_beta", 100.0), t_hat, q_hat, b)
    lp = pose_objective(PoseObjective("L_p"), t_hat, q_hat, b)
    assert beta["pose_loss"].item() == pytest.approx(1.0)
    # T_i_j moves the point into camera i, 1 m behind camera j: it sits at z = 11 there.
    assert lp["pose_loss"].item() == pytest.approx(184.0 / 11.0, rel=1e-5)
    assert lp["translation_error"].item() == pytest.approx(1.0)
