"""Reversed pairs: swapped frames, the inverse motion, and L_p's points moved into the new second frame."""

from __future__ import annotations

import math

import numpy as np
import torch

from wganvo.geometry.quaternion import label_to_pose, pose_to_label
from wganvo.geometry.se3 import inverse
from wganvo.training.augment import random_reversal, reverse_pairs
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
