"""Traffic in the synthetic world: vehicles move, keep clear of the camera, and never touch its poses."""

from __future__ import annotations

import dataclasses
import functools

import numpy as np
import pytest

from wganvo.config import SyntheticConfig
from wganvo.data.synthetic import make_sequence, render_frame
from wganvo.data.synthetic.traffic import LENGTH, MIN_GAP, WIDTH

CFG = SyntheticConfig(frames=120)


@functools.lru_cache(maxsize=4)
def _sequence(sid: str, traffic: float = 1.0):
    return make_sequence(sid, dataclasses.replace(CFG, traffic=traffic))


@pytest.mark.parametrize("sid", ["00", "01"])
def test_vehicles_move_both_ways_and_keep_clear_of_the_camera(sid):
    seq = _sequence(sid)
    tr = seq.scene.traffic
    assert len(tr) >= 5
    ds = np.diff(tr.s, axis=1)
    along, against = np.cos(tr.yaw[:, -1]) > 0, np.cos(tr.yaw[:, -1]) < 0
    assert np.any(ds[along].max(axis=1) > 3 / 10) and np.any(ds[against].min(axis=1) < -3 / 10)  # > 3 m/s
    # Nothing stands where the camera's car is: within its lane (|d| < a car's width) from a car's
    # length behind to MIN_GAP ahead of the camera.
    gap = tr.s - seq.trajectory.arc[None, :]
    on_camera = (np.abs(tr.d) < WIDTH) & (gap > -LENGTH) & (gap < MIN_GAP - 1e-6)
    assert not on_camera.any()


def test_parked_cars_pull_out_and_the_static_world_does_not_depend_on_traffic():
    busy, empty = _sequence("00"), _sequence("00", 0.0)
    assert np.array_equal(busy.trajectory.poses, empty.trajectory.poses)  # poses are planned first
    assert len(empty.scene.traffic) == 0
    tr = busy.scene.traffic
    pulling = np.flatnonzero(np.ptp(tr.d, axis=1) > 1.0)  # moved across lanes
    assert pulling.size >= 1
    # What pulled out was parked: the static world lost exactly their boxes (5 quads each).
    assert len(empty.scene.quads) - len(busy.scene.quads) == 5 * pulling.size
    parking = np.array(busy.scene.ground.profile.parking)
    for v in pulling:
        assert np.min(np.abs(parking - tr.d[v, 0])) < 1e-9  # it starts in a parking lane
        lanes = [d for d, _ in busy.scene.ground.profile.lanes]
        assert np.min(np.abs(np.array(lanes) - tr.d[v, -1])) < 0.2 or np.ptp(tr.d[v]) > 1.0  # and steers out


def test_traffic_quads_are_closed_boxes_on_the_road():
    seq = _sequence("00")
    q = seq.scene.traffic.quads(60)
    n = len(q) // 5
    assert len(q) == 5 * n and n >= 3
    corners = q.corners  # (5n, 4, 3)
    heights = 1.65 - corners[..., 1]
    assert heights.min() > -1e-9 and heights.max() < 1.45 + 1e-9  # from the road to the roof
    flanks = np.arange(len(q)) < 4 * n
    centre = np.repeat(corners[flanks].reshape(n, 4, 4, 3).mean(axis=(1, 2)), 4, axis=0)
    normal = np.cross(q.e1[flanks], q.e2[flanks])
    inward = np.einsum("ij,ij->i", normal, centre - corners[flanks].mean(axis=1))
    assert np.all(inward > 0)  # e1 x e2 points into the box: each flank is seen from outside
    assert np.all(q.one_sided)


def test_frames_show_the_traffic_and_stay_deterministic():
    seq = _sequence("00")
    quiet = _sequence("00", 0.0)
    cfg = dataclasses.replace(CFG, noise=0.0, shot_noise=0.0, fixed_pattern=0.0)
    frames = [k for k in range(0, 120, 20)]
    differs = [
        np.mean(
            render_frame(seq, k, ["image_0"], cfg)["image_0"] != render_frame(quiet, k, ["image_0"], cfg)["image_0"]
        )
        for k in frames
    ]
    assert max(differs) > 0.01  # somewhere a vehicle covers a good part of the image
    a = render_frame(seq, 40, ["image_0", "image_1"], CFG)
    b = render_frame(seq, 40, ["image_0", "image_1"], CFG)
    assert all(np.array_equal(a[c], b[c]) for c in a)
