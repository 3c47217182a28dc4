"""Reversed pairs: swapped frames, the inverse motion, and L_p's points moved into the new second frame.
Photometric changes: one tone curve and gain a pair, an exposure step a frame, the labels untouched."""

from __future__ import annotations

import math

import numpy as np
import torch

from wganvo.geometry.quaternion import label_to_pose, pose_to_label
from wganvo.geometry.se3 import inverse
from wganvo.training.augment import photometric, random_reversal, reverse_pairs
from wganvo.training.feed import Batch
from wganvo.training.losses import reprojection_loss

K = torch.tensor([[184.0, 0.0, 63.5], [0.0, 184.0, 47.5], [0.0, 0.0, 1.0]])


def _batch() -> Batch:
    a = 0.05
    R = np.array([[math.cos(a), 0, math.sin(a)], [0, 1, 0], [-math.sin(a), 0, math.cos(a)]])
    T = np.eye(4)
    T[:3, :3], T[:3, 3] = R, [0.1, 0.0, 1.2]
    label = torch.tensor(pose_to_label(np.stack([T, np.eye(4)])), dtype=torch.float32)
    x = torch.stack([torch.stack([torch.full((96, 128), -0.5), torch.full((96, 128), 0.5)])] * 2)
    points = torch.tensor([[[1.0, 0.5, 12.0], [-2.0, 0.0, 20.0]]] * 2)
    return Batch(
        x=x, t=label[:, :3], q=label[:, 3:], K=K.expand(2, 3, 3), points=points, mask=torch.ones(2, 2, dtype=torch.bool)
    )


def test_reversed_pair_has_swapped_frames_and_the_inverse_motion():
    b = _batch()
    r = reverse_pairs(b, torch.tensor([True, False]))
    assert torch.equal(r.x[0, 0], b.x[0, 1]) and torch.equal(r.x[0, 1], b.x[0, 0])
    assert torch.equal(r.x[1], b.x[1]) and torch.equal(r.t[1], b.t[1])  # not selected: unchanged
    T = label_to_pose(torch.cat([b.t, b.q], 1).double().numpy())[0]
    T_rev = label_to_pose(torch.cat([r.t, r.q], 1).double().numpy())[0]
    np.testing.assert_allclose(T_rev, inverse(T), atol=1e-6)
    assert r.q[0, 0] >= 0
    # The counter-example: keeping t and only inverting R is not the inverse motion.
    assert not np.allclose(T_rev[:3, 3], T[:3, 3], atol=1e-3)


def test_reversed_points_are_the_second_frames_and_reproject_exactly():
    b = _batch()
    r = reverse_pairs(b, torch.tensor([True, True]))
    # With the true (reversed) motion as the estimate the loss is zero: the points were moved into
    # camera i, whose frame is now the second one.
    assert reprojection_loss(r.t, r.q, r.t, r.q, r.K, r.points, r.mask).item() < 1e-4
    T = label_to_pose(torch.cat([b.t, b.q], 1).double().numpy())[0]
    X_i = (T[:3, :3] @ b.points[0].double().numpy().T).T + T[:3, 3]
    np.testing.assert_allclose(r.points[0].numpy(), X_i, atol=1e-5)


def test_random_reversal_draws_from_the_global_generator():
    torch.manual_seed(3)
    a = random_reversal(_batch(), 0.5)
    torch.manual_seed(3)
    b = random_reversal(_batch(), 0.5)
    assert torch.equal(a.t, b.t) and torch.equal(a.x, b.x)
    assert random_reversal(_batch(), 0.0).t.equal(_batch().t)


def _grey_batch(n: int = 64) -> Batch:
    """n pairs whose two frames are the same horizontal ramp over [-1, 1]."""
    ramp = torch.linspace(-1.0, 1.0, 128).expand(96, 128)
    b = _batch()
    return Batch(
        x=ramp.expand(n, 2, 96, 128).clone(),
        t=b.t[:1].expand(n, 3).clone(),
        q=b.q[:1].expand(n, 4).clone(),
        K=K.expand(n, 3, 3),
        points=b.points[:1].expand(n, 2, 3).clone(),
        mask=torch.ones(n, 2, dtype=torch.bool),
    )


def test_photometric_off_is_the_batch_itself_and_draws_nothing():
    b = _grey_batch()
    torch.manual_seed(5)
    assert photometric(b, 0.0) is b
    after = torch.rand(3)
    torch.manual_seed(5)
    assert torch.equal(after, torch.rand(3))  # the default keeps every later draw, so the old bits


def test_photometric_changes_grey_levels_within_the_stated_ranges_and_keeps_the_labels():
    s = 0.5
    b = _grey_batch()
    torch.manual_seed(0)
    out = photometric(b, s)
    assert torch.equal(out.t, b.t) and torch.equal(out.q, b.q) and torch.equal(out.points, b.points)
    assert out.x.min() >= -1.0 and out.x.max() <= 1.0
    u = (out.x[:, :, 0, 64] + 1) / 2  # the ramp's middle column, grey 0.504
    u0 = (b.x[0, 0, 0, 64].item() + 1) / 2
    low = (1 - s / 2) * (1 - s / 10) * u0 ** (1 + s) - s / 10
    high = (1 + s / 2) * (1 + s / 10) * u0 ** (1 / (1 + s)) + s / 10
    assert bool(((u >= low - 1e-6) & (u <= high + 1e-6)).all())
    assert float(u.std()) > 0.05  # the pairs differ from each other
    # a monotone tone curve: the ramp stays a ramp (non-decreasing) in every frame
    assert bool((out.x[:, :, 0, 1:] >= out.x[:, :, 0, :-1] - 1e-6).all())


def test_a_pairs_two_frames_share_the_tone_curve_and_differ_by_an_exposure_step():
    """The two frames of a pair differ only by their exposure steps (|e_1 - e_2| <= s/5, so at most
    s/5 * a * u**g between them); a convention drawing each frame's curve on its own fails this."""
    s = 0.5
    b = _grey_batch(256)
    torch.manual_seed(1)
    out = photometric(b, s)
    u = (out.x + 1) / 2
    mid = u[:, :, 0, 64]  # unclipped: the middle grey stays inside [0, 1] at this strength
    diff = (mid[:, 0] - mid[:, 1]).abs()
    bound = s / 5 * (1 + s / 2) * (1 + s / 10) * mid.max(1).values
    assert bool((diff <= bound + 1e-6).all())
    assert float(diff.max()) > 0.0  # an exposure step there is
    spread = (mid[:, 0] - mid[:, 0].mean()).abs().max()
    assert float(spread) > 2 * float(diff.max())  # pairs differ far more than a pair's frames


def test_photometric_repeats_with_the_seed_and_keeps_the_memory_format():
    b = _grey_batch(4)
    b = Batch(**{**b.__dict__, "x": b.x.contiguous(memory_format=torch.channels_last)})
    torch.manual_seed(2)
    one = photometric(b, 0.3)
    torch.manual_seed(2)
    two = photometric(b, 0.3)
    assert torch.equal(one.x, two.x) and not torch.equal(one.x, b.x)
    assert one.x.is_contiguous(memory_format=torch.channels_last)
    assert photometric(_grey_batch(4), 0.3).x.is_contiguous()
