"""Shared fixtures: a seeded generator, the shared KITTI samples (when present)."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from tests.shared_data import SHARED_KITTI


@pytest.fixture
def rng() -> np.random.Generator:
    return np.random.default_rng(1234)


@pytest.fixture
def shared_kitti() -> Path:
    if not SHARED_KITTI.is_dir():
        pytest.skip("../shared/kitti is not present")
    return SHARED_KITTI
