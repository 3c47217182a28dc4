"""Stereo triangulation: synthetic planes recovered in camera-0 coordinates, and real KITTI frames."""

import cv2
import numpy as np
import pytest

from tests.data.kitti_fixture import BASELINE, F, calib, intrinsics, shift_left, texture
from wganvo.data.features import Features, MatchPolicy, match_ratio
from wganvo.data.images import read_grey
from wganvo.data.kitti import read_calib, read_poses
from wganvo.data.triangulate import stereo_points, triangulate_stereo
from wganvo.errors import DataError
from wganvo.geometry.projection import project
from wganvo.geometry.se3 import inverse, transform_points

SIZE = (1241, 376)
P = calib(SIZE)
K = intrinsics(SIZE)


@pytest.fixture(scope="module")
def slanted_pair():
    """Left texture and the right camera's view of it as the plane n.X = d (camera 0) seen from x = +b."""
    left = texture(np.random.default_rng(5), SIZE)
    n = np.array([0.5, -0.1, 1.0])
    n /= np.linalg.norm(n)
    d = 9.0
    t = np.array([[-BASELINE], [0.0], [0.0]])  # X_1 = X_0 + t
    H = K @ (np.eye(3) + t @ n[None, :] / d) @ np.linalg.inv(K)
    right = cv2.warpPerspective(left, H, SIZE, flags=cv2.INTER_LINEAR, borderMode=cv2.BORDER_REFLECT)
    return left, right, n, d


def test_points_lie_on_the_plane_in_camera_0_coordinates(slanted_pair):
    left, right, n, d = slanted_pair
    sp = stereo_points(left, right, P["P0"], P["P1"], max_depth=80.0)
    assert len(sp.points) > 300
    off_plane = np.abs(sp.points @ n - d)
    assert np.median(off_plane) < 0.02 and np.quantile(off_plane, 0.95) < 0.1
    # In camera-1 coordinates the same points would be off the plane by |n . t| = 0.24 m.
    assert np.median(np.abs((sp.points + [-BASELINE, 0, 0]) @ n - d)) > 0.2
    # Linear triangulation splits a row mismatch dy (<= 1 px) between the two views.
    assert np.abs(project(K, sp.points) - sp.left).max() < 0.51
    assert (sp.left[:, 0] > sp.right[:, 0]).all() and (np.abs(sp.left[:, 1] - sp.right[:, 1]) <= 1.0).all()


def test_box_depth_range_and_cap(slanted_pair):
    left, right, _, _ = slanted_pair
    box = (370, 0, 500, 375)
    full = triangulate_stereo(left, right, P["P0"], P["P1"])
    inside = triangulate_stereo(left, right, P["P0"], P["P1"], box=box)
    uv = project(K, inside)
    assert len(inside) < len(full)
    assert (uv[:, 0] >= 369.5).all() and (uv[:, 0] < 869.5).all() and (uv[:, 1] < 374.5).all()
    # The cap is a seeded subset: same seed, same points; another seed, another subset.
    a = triangulate_stereo(left, right, P["P0"], P["P1"], box=box, max_points=50, seed=(0, 7))
    b = triangulate_stereo(left, right, P["P0"], P["P1"], box=box, max_points=50, seed=(0, 7))
    c = triangulate_stereo(left, right, P["P0"], P["P1"], box=box, max_points=50, seed=(0, 8))
    assert len(a) == 50
    np.testing.assert_array_equal(a, b)
    assert not np.array_equal(a, c)
    assert all((np.abs(inside - p).sum(axis=1) == 0).any() for p in a)


def test_depth_range():
    left = texture(np.random.default_rng(2), SIZE)
    right = shift_left(left, F * BASELINE / 10.0)  # a fronto-parallel plane at 10 m
    z = triangulate_stereo(left, right, P["P0"], P["P1"], min_depth=9.0, max_depth=11.0)[:, 2]
    assert len(z) > 300 and np.abs(np.median(z) - 10.0) < 0.02
    # The plane outside the range leaves only the odd wrong match whose true partner SIFT missed and
    # whose band held no close second (a band has fewer distractors than the whole image).
    for lo, hi in ((11.0, 80.0), (1.0, 9.0)):
        stray = triangulate_stereo(left, right, P["P0"], P["P1"], min_depth=lo, max_depth=hi)[:, 2]
        assert len(stray) <= 0.01 * len(z) and (np.abs(stray - 10.0) > 1.0).all(), stray


