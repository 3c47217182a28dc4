"""Shared fixtures: random poses, the shared KITTI samples (when present); the process set up before torch."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from tests.shared_data import SHARED_KITTI
from wganvo import runtime

runtime.prepare()  # the process as the commands set it up, before any test loads torch


@pytest.fixture
def rng() -> np.random.Generator:
    return np.random.default_rng(1234)


@pytest.fixture
def shared_kitti() -> Path:
    if not SHARED_KITTI.is_dir():
        pytest.skip("../shared/kitti is not present")
    return SHARED_KITTI
