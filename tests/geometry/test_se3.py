"""SE(3) conventions: T_a_b maps b to a; T_i_j = inv(T_w_i) T_w_j; accumulate starts at I."""

import numpy as np
import pytest

from tests.poses import random_poses
from wganvo.geometry.se3 import (
    accumulate,
    compose,
    from_kitti_rows,
    inverse,
    make_pose,
    relative_poses,
    rotation_angle,
    to_kitti_rows,
    transform_points,
)


@pytest.mark.parametrize("dtype", [np.float32, np.float64])
def test_inverse_round_trip_and_dtype(rng, dtype):
    T = random_poses(rng, 50, dtype)
    Ti = inverse(T)
    assert Ti.dtype == dtype
    tol = 1e-5 if dtype == np.float32 else 1e-12
    np.testing.assert_allclose(compose(T, Ti), np.broadcast_to(np.eye(4), T.shape), atol=tol)
    np.testing.assert_allclose(Ti, np.linalg.inv(T), atol=tol * 10)


def test_batch_shapes(rng):
    T = random_poses(rng, 24).reshape(2, 3, 4, 4, 4)
    assert inverse(T).shape == T.shape
    pts = rng.normal(size=(2, 3, 4, 7, 3))
    assert transform_points(T, pts).shape == pts.shape


def test_inputs_not_modified(rng):
    T = random_poses(rng, 5)
    before = T.copy()
    inverse(T), relative_poses(T), accumulate(relative_poses(T))
    np.testing.assert_array_equal(T, before)


def test_relative_pose_maps_points_from_j_to_i(rng):
    """A world point seen in camera j, moved by T_i_j, is where camera i sees it."""
    T_w = random_poses(rng, 2)
    p_w = rng.normal(size=(10, 3)) * 10
    p_i = transform_points(inverse(T_w[0]), p_w)
    p_j = transform_points(inverse(T_w[1]), p_w)
    T_i_j = relative_poses(T_w)[0]
    np.testing.assert_allclose(transform_points(T_i_j, p_j), p_i, atol=1e-9)
    # Counter-example: the opposite direction, inv(T_w_j) T_w_i, does not.
    wrong = inverse(T_w[1]) @ T_w[0]
    assert np.abs(transform_points(wrong, p_j) - p_i).max() > 1e-3


def test_accumulate_inverts_relative_poses(rng):
    T_w = random_poses(rng, 30)
    T_w = inverse(T_w[0]) @ T_w  # start at the identity, as KITTI does
    np.testing.assert_allclose(accumulate(relative_poses(T_w)), T_w, atol=1e-9)
    np.testing.assert_array_equal(accumulate(relative_poses(T_w))[0], np.eye(4))
    # Counter-example: composing on the other side (T_i_j @ T_w_i) is not the trajectory.
    rel = relative_poses(T_w)
    wrong = [np.eye(4)]
    for r in rel:
        wrong.append(r @ wrong[-1])
    assert np.abs(np.asarray(wrong) - T_w).max() > 1e-3


def test_relative_poses_stride(rng):
    T_w = random_poses(rng, 10)
    rel = relative_poses(T_w, stride=3)
    assert rel.shape == (7, 4, 4)
    np.testing.assert_allclose(rel[2], np.linalg.inv(T_w[2]) @ T_w[5], atol=1e-9)


def test_rotation_angle_matches_axis_angle():
    for angle in [0.0, 1e-3, 0.5, 3.0]:
        c, s = np.cos(angle), np.sin(angle)
        R = np.array([[c, 0, s], [0, 1, 0], [-s, 0, c]])
        assert rotation_angle(R) == pytest.approx(angle, abs=1e-7)


def test_kitti_rows_round_trip(rng):
    T = random_poses(rng, 4)
    rows = to_kitti_rows(T)
    assert rows.shape == (4, 12)
    np.testing.assert_array_equal(rows[0], T[0, :3, :].reshape(-1))  # row-major 3x4
    np.testing.assert_array_equal(from_kitti_rows(rows), T)


def test_make_pose_broadcasts():
    T = make_pose(np.eye(3), np.zeros((5, 3)))
    assert T.shape == (5, 4, 4)
    np.testing.assert_array_equal(T[3], np.eye(4))
