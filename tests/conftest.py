"""Shared fixtures: random poses, the shared KITTI samples (when present); the process set up before torch."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from wganvo import runtime
from wganvo.geometry.quaternion import quaternion_to_matrix
from wganvo.geometry.se3 import make_pose

runtime.prepare()  # the process as the commands set it up, before any test loads torch

ROOT = Path(__file__).resolve().parents[1]
SHARED_KITTI = ROOT.parent / "shared" / "kitti"


def random_poses(rng: np.random.Generator, n: int, dtype=np.float64, scale: float = 5.0) -> np.ndarray:
    q = rng.normal(size=(n, 4))
    R = quaternion_to_matrix(q)
    return make_pose(R, rng.normal(scale=scale, size=(n, 3))).astype(dtype)


@pytest.fixture
def rng() -> np.random.Generator:
    return np.random.default_rng(1234)


@pytest.fixture
def shared_kitti() -> Path:
    if not SHARED_KITTI.is_dir():
        pytest.skip("../shared/kitti is not present")
    return SHARED_KITTI
