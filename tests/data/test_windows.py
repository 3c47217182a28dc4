"""Triangulation's detection windows (data/windows.py): where its points can come from, and windowed
SIFT finding the whole image's keypoints there (so the features stage may detect only there)."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from tests.data.kitti_fixture import BASELINE, F, shift_left, texture, write_sequence
from wganvo.config import FeaturesConfig, PreprocessConfig, TriangulateConfig
from wganvo.data.features import DetectOptions, Features, detect
from wganvo.data.frames import open_frames
from wganvo.data.keypoints import detect_sequence, open_features, sequence_windows
from wganvo.data.preprocess import preprocess_sequence
from wganvo.data.triangulate import triangulate_sequence
from wganvo.data.windows import in_region, stereo_regions, stereo_windows
from wganvo.errors import DataError

SIZE = (1241, 376)
BOX = (370, 0, 500, 375)  # the centred 500x375 crop of a KITTI frame (preprocess)
FB = F * BASELINE  # 386.1 px m
UNCAPPED = 100_000  # keypoints: the cap holds per window, so compare without it


def test_the_windows_of_the_default_crop():
    left, right = stereo_regions(BOX, FB, min_depth=3.0, max_dy=1.0)
    assert left == (369.0, 870.0, -1.0, 375.0)  # the box within max_dy / 2 + 0.5 px
    # toward smaller x by f b / min_depth (+ 1 px), the rows by max_dy
    np.testing.assert_allclose(right, (369.0 - FB / 3.0 - 1.0, 870.0, -2.0, 376.0))
    # + SIFT's 16 px margin, on the 16 px grid, clipped to the image
    assert stereo_windows(BOX, SIZE, FB, 3.0, 1.0) == (((352, 886), (0, 376)), ((208, 886), (0, 376)))
    assert stereo_windows(BOX, SIZE, FB, 1.0, 1.0)[1] == ((0, 886), (0, 376))  # nearer: wider, not past x = 0
    assert stereo_windows(BOX, SIZE, 0.0, 3.0, 1.0)[1] == ((352, 886), (0, 376))  # no right camera: no disparity
    with pytest.raises(ValueError, match="min_depth 0"):
        stereo_regions(BOX, FB, 0.0, 1.0)


def _found(whole: Features, part: Features, region) -> float:
    """The share of the whole image's keypoints inside `region` that the windowed detection found too."""
    inside = whole.points[in_region(whole.points, region)]
    assert len(inside) > 200
    d = np.abs(inside[:, None, :] - part.points[None, :, :]).max(axis=2)
    return float((d.min(axis=1) < 1e-3).mean())


@pytest.fixture(scope="module")
def right_image():
    """The right view of a textured plane at 4 m (disparity 96.5 px)."""
    return shift_left(texture(np.random.default_rng(11), SIZE), FB / 4.0)


