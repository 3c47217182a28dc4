"""Quaternions are (w, x, y, z), w >= 0; q and -q are the same rotation."""

import numpy as np
import pytest

from wganvo.geometry.quaternion import (
    canonical_quaternion,
    label_to_pose,
    matrix_to_quaternion,
    pose_to_label,
    quaternion_to_matrix,
)
from wganvo.geometry.se3 import make_pose


def unit(rng, n):
    q = rng.normal(size=(n, 4))
    return q / np.linalg.norm(q, axis=-1, keepdims=True)


@pytest.mark.parametrize("dtype", [np.float32, np.float64])
def test_round_trip(rng, dtype):
    q = unit(rng, 500).astype(dtype)
    R = quaternion_to_matrix(q)
    assert R.dtype == dtype
    q2 = matrix_to_quaternion(R)
    assert q2.dtype == dtype
    tol = 1e-5 if dtype == np.float32 else 1e-12
    np.testing.assert_allclose(q2, canonical_quaternion(q), atol=tol)
    assert (q2[:, 0] >= 0).all()


def test_q_and_minus_q_same_rotation(rng):
    q = unit(rng, 50)
    np.testing.assert_allclose(quaternion_to_matrix(q), quaternion_to_matrix(-q), atol=1e-12)
    np.testing.assert_allclose(canonical_quaternion(-q), canonical_quaternion(q))


def test_w_first_order_pinned():
    """A 90 degree rotation about z is (cos 45, 0, 0, sin 45) in w-first order."""
    R = np.array([[0.0, -1, 0], [1, 0, 0], [0, 0, 1]])
    q = matrix_to_quaternion(R)
    np.testing.assert_allclose(q, [np.sqrt(0.5), 0, 0, np.sqrt(0.5)], atol=1e-12)
    # Counter-example: reading it as x-y-z-w gives a different rotation.
    xyzw_misread = np.array([q[1], q[2], q[3], q[0]])
    assert np.abs(quaternion_to_matrix(xyzw_misread) - R).max() > 0.5


def test_near_180_degrees_is_accurate(rng):
    for axis in np.eye(3):
        angle = np.pi - 1e-9
        q = np.concatenate([[np.cos(angle / 2)], np.sin(angle / 2) * axis])
        R = quaternion_to_matrix(q)
        np.testing.assert_allclose(quaternion_to_matrix(matrix_to_quaternion(R)), R, atol=1e-12)


def test_batch_shapes(rng):
    q = unit(rng, 24).reshape(2, 3, 4, 4)
    assert quaternion_to_matrix(q).shape == (2, 3, 4, 3, 3)
    assert matrix_to_quaternion(quaternion_to_matrix(q)).shape == q.shape


def test_label_round_trip(rng):
    q = unit(rng, 20)
    T = make_pose(quaternion_to_matrix(q), rng.normal(size=(20, 3)))
    label = pose_to_label(T)
    assert label.shape == (20, 7)
    np.testing.assert_allclose(label[:, :3], T[:, :3, 3])
    np.testing.assert_allclose(label_to_pose(label), T, atol=1e-12)
