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
            1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y),
            2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x),
            2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y),
        ],
        -1,
    )  # fmt: skip
    return R.reshape(q.shape[:-1] + (3, 3))


def matrix_to_quaternion(R: torch.Tensor) -> torch.Tensor:
    """(..., 3, 3) rotations -> (..., 4) unit quaternions with w >= 0 (Shepperd's method)."""
    m = R[..., :3, :3]
    m00, m01, m02 = m[..., 0, 0], m[..., 0, 1], m[..., 0, 2]
    m10, m11, m12 = m[..., 1, 0], m[..., 1, 1], m[..., 1, 2]
    m20, m21, m22 = m[..., 2, 0], m[..., 2, 1], m[..., 2, 2]
    cands = torch.stack(
        [
            torch.stack([1 + m00 + m11 + m22, m21 - m12, m02 - m20, m10 - m01], -1),
            torch.stack([m21 - m12, 1 + m00 - m11 - m22, m01 + m10, m02 + m20], -1),
            torch.stack([m02 - m20, m01 + m10, 1 - m00 + m11 - m22, m12 + m21], -1),
            torch.stack([m10 - m01, m02 + m20, m12 + m21, 1 - m00 - m11 + m22], -1),
        ],
        -2,
    )  # (..., 4 candidates, 4)
    diag = torch.stack([cands[..., 0, 0], cands[..., 1, 1], cands[..., 2, 2], cands[..., 3, 3]], -1)
    best = diag.argmax(-1)
    idx = best[..., None, None].expand(best.shape + (1, 4))
    q = torch.gather(cands, -2, idx).squeeze(-2)
    q = normalize_quaternion(q)
    return torch.where(q[..., :1] < 0, -q, q)


def transform_points(R: torch.Tensor, t: torch.Tensor, points: torch.Tensor) -> torch.Tensor:
    """R x + t: (..., 3, 3), (..., 3), (..., N, 3) -> (..., N, 3)."""
    return torch.einsum("...ij,...nj->...ni", R, points) + t[..., None, :]


def project(K: torch.Tensor, points: torch.Tensor, min_depth: float = 1e-6) -> torch.Tensor:
    """pi(K X) (paper, eq. 8-9): (..., 3, 3), (..., N, 3) -> (..., N, 2).

    Depths are clamped at `min_depth` so that a wildly wrong estimate cannot divide by zero.
    """
    uvw = torch.einsum("...ij,...nj->...ni", K, points)
    return uvw[..., :2] / uvw[..., 2:3].clamp_min(min_depth)
