"""The classical baselines on real KITTI frames (../shared/kitti), against the published ground truth."""

from __future__ import annotations

import numpy as np
import pytest

from wganvo.data.features import DetectOptions, detect
from wganvo.data.images import read_grey
from wganvo.data.kitti import read_calib, read_poses
from wganvo.evaluation.baselines import MonoOptions, StereoOptions, run_mono_vo
from wganvo.evaluation.baselines.stereo import estimate_pair, triangulate_frame
from wganvo.geometry.se3 import inverse, relative_poses, rotation_angle

pytestmark = pytest.mark.slow  # real frames through SIFT: minutes; `pytest -m "not slow"` skips them


def detect_all(paths):
    """SIFT (2000 features, as the features stage) of every image."""
    return [detect(read_grey(p), DetectOptions(2000)) for p in paths]


def test_stereo_pnp_recovers_the_real_motion_of_sequence_06(shared_kitti):
    seq = shared_kitti / "sequences" / "06"
    calib = read_calib(seq / "calib.txt")
    left12, left13 = detect_all([seq / "image_0/000012.png", seq / "image_0/000013.png"])
    (right12,) = detect_all([seq / "image_1/000012.png"])
    gt = read_poses(shared_kitti / "poses" / "06.txt")
    T_gt = inverse(gt[12]) @ gt[13]  # T_12_13
    opts = StereoOptions()
    points = triangulate_frame(left12, right12, calib["P0"], calib["P1"], opts)
    assert len(points.index) > 200
    T_b_a = estimate_pair(points, left12, left13, calib["P0"][:, :3], opts)
    T_est = inverse(T_b_a)
    step = np.linalg.norm(T_gt[:3, 3])
    assert step > 0.5  # the car moves about a metre between the frames
    assert np.linalg.norm(T_est[:3, 3] - T_gt[:3, 3]) < 0.05 * step
    assert np.degrees(rotation_angle(inverse(T_gt) @ T_est)) < 0.1
    # counter-example: the baseline's sign flipped leaves no point in front of both cameras
    flipped = calib["P1"].copy()
    flipped[0, 3] *= -1
    assert len(triangulate_frame(left12, right12, calib["P0"], flipped, opts).index) == 0


def test_mono_vo_recovers_the_real_direction_of_sequence_00(shared_kitti):
    seq = shared_kitti / "sequences" / "00"
    calib = read_calib(seq / "calib.txt")
    # Frames 20-99 (about 60 m): in the first frames of 00 the car starts slowly and the ground
    # truth's step lengths are less precise than the estimate (the estimated
    # steps settle against them by frame 20).
    first, last = 20, 100
    features = detect_all(sorted((seq / "image_0").glob("*.png"))[first:last])
    result = run_mono_vo(features, calib["P0"][:, :3], MonoOptions())
    gt = relative_poses(read_poses(shared_kitti / "poses" / "00.txt")[first:last])
    assert result.counts()["failures"] == 0
    for est, true in zip(result.motions, gt, strict=True):
        cos = est[:3, 3] @ true[:3, 3] / np.linalg.norm(est[:3, 3]) / np.linalg.norm(true[:3, 3])
        assert np.degrees(np.arccos(min(cos, 1.0))) < 5.0  # translation direction (typically 2-3 deg here)
        assert np.degrees(rotation_angle(inverse(true) @ est)) < 0.3
    # the relative scale is propagated: every step about as long as the (near-constant) true step
    steps = np.linalg.norm(result.motions[:, :3, 3], axis=1)
    true_steps = np.linalg.norm(gt[:, :3, 3], axis=1)
    np.testing.assert_allclose(steps / steps[0], true_steps / true_steps[0], rtol=0.1)
