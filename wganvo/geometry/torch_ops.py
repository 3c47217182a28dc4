"""Batched, differentiable torch versions of the geometry the training losses need.

Same conventions as the numpy modules: q = (w, x, y, z), `T_a_b` maps frame b to frame a, shapes
batched over leading dimensions; dtype and device follow the input.
"""

from __future__ import annotations

import torch


def normalize_quaternion(q: torch.Tensor, eps: float = 1e-12) -> torch.Tensor:
    """(..., 4) -> (..., 4) of unit length."""
    return q / q.norm(dim=-1, keepdim=True).clamp_min(eps)


def align_quaternion_sign(q: torch.Tensor, reference: torch.Tensor) -> torch.Tensor:
    """q or -q, whichever is nearer to `reference` (q and -q are the same rotation): (..., 4)."""
    sign = torch.where((q * reference).sum(-1, keepdim=True) < 0, -1.0, 1.0).to(q.dtype)
    return q * sign


def quaternion_to_matrix(q: torch.Tensor) -> torch.Tensor:
    """(..., 4) quaternions (normalised first) -> (..., 3, 3) rotation matrices."""
    q = normalize_quaternion(q)
    w, x, y, z = q.unbind(-1)
    R = torch.stack(
        [
            1 - 2 * (y * y + z * z),
            2 * (x * y - w * z),
            2 * (x * z + w * y),
            2 * (x * y + w * z),
            1 - 2 * (x * x + z * z),
            2 * (y * z - w * x),
            2 * (x * z - w * y),
            2 * (y * z + w * x),
            1 - 2 * (x * x + y * y),
        ],
        -1,
    )
    return R.reshape(q.shape[:-1] + (3, 3))


def transform_points(R: torch.Tensor, t: torch.Tensor, points: torch.Tensor) -> torch.Tensor:
    """R x + t: (..., 3, 3), (..., 3), (..., N, 3) -> (..., N, 3)."""
    return torch.einsum("...ij,...nj->...ni", R, points) + t[..., None, :]


def project(K: torch.Tensor, points: torch.Tensor, min_depth: float = 1e-6) -> torch.Tensor:
    """pi(K X) (paper, eq. 8-9): (..., 3, 3), (..., N, 3) -> (..., N, 2).

    Depths are clamped at `min_depth` so that a wildly wrong estimate cannot divide by zero.
    """
    uvw = torch.einsum("...ij,...nj->...ni", K, points)
    return uvw[..., :2] / uvw[..., 2:3].clamp_min(min_depth)