def test_windowed_detection_finds_the_whole_images_keypoints(right_image):
    """Inside the regions, the windows give the whole image's keypoints (positions within float32
    rounding). The strip of large disparities is the counter-example: the right window not widened
    (the left one), widened the wrong way, or by too little, misses it."""
    opts = DetectOptions(features=UNCAPPED)
    region_l, region_r = stereo_regions(BOX, FB, 3.0, 1.0)
    win_l, win_r = stereo_windows(BOX, SIZE, FB, 3.0, 1.0)
    whole = detect(right_image, opts)
    part = detect(right_image, opts, win_r)
    strip = (region_r[0], region_l[0], region_r[2], region_r[3])  # x from x0 - f b / min_depth to the box
    assert _found(whole, part, region_r) > 0.97
    assert _found(whole, part, strip) > 0.97
    assert _found(whole, detect(right_image, opts, win_l), region_l) > 0.97  # the left window on its region
    (a, b), rows = win_l
    wrong = {
        "not widened": win_l,
        "flipped": ((a, b + (a - win_r[0][0])), rows),
        "half the disparity": (((a + win_r[0][0]) // 2, b), rows),
    }
    for name, window in wrong.items():
        assert _found(whole, detect(right_image, opts, window), strip) < 0.9, name


@pytest.fixture(scope="module")
def near_plane(tmp_path_factory):
    """Two stereo frames of a plane at 3.5 m (disparity 110 px), their frames table and features
    tables of both kinds (whole frames, the windows of min_depth 3 m)."""
    root = tmp_path_factory.mktemp("near")
    write_sequence(root / "raw", "00", n=2, depth=3.5)
    preprocess_sequence(root / "raw", "00", root / "00.arrow", PreprocessConfig(workers=1))
    cfg = FeaturesConfig(features=UNCAPPED, workers=1)
    windows = sequence_windows(root / "raw", "00", root / "00.arrow", min_depth=3.0, max_dy=1.0)
    detect_sequence(root / "raw", "00", root / "whole", cfg)
    detect_sequence(root / "raw", "00", root / "windows", cfg, windows=windows)
    return root, windows


def test_sequence_windows_come_from_the_frames_table_and_calib(near_plane):
    root, windows = near_plane
    box = open_frames(root / "00.arrow").crop_box
    assert windows == dict(zip(("image_0", "image_1"), stereo_windows(box, SIZE, FB, 3.0, 1.0), strict=True))
    for camera, window in windows.items():
        table = open_features(root / "windows" / f"{camera}.arrow", "00", camera)
        assert table.window == window and open_features(root / "whole" / f"{camera}.arrow").window is None
        (a, b), (c, d) = window
        p = table.points
        assert len(p) and (p[:, 0] >= a).all() and (p[:, 0] < b).all() and (p[:, 1] >= c).all() and (p[:, 1] < d).all()


def _triangulate(root, features, name, cfg):
    return triangulate_sequence(
        root / "raw", "00", root / "00.arrow", root / features, root / f"{name}.arrow", root / f"{name}m.arrow", cfg
    )[0]


def test_triangulation_from_the_windows_finds_the_whole_frames_points(near_plane):
    """The same points (within float32 rounding of the keypoints) from both kinds of table, those whose
    right partner lies in the window's widened strip included."""
    root, _ = near_plane
    cfg = TriangulateConfig(max_points=UNCAPPED, workers=1)
    whole, part = _triangulate(root, "whole", "p_whole", cfg), _triangulate(root, "windows", "p_windows", cfg)
    box = open_frames(root / "00.arrow").crop_box
    for k in range(len(whole)):
        a, b = whole.points(k), part.points(k)
        assert len(a) > 300 and abs(len(a) - len(b)) <= 0.02 * len(a)
        d = np.abs(a[:, None, :] - b[None, :, :]).max(axis=2).min(axis=1)
        assert (d < 1e-3).mean() > 0.97
        u = a[:, 0] / a[:, 2] * F + open_frames(root / "00.arrow").native_size[0] / 2
        near_edge = u < box[0] + 110  # their partners lie left of the box, in the widened strip
        assert near_edge.sum() > 30 and (d[near_edge] < 1e-3).mean() > 0.97


def test_triangulation_refuses_windows_for_other_params(near_plane):
    root, _ = near_plane
    cfg = TriangulateConfig(min_depth=2.0, workers=1)  # the windows were cut for 3 m
    with pytest.raises(DataError, match=r"image_1.arrow: detected in the window x 208..886, .* run features again"):
        _triangulate(root, "windows", "p_refused", cfg)
    assert not (root / "p_refused.arrow").exists()
    _triangulate(root, "whole", "p_any", dataclasses.replace(cfg))  # whole frames hold every window


def test_the_baselines_refuse_windowed_tables(near_plane):
    from wganvo.data.kitti import read_sequence
    from wganvo.evaluation.baselines.sequence import read_features

    root, _ = near_plane
    seq = read_sequence(root / "raw", "00", ("image_0", "image_1"))
    assert len(read_features(root / "whole", seq).left) == 2
    with pytest.raises(DataError, match=r"image_0.arrow: detected in x 352..886, y 0..376 only .* list 00 in folds"):
        read_features(root / "windows", seq)
