"""Mirroring: the mirrored labels, points and K describe the flipped images (the paper's variant does not).

A scene of bright 3-D points is rendered into two frames at native KITTI resolution; the frames are
preprocessed and mirrored by the library, and the pair dataset hands out the label of T_i_j, K and
the points of frame j. The claim under test: points of frame j, moved by the label's T_i_j and
projected with K, land where image i has them, in the original and in the mirrored sequence.
"""

import numpy as np
import pytest

from tests.data.kitti_fixture import blob_image, intrinsics, nearest_blob_error, write_sequence
from wganvo.config import PreprocessConfig
from wganvo.data.frames import open_frames
from wganvo.data.mirror import mirror_table
from wganvo.data.pairs import PairDataset
from wganvo.data.points import write_points
from wganvo.data.preprocess import preprocess_sequence
from wganvo.errors import DataError
from wganvo.geometry.mirror import mirror_points
from wganvo.geometry.projection import project
from wganvo.geometry.quaternion import label_to_pose
from wganvo.geometry.se3 import inverse, make_pose, transform_points

SIZE = (1241, 376)
# World points (the world frame is camera 0's), all in view of both cameras.
X_W = np.array([[-2.5, -0.8, 11.0], [0.2, 0.6, 14.0], [2.4, -0.2, 9.0], [-0.6, 1.1, 18.0], [1.0, -1.2, 24.0]])


def _yaw(a):
    return np.array([[np.cos(a), 0, np.sin(a)], [0, 1, 0], [-np.sin(a), 0, np.cos(a)]])


# Frame 1: 1.2 m forward, 0.7 m to the right, turned 3 degrees to the left: every component matters.
T_W_C = np.stack([np.eye(4), make_pose(_yaw(-0.05), np.array([0.7, 0.05, 1.2]))])


@pytest.fixture
def scene(tmp_path):
    K = intrinsics(SIZE)
    cam = [transform_points(inverse(T), X_W) for T in T_W_C]  # points in each camera's coordinates
    write_sequence(
        tmp_path / "raw", "00", images=[blob_image(SIZE, project(K, X)) for X in cam], stereo=False, T_w_c=T_W_C
    )
    frames = tmp_path / "frames"
    preprocess_sequence(tmp_path / "raw", "00", frames / "00.arrow", PreprocessConfig(workers=1))
    mirror_table(frames / "00.arrow", frames / "00m.arrow")
    mirror_table(frames / "00.arrow", tmp_path / "paper" / "00m.arrow", paper_translation=True)
    points = tmp_path / "points"
    write_points(points / "00.arrow", sequence="00", points=cam)
    write_points(points / "00m.arrow", sequence="00", points=[mirror_points(X) for X in cam], mirrored=True)
    write_points(tmp_path / "unflipped" / "00m.arrow", sequence="00", points=cam, mirrored=True)
    return tmp_path


def _reprojection_errors(frames_path, points_path):
    """Errors (px) of pi(K T_i_j X_j) against image i and of pi(K X_j) against image j, pair (0, 1)."""
    b = PairDataset([frames_path], [points_path]).batch(np.array([0]))
    T_i_j = label_to_pose(np.concatenate([b.t[0], b.q[0]]).astype(np.float64))
    X_j = b.points[0][b.mask[0]].astype(np.float64)
    err_i = nearest_blob_error(b.images[0, 0], project(b.K[0], transform_points(T_i_j, X_j)))
    err_j = nearest_blob_error(b.images[0, 1], project(b.K[0], X_j))
    return err_i, err_j


def test_original_pair_label_moves_points_onto_frame_i(scene):
    err_i, err_j = _reprojection_errors(scene / "frames/00.arrow", scene / "points/00.arrow")
    assert err_j.max() < 0.05 and err_i.max() < 0.05


def test_mirrored_label_points_and_K_agree_with_the_flipped_images(scene):
    table = open_frames(scene / "frames/00m.arrow")
    assert table.mirrored and table.name == "00m" and table.metadata["paper_translation"] is False
    np.testing.assert_array_equal(table.images, open_frames(scene / "frames/00.arrow").images[:, :, ::-1])
    err_i, err_j = _reprojection_errors(scene / "frames/00m.arrow", scene / "points/00m.arrow")
    assert err_j.max() < 0.05 and err_i.max() < 0.05


def test_paper_variant_contradicts_the_flipped_images(scene):
    err_i, err_j = _reprojection_errors(scene / "paper/00m.arrow", scene / "points/00m.arrow")
    assert err_j.max() < 0.05  # the images and K are the same ...
    assert np.median(err_i) > 3.0  # ... but t unchanged moves the points to the wrong side


def test_unflipped_points_do_not_fit_the_mirrored_images(scene):
    """Counter-example for the points: without x -> -x they miss the flipped image."""
    err_i, err_j = _reprojection_errors(scene / "frames/00m.arrow", scene / "unflipped/00m.arrow")
    assert np.median(err_j) > 3.0


def test_a_sequence_without_poses_mirrors_without_poses(tmp_path):
    write_sequence(tmp_path, "12", n=3, poses=False, stereo=False)
    preprocess_sequence(tmp_path, "12", tmp_path / "12.arrow", PreprocessConfig(workers=1))
    table = mirror_table(tmp_path / "12.arrow", tmp_path / "12m.arrow")
    assert table.poses is None and table.mirrored and len(table) == 3
    with pytest.raises(DataError, match="already a mirrored table"):
        mirror_table(tmp_path / "12m.arrow", tmp_path / "12mm.arrow")
