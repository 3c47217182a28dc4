"""The synthetic camera's sensor model: each effect does what its switch says, and nothing else."""

from __future__ import annotations

import dataclasses
import math

import cv2
import numpy as np
import pytest

from wganvo.config import SyntheticConfig
from wganvo.data.synthetic import make_sequence, render_frame, render_stereo, rig, sensor

IDEAL = SyntheticConfig(
    frames=3,
    exposure=False,
    gain=1.0,
    noise=0.0,
    shot_noise=0.0,
    fixed_pattern=0.0,
    vignetting=0.0,
    blur=0.0,
    motion_blur=0.0,
)
FLAT = np.full((rig.HEIGHT, rig.WIDTH), 100, np.uint8)


def test_an_ideal_camera_records_the_rendering_itself():
    seq = make_sequence("02", IDEAL)
    frame = render_frame(seq, 1, ["image_0", "image_1"], IDEAL)
    rendered = render_stereo(seq.scene, seq.trajectory.poses[1], quads=seq.scene.quads_at(1))
    for cam in frame:
        assert np.array_equal(frame[cam], rendered[cam])
    assert np.array_equal(sensor.expose(FLAT, 1.0, IDEAL, 0, 5), FLAT)


@pytest.mark.parametrize("sigma", [1.0, 3.0])
def test_read_noise_has_the_configured_std_and_its_own_seed(sigma):
    cfg = dataclasses.replace(IDEAL, noise=sigma)
    a = sensor.expose(FLAT, 1.0, cfg, 0, 11).astype(float)
    assert np.std(a - 100) == pytest.approx(np.hypot(sigma, 0.29), rel=0.03)  # 0.29: rounding to grey levels
    assert abs(np.mean(a - 100)) < 0.02
    assert np.array_equal(a, sensor.expose(FLAT, 1.0, cfg, 0, 11))  # same seed, same bytes
    b = sensor.expose(FLAT, 1.0, cfg, 0, 12).astype(float)
    assert abs(np.corrcoef((a - 100).ravel(), (b - 100).ravel())[0, 1]) < 0.01  # another frame, other noise


def test_shot_noise_grows_with_the_signal():
    cfg = dataclasses.replace(IDEAL, shot_noise=0.1)
    for level in (20, 180):
        x = sensor.expose(np.full_like(FLAT, level), 1.0, cfg, 0, 3).astype(float)
        assert np.var(x) == pytest.approx(0.1 * level, rel=0.05)


def test_fixed_pattern_is_the_same_in_every_frame_of_a_camera_and_differs_between_cameras():
    cfg = dataclasses.replace(IDEAL, fixed_pattern=2.0)
    left = [sensor.expose(FLAT, 1.0, cfg, 0, seed).astype(float) - 100 for seed in (1, 2)]
    right = sensor.expose(FLAT, 1.0, cfg, 1, 1).astype(float) - 100
    assert np.array_equal(left[0], left[1])
    assert np.std(left[0]) == pytest.approx(np.sqrt(2.0**2 + 1.0**2 + 0.29**2), rel=0.05)  # pixel + column
    assert abs(np.corrcoef(left[0].ravel(), right.ravel())[0, 1]) < 0.01
    columns = left[0].mean(axis=0)
    assert np.std(columns) == pytest.approx(1.0, rel=0.15)  # the per-column part survives averaging the rows


def test_vignetting_darkens_the_corners_by_its_fraction_and_gain_scales():
    cfg = dataclasses.replace(IDEAL, vignetting=0.3, gain=1.5)
    x = sensor.expose(FLAT, 1.2, cfg, 0, 0).astype(float)
    centre = x[int(rig.CY), int(rig.CX)]
    assert centre == pytest.approx(100 * 1.5 * 1.2, abs=0.6)
    corners = [x[0, 0], x[0, -1], x[-1, 0], x[-1, -1]]
    assert min(corners) == pytest.approx(centre * 0.7, abs=1.0)
    bright = sensor.expose(np.full_like(FLAT, 200), 1.0, cfg, 0, 0)
    assert bright[int(rig.CY), int(rig.CX)] == 255  # saturates, as a sensor does


def test_blur_spreads_an_edge_by_its_sigma():
    step = np.zeros_like(FLAT)
    step[:, 620:] = 200
    cfg = dataclasses.replace(IDEAL, blur=1.5)
    row = sensor.expose(step, 1.0, cfg, 0, 0)[188].astype(float)
    # The edge profile of a Gaussian blur: 200 * Phi((x - 619.5) / sigma).
    expected = 200 * 0.5 * (1 + np.vectorize(math.erf)((np.arange(610, 630) - 619.5) / (1.5 * np.sqrt(2))))
    np.testing.assert_allclose(row[610:630], expected, atol=1.0)
    sharp = cv2.GaussianBlur(step.astype(np.float32), (0, 0), 0.5)[188, 610:630]
    assert np.abs(sharp - expected).max() > 10  # a smaller sigma is told apart


def test_exposure_drift_is_slow_and_applied_to_the_frame():
    cfg = dataclasses.replace(IDEAL, frames=60, exposure=True)
    seq = make_sequence("02", cfg)
    gains = seq.gains
    assert 0.8 < gains.min() and gains.max() < 1.25 and np.ptp(gains) > 0.02
    assert np.abs(np.diff(gains)).max() < 0.02  # gentle from frame to frame
    base = render_frame(seq, 5, ["image_0"], dataclasses.replace(cfg, exposure=False))["image_0"].astype(float)
    lit = render_frame(seq, 5, ["image_0"], cfg)["image_0"].astype(float)
    unsaturated = (base > 5) & (base < 200)
    np.testing.assert_allclose(lit[unsaturated], np.rint(base[unsaturated] * gains[5]), atol=0.51)
