"""Mirroring: R* = M R M and t* = M t, which is what the flipped images show."""

import numpy as np

from tests.poses import random_poses
from wganvo.geometry.mirror import mirror_intrinsics, mirror_points, mirror_pose, mirror_trajectory
from wganvo.geometry.projection import project
from wganvo.geometry.se3 import inverse, relative_poses, transform_points

W = 128
K = np.array([[100.0, 0, 63.2], [0, 100.0, 47.1], [0, 0, 1]])


def flipped_pixels(uv):
    return np.stack([(W - 1) - uv[:, 0], uv[:, 1]], -1)


def test_mirrored_motion_explains_flipped_image(rng):
    """Points seen in frame j, moved into frame i: in the flipped images they appear where the
    mirrored points moved by the mirrored motion project with the mirrored K."""
    T_w = random_poses(rng, 2, scale=0.5)
    T_i_j = relative_poses(T_w)[0]
    p_j = rng.uniform([-3, -2, 8], [3, 2, 20], size=(50, 3))
    p_i = transform_points(T_i_j, p_j)
    seen_flipped = flipped_pixels(project(K, p_i))  # where the flipped image i shows them

    K_m = mirror_intrinsics(K, W)
    predicted = project(K_m, transform_points(mirror_pose(T_i_j), mirror_points(p_j)))
    np.testing.assert_allclose(predicted, seen_flipped, atol=1e-9)

    # Counter-example: the paper's variant (t unchanged) does not explain the flipped images.
    paper = project(K_m, transform_points(mirror_pose(T_i_j, paper_translation=True), mirror_points(p_j)))
    assert np.abs(paper - seen_flipped).max() > 0.5


def test_mirror_flips_tx_only():
    T = np.eye(4)
    T[:3, 3] = [1.0, 2.0, 3.0]
    np.testing.assert_array_equal(mirror_pose(T)[:3, 3], [-1.0, 2.0, 3.0])
    np.testing.assert_array_equal(mirror_pose(T, paper_translation=True)[:3, 3], [1.0, 2.0, 3.0])


def test_mirror_is_an_involution_and_commutes_with_relative(rng):
    T_w = random_poses(rng, 6)
    np.testing.assert_allclose(mirror_pose(mirror_pose(T_w)), T_w, atol=1e-12)
    np.testing.assert_allclose(relative_poses(mirror_trajectory(T_w)), mirror_pose(relative_poses(T_w)), atol=1e-9)


def test_paper_variant_trajectory_has_paper_relative_poses(rng):
    T_w = random_poses(rng, 6, scale=1.0)
    T_w = inverse(T_w[0]) @ T_w
    rel = relative_poses(mirror_trajectory(T_w, paper_translation=True))
    np.testing.assert_allclose(rel, mirror_pose(relative_poses(T_w), paper_translation=True), atol=1e-9)


def test_mirror_intrinsics():
    K_m = mirror_intrinsics(K, W)
    assert K_m[0, 2] == (W - 1) - K[0, 2]
    assert K[0, 2] == 63.2  # input untouched
