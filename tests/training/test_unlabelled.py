"""Unlabelled pairs (real.unlabelled: NaN labels) in a simultaneous step: the pose loss is over the
labelled pairs alone, exactly pose_objective's on them; a batch without one gives a zero loss."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from wganvo.training.feed import Batch
from wganvo.training.steps import PoseObjective, _labelled_pose_objective, pose_objective


def _batch(n: int, unlabelled: list[int]) -> tuple[Batch, torch.Tensor, torch.Tensor]:
    g = torch.Generator().manual_seed(0)
    t = torch.randn(n, 3, generator=g)
    q = torch.nn.functional.normalize(torch.randn(n, 4, generator=g), dim=1).abs()
    t[unlabelled] = float("nan")
    q[unlabelled] = float("nan")
    b = Batch(x=torch.zeros(n, 2, 96, 128), t=t, q=q, K=torch.eye(3).expand(n, 3, 3), points=None, mask=None)
    t_hat = torch.randn(n, 3, generator=g, requires_grad=True)
    q_hat = torch.randn(n, 4, generator=g, requires_grad=True)
    return b, t_hat, q_hat


@pytest.mark.parametrize("unlabelled", [[], [1, 3], [0, 1, 2, 3, 4, 5]])
def test_the_pose_loss_is_over_the_labelled_pairs(unlabelled):
    obj = PoseObjective("L_beta", 100.0)
    b, t_hat, q_hat = _batch(6, unlabelled)
    out = _labelled_pose_objective(obj, t_hat, q_hat, b)
    keep = [i for i in range(6) if i not in unlabelled]
    assert all(torch.isfinite(v) for v in out.values())
    out["pose_loss"].backward()
    if not keep:
        assert float(out["pose_loss"]) == 0.0 and not t_hat.grad.any()
        return
    rows = Batch(x=b.x[keep], t=b.t[keep], q=b.q[keep], K=b.K[keep], points=None, mask=None)
    ref = pose_objective(obj, t_hat[keep], q_hat[keep], rows)
    for k, v in ref.items():
        assert float(out[k]) == pytest.approx(float(v), rel=1e-6), k
    grad = t_hat.grad.numpy()
    assert np.all(grad[unlabelled] == 0) and np.any(grad[keep] != 0)  # the unlabelled rows learn no pose
