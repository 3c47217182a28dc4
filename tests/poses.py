"""Random rigid poses for the geometry, data and metric tests."""

from __future__ import annotations

import numpy as np

from wganvo.geometry.quaternion import quaternion_to_matrix
from wganvo.geometry.se3 import make_pose


def random_poses(rng: np.random.Generator, n: int, dtype=np.float64, scale: float = 5.0) -> np.ndarray:
    q = rng.normal(size=(n, 4))
    R = quaternion_to_matrix(q)
    return make_pose(R, rng.normal(scale=scale, size=(n, 3))).astype(dtype)
