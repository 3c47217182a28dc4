"""Preprocessing: central crop for every KITTI size, the intrinsics of the result, PNG checks."""

import cv2
import numpy as np
import pytest

from tests.data.kitti_fixture import blob_image, intrinsics, nearest_blob_error, trajectory, write_sequence
from wganvo.config import PreprocessConfig
from wganvo.data.images import read_grey
from wganvo.data.preprocess import central_crop_box, preprocess_images, preprocess_sequence
from wganvo.errors import DataError
from wganvo.geometry.projection import project

KITTI_SIZES = [(1241, 376), (1242, 375), (1226, 370)]


def test_central_crop_box_of_each_kitti_size():
    assert central_crop_box((1241, 376), (500, 375)) == (370, 0, 500, 375)
    assert central_crop_box((1242, 375), (500, 375)) == (371, 0, 500, 375)
    # KITTI 04-12: 370 rows for a 375-row crop: cut to the image within the tolerance, an error beyond.
    assert central_crop_box((1226, 370), (500, 375), tolerance=5) == (363, 0, 500, 370)
    with pytest.raises(DataError, match="larger than the 1226x370 image"):
        central_crop_box((1226, 370), (500, 375), tolerance=4)
    with pytest.raises(DataError, match="crop 2000x375"):
        central_crop_box((1241, 376), (2000, 375), tolerance=5)


@pytest.mark.parametrize("size", KITTI_SIZES)
def test_stored_K_projects_points_where_the_preprocessed_image_has_them(tmp_path, size):
    """Render blobs at the native projections of 3-D points; the 128x96 frame has them at pi(K' X)."""
    X = np.array([[-1.5, -0.6, 9.0], [0.3, 0.4, 12.0], [1.2, -0.3, 7.5], [-0.4, 0.9, 15.0]])
    uv = project(intrinsics(size), X)
    write_sequence(tmp_path, "00", images=[blob_image(size, uv)], stereo=False)
    table = preprocess_sequence(tmp_path, "00", tmp_path / "00.arrow", PreprocessConfig(workers=1))
    expected = project(table.K, X)
    assert nearest_blob_error(table.images[0], expected).max() < 0.03
    # Counter-example: scaling the principal point without the half-pixel shift, c' = (c - x0) s.
    x0, y0, cw, ch = table.crop_box
    naive = intrinsics(size) * np.array([[128 / cw], [96 / ch], [1]])
    naive[0, 2] = (intrinsics(size)[0, 2] - x0) * 128 / cw
    naive[1, 2] = (intrinsics(size)[1, 2] - y0) * 96 / ch
    assert nearest_blob_error(table.images[0], project(naive, X)).min() > 0.3


def test_sequence_table_holds_resized_frames_and_poses(tmp_path):
    write_sequence(tmp_path, "03", n=5, size=(1242, 375), stereo=False)
    table = preprocess_sequence(tmp_path, "03", tmp_path / "03.arrow", PreprocessConfig(workers=2))
    assert table.images.shape == (5, 96, 128) and table.image_size == (128, 96)
    first = read_grey(tmp_path / "sequences/03/image_0/000004.png")
    ref = cv2.resize(first[0:375, 371:871], (128, 96), interpolation=cv2.INTER_AREA)
    np.testing.assert_array_equal(table.images[4], ref)
    np.testing.assert_allclose(table.poses, trajectory(5), atol=1e-8)
    assert table.native_size == (1242, 375) and table.crop_box == (371, 0, 500, 375)


def test_parallel_decoding_gives_the_serial_result(tmp_path):
    write_sequence(tmp_path, "00", n=6, stereo=False)
    files = sorted((tmp_path / "sequences/00/image_0").glob("*.png"))
    one, *_ = preprocess_images(files, (500, 375), (128, 96), workers=1)
    two, *_ = preprocess_images(files, (500, 375), (128, 96), workers=2)
    np.testing.assert_array_equal(one, two)


def test_no_pose_file_gives_a_table_without_poses(tmp_path):
    write_sequence(tmp_path, "11", n=3, poses=False, stereo=False)
    table = preprocess_sequence(tmp_path, "11", tmp_path / "11.arrow", PreprocessConfig(workers=1))
    assert table.poses is None


def test_a_frame_of_another_size_is_named(tmp_path):
    write_sequence(tmp_path, "00", n=4, stereo=False)
    odd = tmp_path / "sequences/00/image_0/000002.png"
    cv2.imwrite(str(odd), np.zeros((370, 1226), np.uint8))
    with pytest.raises(DataError, match=r"000002\.png: image is 1226x370, but 000000\.png is 1241x376"):
        preprocess_sequence(tmp_path, "00", tmp_path / "00.arrow", PreprocessConfig(workers=2))
    assert not (tmp_path / "00.arrow").exists()
