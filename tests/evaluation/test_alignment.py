"""Umeyama alignment recovers a known similarity."""

import numpy as np
import pytest

from wganvo.evaluation.alignment import align_trajectory, scale_factor, umeyama
from wganvo.geometry.quaternion import quaternion_to_matrix


def test_umeyama_recovers_similarity(rng):
    x = rng.normal(size=(100, 3))
    R = quaternion_to_matrix(rng.normal(size=4))
    t, s = rng.normal(size=3), 1.7
    y = s * x @ R.T + t
    R2, t2, s2 = umeyama(x, y, with_scale=True)
    np.testing.assert_allclose(R2, R, atol=1e-10)
    np.testing.assert_allclose(t2, t, atol=1e-10)
    assert s2 == pytest.approx(s)
    _, _, s_rigid = umeyama(x, y, with_scale=False)
    assert s_rigid == 1.0


def test_umeyama_never_returns_a_reflection(rng):
    x = rng.normal(size=(50, 3))
    y = x * np.array([-1.0, 1.0, 1.0])  # a mirror image: best proper rotation, det +1
    R, _, _ = umeyama(x, y, with_scale=False)
    assert np.linalg.det(R) == pytest.approx(1.0)


def test_scale_factor():
    x = np.ones((4, 3))
    assert scale_factor(x, 3 * x) == pytest.approx(3.0)


def test_align_rotates_orientations_too(rng):
    est = np.broadcast_to(np.eye(4), (10, 4, 4)).copy()
    est[:, :3, 3] = rng.normal(size=(10, 3))
    R = quaternion_to_matrix(np.array([0.9, 0.1, 0.3, 0.2]))
    gt = est.copy()
    gt[:, :3, 3] = est[:, :3, 3] @ R.T
    gt[:, :3, :3] = R
    out = align_trajectory(est, gt, "se3")
    np.testing.assert_allclose(out, gt, atol=1e-10)
    assert (est[:, :3, :3] == np.eye(3)).all()  # input untouched


def test_stationary_estimate_aligns_without_nan(rng):
    x = np.ones((20, 3))
    y = rng.normal(size=(20, 3))
    with np.errstate(all="raise"):
        R, t, s = umeyama(x, y, with_scale=True)
    np.testing.assert_array_equal(R, np.eye(3))
    assert s == 1.0
    np.testing.assert_allclose(t, y.mean(0) - 1.0)
