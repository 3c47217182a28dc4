"""Trajectories of the synthetic world: car-like, KITTI's frames, one motorway sequence."""

from __future__ import annotations

import functools

import numpy as np
import pytest

from wganvo.config import KITTI_SEQUENCES, SyntheticConfig
from wganvo.data.synthetic import make_trajectory_for
from wganvo.data.synthetic.motion import URBAN, make_trajectory
from wganvo.data.synthetic.rig import CAMERA_HEIGHT, FRAME_RATE
from wganvo.geometry.se3 import orthonormality_error, relative_poses, rotation_angle

CFG = SyntheticConfig()


@functools.cache
def _trajectory(sid: str, seed: int = 0):
    return make_trajectory_for(sid, SyntheticConfig(seed=seed))


def _speeds(poses: np.ndarray) -> np.ndarray:
    return np.linalg.norm(np.diff(poses[:, :3, 3], axis=0), axis=1) * FRAME_RATE


@pytest.mark.parametrize("sid", KITTI_SEQUENCES)
def test_every_sequence_is_a_car_on_the_road(sid):
    tr = _trajectory(sid)
    poses = tr.poses
    assert poses.shape == (CFG.frames, 4, 4)
    assert np.array_equal(poses[0], np.eye(4))  # KITTI: the world is camera 0 at frame 0
    np.testing.assert_allclose(tr.times, np.arange(CFG.frames) / FRAME_RATE)
    assert orthonormality_error(poses[:, :3, :3]).max() < 1e-8
    # The camera rides 1.65 m above the road y = +1.65: its own height stays within suspension travel,
    # and its down axis stays within a degree or two of the world's.
    assert np.abs(poses[:, 1, 3]).max() < 0.02
    tilt = np.degrees(np.arccos(np.clip(poses[:, 1, 1], -1, 1)))
    assert tilt.max() < 2.0
    speed = _speeds(poses)
    assert speed.min() >= 0 and speed.max() <= 25.0
    if sid == "01":  # the motorway, as KITTI 01
        assert speed.min() > 60 / 3.6
    else:
        assert speed.max() < 60 / 3.6
    # Car-like: continuous speed and steering (bounded acceleration and change of yaw rate).
    assert np.abs(np.diff(speed)).max() * FRAME_RATE < 4.0
    yaw_rate = np.diff(np.unwrap(np.arctan2(poses[:, 0, 2], poses[:, 2, 2]))) * FRAME_RATE
    assert np.abs(np.diff(yaw_rate)).max() * FRAME_RATE < 2.0  # rad/s^2
    assert CAMERA_HEIGHT == 1.65


def test_the_dataset_has_turns_both_ways_straights_stops_and_starts():
    turns, stops, straights = set(), 0, 0
    for sid in KITTI_SEQUENCES:
        poses = _trajectory(sid).poses
        yaw_rate = np.diff(np.unwrap(np.arctan2(poses[:, 0, 2], poses[:, 2, 2]))) * FRAME_RATE
        turns |= {int(np.sign(r)) for r in yaw_rate if abs(r) > np.radians(15)}  # > 15 deg/s
        speed = _speeds(poses)
        stops += bool(speed.min() < 0.5 and speed.max() > 5)
        straights += bool((np.abs(yaw_rate) < np.radians(1)).sum() >= 20)
    assert turns == {-1, 1}  # left (heading decreasing: x is right) and right
    assert stops >= 2 and straights >= 5


def test_sharp_turns_are_driven_slowly():
    for sid in KITTI_SEQUENCES:
        rel = relative_poses(_trajectory(sid).poses)
        speed = np.linalg.norm(rel[:, :3, 3], axis=1) * FRAME_RATE
        yaw_rate = rotation_angle(rel) * FRAME_RATE
        lateral = speed * yaw_rate  # v^2 kappa
        assert lateral.max() < 3.5, sid  # m/s^2


def test_trajectories_follow_the_seed_and_the_sequence():
    a = _trajectory("04")
    assert np.array_equal(a.poses, make_trajectory_for("04", CFG).poses)  # same seed, same poses
    assert not np.allclose(a.poses, _trajectory("05").poses)  # each sequence its own
    assert not np.allclose(a.poses, _trajectory("04", seed=1).poses)  # the seed matters


def test_short_and_invalid_lengths():
    assert make_trajectory(np.random.default_rng(0), 1, URBAN).poses.shape == (1, 4, 4)
    with pytest.raises(ValueError):
        make_trajectory(np.random.default_rng(0), 0, URBAN)


def test_turn_radius_sets_the_sharp_turns_and_the_default_keeps_the_world():
    """data.synthetic.turn_radius: the default is URBAN's own range (the same poses, bit for bit); KITTI's
    5-18 m corners turn faster than any pair of the default world, still under the lateral-acceleration limit."""
    import dataclasses

    from wganvo.data.synthetic.dataset import _STREAM_MOTION, _rng

    assert CFG.turn_radius == URBAN.turn_radius
    for sid in ("00", "03"):
        before = make_trajectory(_rng(CFG, sid, _STREAM_MOTION), CFG.frames, URBAN).poses
        assert np.array_equal(_trajectory(sid).poses, before)
    tight = dataclasses.replace(CFG, turn_radius=(5.0, 18.0))
    fastest = {}
    for name, cfg in (("default", CFG), ("tight", tight)):
        rates = [np.degrees(rotation_angle(relative_poses(make_trajectory_for(s, cfg).poses))) for s in KITTI_SEQUENCES]
        fastest[name] = max(float(r.max()) for r in rates)
    assert fastest["default"] < 2.9 < 3.5 < fastest["tight"]
    for sid in KITTI_SEQUENCES:
        rel = relative_poses(make_trajectory_for(sid, tight).poses)
        lateral = np.linalg.norm(rel[:, :3, 3], axis=1) * FRAME_RATE * rotation_angle(rel) * FRAME_RATE
        assert lateral.max() < 3.5, sid


def test_a_turn_radius_range_upside_down_is_one_line():
    from wganvo.config import from_dict
    from wganvo.errors import ConfigError

    with pytest.raises(ConfigError, match=r"data.synthetic.turn_radius: \[18.0, 5.0\]"):
        from_dict(SyntheticConfig, {"turn_radius": [18.0, 5.0]}, "data.synthetic")
    with pytest.raises(ConfigError, match="turn_radius"):
        from_dict(SyntheticConfig, {"turn_radius": [0.0, 5.0]}, "data.synthetic")
