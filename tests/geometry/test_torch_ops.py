"""The torch versions agree with numpy and are differentiable."""

import numpy as np
import torch

from wganvo.geometry import torch_ops
from wganvo.geometry.projection import project
from wganvo.geometry.quaternion import quaternion_to_matrix


def test_agrees_with_numpy(rng):
    q = rng.normal(size=(100, 4))
    R = quaternion_to_matrix(q)
    np.testing.assert_allclose(torch_ops.quaternion_to_matrix(torch.tensor(q)).numpy(), R, atol=1e-12)
    K = np.array([[50.0, 0, 64], [0, 50, 48], [0, 0, 1]])
    X = rng.uniform([-2, -2, 5], [2, 2, 10], size=(7, 3))
    np.testing.assert_allclose(torch_ops.project(torch.tensor(K), torch.tensor(X)).numpy(), project(K, X))


def test_float32_batched_and_differentiable():
    q = torch.randn(8, 5, 4, dtype=torch.float32, requires_grad=True)
    R = torch_ops.quaternion_to_matrix(q)
    assert R.shape == (8, 5, 3, 3) and R.dtype == torch.float32
    R.sum().backward()
    assert q.grad is not None and torch.isfinite(q.grad).all()


def test_align_quaternion_sign():
    ref = torch.tensor([[1.0, 0, 0, 0]])
    q = torch.tensor([[-0.99, 0.1, 0, 0]])
    out = torch_ops.align_quaternion_sign(q, ref)
    assert out[0, 0] > 0
