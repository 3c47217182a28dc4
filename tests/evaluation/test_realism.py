"""Realism statistics: the estimators measure what they claim, and the table judges as it says."""

from __future__ import annotations

import dataclasses

import cv2
import numpy as np
import pytest

from wganvo.evaluation.realism import (
    draw_realism_figure,
    format_table,
    gradient_magnitude,
    kitti_frames,
    measure,
    noise_sigma,
    realism_table,
    synthetic_frames,
    table_records,
)


def _smooth(seed: int, shape=(376, 1241)) -> np.ndarray:
    rng = np.random.default_rng(seed)
    x = cv2.GaussianBlur(rng.normal(0, 1, shape).astype(np.float32), (0, 0), 12)
    return 128 + 60 * x / x.std()


@pytest.mark.parametrize("sigma", [0.0, 1.5, 4.0])
def test_noise_sigma_recovers_white_noise_on_a_textured_image(sigma):
    rng = np.random.default_rng(1)
    clean = _smooth(0)
    image = np.clip(np.rint(clean + rng.normal(0, sigma, clean.shape)), 0, 255).astype(np.uint8)
    # Rounding to grey levels alone adds about 0.29 of noise; white noise is found within 15 %.
    expected = np.hypot(sigma, 0.29) if sigma else 0.0
    assert noise_sigma(image) == pytest.approx(expected, rel=0.15, abs=0.3)


def test_gradient_magnitude_is_in_grey_levels_per_pixel():
    ramp = np.tile(np.arange(0, 250, 2, dtype=np.uint8), (40, 1))  # 2 grey levels a pixel along x
    g = gradient_magnitude(ramp)
    np.testing.assert_allclose(g[5:-5, 5:-5], 2.0, atol=1e-5)


@pytest.mark.slow
def test_real_kitti_slice_measures_as_kitti_does(shared_kitti, tmp_path):
    frames = kitti_frames(shared_kitti, "00", frames=12)
    assert len(frames.left) == 12 and len(frames.right) == 12 and frames.poses.shape == (12, 4, 4)
    m = measure(frames, keypoint_every=4)
    assert 0.8 < float(np.median(m.noise)) < 3.0  # a real sensor: noise of a grey level or two
    assert m.keypoints.mean() > 1000 and len(m.keypoints) == 3
    assert 0.2 < m.match_rate.mean() < 0.9 and 0.3 < m.inlier_ratio.mean() <= 1.0
    assert m.stereo_matches.mean() > 200 and 8 < np.median(m.depths) < 40  # a street seen at 0.54 m baseline
    assert np.isnan(m.mono["t_rel"])  # 12 frames are not 100 m
    assert 0 < m.stereo["rpe_t_rel"] < 20 and 0 < m.stereo["rpe_r"] < 0.5
    # Against itself every statistic meets its target, and distances are zero.
    rows = realism_table(m, m)
    assert all(r.ok in (True, None) for r in rows)
    assert all(r.value == 0 for r in rows if "W1" in r.name)
    records = table_records(rows)
    assert records[0]["name"] == "intensity mean" and set(records[0]) >= {"reference", "value", "ok"}
    # A darker, flatter copy fails the intensity and gradient rows: the table can say no.
    dim = dataclasses.replace(frames, left=[(f // 3).astype(np.uint8) for f in frames.left], name="dim")
    m_dim = measure(dim, keypoint_every=4)
    judged = {r.name: r.ok for r in realism_table(m, m_dim)}
    assert not judged["intensity mean"] and not judged["intensity std"] and not judged["gradient magnitude mean"]
    assert "NO" in format_table(realism_table(m, m_dim))
    path = draw_realism_figure(tmp_path / "realism.png", [frames, dim], [m, m_dim], samples=2)
    figure = cv2.imread(str(path))
    assert figure is not None and figure.shape[1] > 1000


def test_synthetic_frames_are_the_rendered_sequence_with_its_ground_truth():
    from wganvo.config import SyntheticConfig
    from wganvo.data.synthetic import make_sequence, render_frame

    cfg = SyntheticConfig(frames=4)
    fs = synthetic_frames(cfg, "03", frames=4, stereo_frames=2)
    assert len(fs.left) == 4 and len(fs.right) == 2 and fs.poses.shape == (4, 4, 4)
    seq = make_sequence("03", cfg)
    assert np.array_equal(fs.poses, seq.trajectory.poses)
    assert np.array_equal(fs.right[1], render_frame(seq, 1, ["image_1"], cfg)["image_1"])
    assert fs.P1[0, 3] == pytest.approx(-718.856 * 0.537)