def test_not_a_rectified_pair_is_refused():
    img = texture(np.random.default_rng(3), (200, 100))
    P1 = P["P1"].copy()
    P1[1, 3] = 5.0
    with pytest.raises(DataError, match=r"P\[1:, 3\] differ .*rectified partners share K"):
        triangulate_stereo(img, img, P["P0"], P1)
    with pytest.raises(DataError, match="the right camera is not to the right"):
        triangulate_stereo(img, img, P["P1"], P["P0"])


def test_real_kitti_points_land_on_their_matches_in_the_next_frame(shared_kitti):
    """KITTI 06, frames 12 -> 13: points from the stereo pair of 12, moved by the ground truth."""
    seq = shared_kitti / "sequences" / "06"
    c = read_calib(seq / "calib.txt")
    left, right = read_grey(seq / "image_0/000012.png"), read_grey(seq / "image_1/000012.png")
    nxt = read_grey(seq / "image_0/000013.png")
    T = read_poses(shared_kitti / "poses" / "06.txt")
    T_12_13 = inverse(T[12]) @ T[13]

    sp = stereo_points(left, right, c["P0"], c["P1"])
    keypoints, desc = cv2.SIFT_create(nfeatures=4000).detectAndCompute(nxt, None)
    uv13 = np.array([kp.pt for kp in keypoints])
    pairs = match_ratio(
        Features(sp.left, sp.descriptors), Features(uv13.astype(np.float32), desc), MatchPolicy(0.8, one_to_one="none")
    )
    ia, ib = pairs[:, 0], pairs[:, 1]
    assert len(ia) > 100
    K0 = c.intrinsics("P0")

    def median_error(T_13_12):
        return np.median(np.linalg.norm(project(K0, transform_points(T_13_12, sp.points[ia])) - uv13[ib], axis=1))

    assert median_error(inverse(T_12_13)) < 1.0
    assert median_error(np.eye(4)) > 10.0  # README: about 16 px
    assert median_error(T_12_13) > 10.0  # the pose the other way round


def test_sequence_tables_do_not_depend_on_the_thread_count(tmp_path):
    from tests.data.kitti_fixture import write_sequence
    from wganvo.config import FeaturesConfig, PreprocessConfig, TriangulateConfig
    from wganvo.data.keypoints import detect_sequence
    from wganvo.data.preprocess import preprocess_sequence
    from wganvo.data.triangulate import triangulate_sequence

    write_sequence(tmp_path / "raw", "00", n=3)
    preprocess_sequence(tmp_path / "raw", "00", tmp_path / "00.arrow", PreprocessConfig())
    blobs = []
    for workers in (1, 2):
        feats = tmp_path / f"features{workers}"
        detect_sequence(tmp_path / "raw", "00", feats, FeaturesConfig(features=800, workers=workers))
        cfg = TriangulateConfig(max_points=40, workers=workers)
        a, m = triangulate_sequence(
            tmp_path / "raw",
            "00",
            tmp_path / "00.arrow",
            feats,
            tmp_path / f"{workers}.arrow",
            tmp_path / f"{workers}m.arrow",
            cfg,
        )
        assert (a.counts == 40).all() and m.mirrored
        blobs.append((a.path.read_bytes(), m.path.read_bytes()))
    assert blobs[0] == blobs[1]
    from wganvo.data.keypoints import open_features

    for c in ("image_0", "image_1"):  # the same keypoints (the detection times differ)
        one, two = (open_features(tmp_path / f"features{w}" / f"{c}.arrow") for w in (1, 2))
        assert one.metadata["checksum"] == two.metadata["checksum"]
