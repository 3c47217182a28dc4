"""Fixtures of the evaluation tests: a rendered stereo corridor sequence in the KITTI layout."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pytest

from tests.evaluation import _plane_world

CORRIDOR_FRAMES = 40
CORRIDOR_SPEED = 2.8  # m/frame: 109 m in all, so the KITTI metric has 100 m segments
CORRIDOR_TURN = 0.012  # rad/frame


@dataclass(frozen=True)
class Corridor:
    root: Path
    sequence: str
    poses: np.ndarray  # (N, 4, 4) ground truth T_w_c0


@pytest.fixture(scope="session")
def corridor(tmp_path_factory) -> Corridor:
    """Sequence '05' of a rendered corridor, 40 stereo frames of 480x160 (rendered once)."""
    root = tmp_path_factory.mktemp("corridor")
    poses = _plane_world.s_curve(CORRIDOR_FRAMES, CORRIDOR_SPEED, CORRIDOR_TURN)
    _plane_world.write_sequence(root, "05", poses)
    return Corridor(root, "05", poses)


@pytest.fixture(scope="session")
def corridor_features(corridor):
    """SIFT features of the corridor's left and right frames."""
    from wganvo.data.features import DetectOptions
    from wganvo.data.kitti import read_sequence
    from wganvo.evaluation.baselines.sequence import detect_features

    seq = read_sequence(corridor.root, corridor.sequence, ("image_0", "image_1"), require_poses=True)
    found = detect_features(seq, DetectOptions(1000))
    return seq, list(found.left), list(found.right)
