"""Reversed pairs: a training pair played backwards, (j, i) with the inverse motion T_j_i.

Not in the paper: an option (`finetune.reverse_pairs`, the probability per pair; 0 in the paper
profile) for small datasets. A network that sees the same two frames with opposite labels,
depending on their order, cannot regress the motion from the appearance of a place and has to
read the motion between the frames: on the CPU profile's few thousand pairs this is what makes
the pose generalise to the held-out sequence instead of being memorised.

For the pair (i, j) with T_i_j = [R | t] the reversed pair is (j, i) with
    T_j_i = [R^T | -R^T t],  q_j_i = conj(q_i_j) = (w, -x, -y, -z)  (w >= 0 stays w >= 0),
and L_p's points, given in camera j, are moved into camera i with the true motion, X_i = R X_j + t,
so they are again the second frame's points in its own coordinates (eq. 7).
"""

from __future__ import annotations

import dataclasses

import torch

from wganvo.geometry.torch_ops import quaternion_to_matrix, transform_points
from wganvo.training.feed import Batch


def reverse_pairs(b: Batch, select: torch.Tensor) -> Batch:
    """A new Batch where the pairs with `select` (B,) bool are reversed (see the module docstring)."""
    if not bool(select.any()):
        return b
    sel = select.to(b.x.device)
    R = quaternion_to_matrix(b.q)  # (B, 3, 3)
    t_rev = -(R.transpose(-1, -2) @ b.t[..., None])[..., 0]  # (B, 3)
    q_rev = b.q * b.q.new_tensor([1.0, -1.0, -1.0, -1.0])
    out = dataclasses.replace(
        b,
        x=torch.where(sel[:, None, None, None], b.x.flip(1), b.x),
        t=torch.where(sel[:, None], t_rev, b.t),
        q=torch.where(sel[:, None], q_rev, b.q),
    )
    if b.points is not None:
        moved = transform_points(R, b.t, b.points)  # (B, P, 3) in camera i
        out = dataclasses.replace(out, points=torch.where(sel[:, None, None], moved, b.points))
    return out


def random_reversal(b: Batch, probability: float) -> Batch:
    """Reverse each pair with `probability` (draws from torch's global CPU generator: resumable)."""
    if probability <= 0:
        return b
    return reverse_pairs(b, torch.rand(len(b)) < probability)
