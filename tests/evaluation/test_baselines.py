"""Baselines: constant motion, classical monocular VO and classical stereo VO on a rendered corridor."""

from __future__ import annotations

import numpy as np
import pytest

from wganvo.data.features import DetectOptions, Features, match_band, match_ratio
from wganvo.evaluation.baselines import (
    METHODS,
    REPORTED_ALIGNMENT,
    MonoOptions,
    StereoOptions,
    constant_motion_trajectory,
    mean_relative_motion,
    run_baselines,
    run_mono_vo,
    run_stereo_vo,
)
from wganvo.evaluation.baselines.constant_motion import project_to_so3
from wganvo.evaluation.baselines.mono import baseline_policy
from wganvo.evaluation.baselines.sequence import detect_features
from wganvo.evaluation.kitti_metric import score_trajectory
from wganvo.geometry.mirror import mirror_trajectory
from wganvo.geometry.quaternion import matrix_to_quaternion, quaternion_to_matrix
from wganvo.geometry.se3 import accumulate, inverse, make_pose, relative_poses, rotation_angle


def _random_rotations(rng, n, scale=0.3):
    axis = rng.standard_normal((n, 3))
    axis /= np.linalg.norm(axis, axis=1, keepdims=True)
    angle = rng.uniform(0, scale, n)
    q = np.concatenate([np.cos(angle / 2)[:, None], np.sin(angle / 2)[:, None] * axis], axis=1)
    return quaternion_to_matrix(q)


def _step_errors(est: np.ndarray, gt: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Per-pair translation (m) and rotation (deg) errors of two trajectories."""
    E = inverse(relative_poses(gt)) @ relative_poses(est)
    return np.linalg.norm(E[:, :3, 3], axis=1), np.degrees(rotation_angle(E))


# ---------------------------------------------------------------------------------- constant motion


def test_mean_of_identical_motions_is_that_motion():
    motion = make_pose(_random_rotations(np.random.default_rng(0), 1)[0], np.array([0.1, -0.02, 1.3]))
    traj = accumulate(np.broadcast_to(motion, (30, 4, 4)))
    np.testing.assert_allclose(mean_relative_motion([traj, traj[:7]]), motion, atol=1e-9)


def test_chordal_mean_equals_quaternion_eigenvector_mean():
    rng = np.random.default_rng(1)
    R = _random_rotations(rng, 200)
    q = matrix_to_quaternion(R)
    q = q * np.where(rng.random(200) < 0.5, -1.0, 1.0)[:, None]  # q and -q: the same rotation
    w, v = np.linalg.eigh((q[:, :, None] * q[:, None, :]).sum(0))
    expected = quaternion_to_matrix(v[:, np.argmax(w)])
    np.testing.assert_allclose(project_to_so3(R.mean(0)), expected, atol=1e-6)
    assert np.linalg.det(project_to_so3(-np.eye(3))) == pytest.approx(1.0)


def test_mirrored_sequences_cancel_turns_and_sideways_motion():
    turn = make_pose(quaternion_to_matrix(np.array([np.cos(0.05), 0, np.sin(0.05), 0])), np.array([0.2, 0, 1.0]))
    traj = accumulate(np.broadcast_to(turn, (20, 4, 4)))
    one_sided = mean_relative_motion([traj])
    both = mean_relative_motion([traj, mirror_trajectory(traj)])
    assert np.degrees(rotation_angle(one_sided)) == pytest.approx(5.73, abs=0.01)
    assert np.degrees(rotation_angle(both)) < 1e-6
    np.testing.assert_allclose(both[:3, 3], [0.0, 0.0, 1.0], atol=1e-9)


def test_constant_motion_trajectory_has_one_pose_per_frame():
    motion = make_pose(np.eye(3), np.array([0.0, 0.0, 1.5]))
    traj = constant_motion_trajectory(motion, 5)
    assert traj.shape == (5, 4, 4)
    np.testing.assert_allclose(traj[0], np.eye(4))
    np.testing.assert_allclose(traj[:, 2, 3], [0, 1.5, 3.0, 4.5, 6.0])


# ---------------------------------------------------------------------------------- matching


def _features(points, descriptors):
    return Features(np.asarray(points, np.float32), np.asarray(descriptors, np.float32))


def test_stereo_matching_keeps_rows_and_positive_disparity():
    d = np.eye(4, 128) * 10
    left = _features([[100, 50], [200, 80], [300, 20], [50, 60]], d)
    # right: 0 on the same row with disparity 10; 1 on another row; 2 with negative disparity; 3 fine
    right = _features([[90, 50.5], [190, 90], [310, 20], [20, 60]], d)
    pairs = match_band(left, right, baseline_policy(0.8), max_dy=1.0)
    assert pairs.tolist() == [[0, 0], [3, 3]]
    # without the row and disparity constraint the same descriptors would match all four
    assert len(match_ratio(left, right, baseline_policy(0.8))) == 4


def test_temporal_matching_is_one_to_one():
    rng = np.random.default_rng(0)
    d = rng.standard_normal((50, 128)).astype(np.float32)
    a = _features(rng.random((50, 2)) * 100, d)
    b = _features(rng.random((50, 2)) * 100, d[::-1] + 0.01 * rng.standard_normal((50, 128)))
    pairs = match_ratio(a, b, baseline_policy(0.8))
    assert len(pairs) == 50
    np.testing.assert_array_equal(pairs[:, 1], 49 - pairs[:, 0])


# ---------------------------------------------------------------------------------- classical VO


def _run_baselines(seq, motion, progress=None):
    """The baselines with SIFT (1000 features) detected on the sequence first, as the features stage would."""
    return run_baselines(seq, motion, detect_features(seq, DetectOptions(1000), progress), progress=progress)


def test_mono_vo_recovers_the_path_up_to_scale(corridor_features, corridor):
    seq, left, _ = corridor_features
    K = seq.calib()["P0"][:, :3]
    result = run_mono_vo(left, K, MonoOptions())
    assert result.counts()["failures"] == 0
    est = accumulate(result.motions)
    assert est.shape == corridor.poses.shape
    score = score_trajectory(corridor.poses, est, align="sim3")
    assert score.segments > 0
    assert score.t_rel < 3.0  # %
    assert score.r_rel < 3.0  # deg/100m
    _, rot_err = _step_errors(est, corridor.poses)
    assert rot_err.mean() < 0.2  # deg per frame
    # The direction is right: the least-squares scale is positive and explains the path.
    # Counter-example: keeping recoverPose's T_(i+1)_i instead of its inverse drives backwards.
    for motions, good in ((result.motions, True), (inverse(result.motions), False)):
        traj = accumulate(motions)
        p, g = traj[:, :3, 3], corridor.poses[:, :3, 3]
        s = float((p * g).sum() / (p * p).sum())
        ate = np.sqrt(((s * p - g) ** 2).sum(1).mean())
        assert (s > 0 and ate < 2.0) == good


def test_mono_failure_frames_keep_the_last_motion(corridor_features):
    seq, left, _ = corridor_features
    K = seq.calib()["P0"][:, :3]
    broken = list(left[:12])
    broken[6] = Features(np.zeros((0, 2), np.float32), np.zeros((0, 128), np.float32))  # a blank frame
    result = run_mono_vo(broken, K, MonoOptions())
    np.testing.assert_array_equal(np.flatnonzero(result.failures), [5, 6])
    np.testing.assert_array_equal(result.motions[5], result.motions[4])
    np.testing.assert_array_equal(result.motions[6], result.motions[4])
    assert result.counts()["failures"] == 2


def test_stereo_vo_has_metric_scale(corridor_features, corridor):
    seq, left, right = corridor_features
    calib = seq.calib()
    result = run_stereo_vo(left, right, calib["P0"], calib["P1"], StereoOptions())
    assert result.counts()["failures"] == 0
    est = accumulate(result.motions)
    score = score_trajectory(corridor.poses, est, align="none")
    assert score.segments > 0
    assert score.t_rel < 1.5
    assert score.r_rel < 2.0
    t_err, _ = _step_errors(est, corridor.poses)
    assert t_err.mean() < 0.05  # m per 2.8 m step


def test_stereo_vo_with_a_wrong_baseline_fails(corridor_features, corridor):
    """Counter-examples: the baseline's sign flipped (no point in front of both cameras) and the
    baseline doubled (every translation twice too long)."""
    seq, left, right = corridor_features
    calib = seq.calib()
    P0, P1 = calib["P0"], calib["P1"]
    flipped = P1.copy()
    flipped[0, 3] *= -1
    result = run_stereo_vo(left[:10], right[:10], P0, flipped, StereoOptions())
    assert result.failures.all()
    doubled = P1.copy()
    doubled[0, 3] *= 2
    est = accumulate(run_stereo_vo(left, right, P0, doubled, StereoOptions()).motions)
    score = score_trajectory(corridor.poses, est, align="none")
    assert score.t_rel > 80.0
    steps = np.linalg.norm(relative_poses(est)[:, :3, 3], axis=1)
    np.testing.assert_allclose(np.median(steps), 2 * 2.8, rtol=0.05)


@pytest.mark.slow
def test_run_baselines_on_a_sequence(corridor_features, corridor):
    seq, _, _ = corridor_features
    motion = make_pose(np.eye(3), np.array([0.0, 0.0, 2.8]))
    seen = []
    results = _run_baselines(seq, motion, progress=seen.append)
    n = len(corridor.poses)
    assert sum(seen) == 4 * n - 2
    assert set(results) == set(METHODS) == set(REPORTED_ALIGNMENT)
    assert REPORTED_ALIGNMENT["classical_mono"] == "sim3"
    for name, res in results.items():
        assert res.poses.shape == (n, 4, 4), name
        np.testing.assert_allclose(res.poses[0], np.eye(4))
        assert res.counts["pairs"] == n - 1
    assert len(results["classical_stereo"].seconds) == n - 1
    assert (results["classical_mono"].seconds > 0).all()
    # stereo beats constant motion on the bends, and constant motion goes straight
    stereo = score_trajectory(corridor.poses, results["classical_stereo"].poses)
    const = score_trajectory(corridor.poses, results["constant_motion"].poses)
    assert stereo.r_rel < const.r_rel / 4


@pytest.mark.slow
def test_a_shorter_right_camera_gives_the_stereo_part(corridor_features, corridor, tmp_path):
    """A partial folder: image_1 holds frames 0..24 of 0..39. Stereo covers those, mono all 40."""
    import os

    from wganvo.data.kitti import read_sequence
    from wganvo.errors import DataError

    seq, _, _ = corridor_features
    m = 25
    partial = tmp_path / "sequences" / seq.id
    for cam, files in seq.images.items():
        (partial / cam).mkdir(parents=True)
        for f in files[: m if cam == "image_1" else None]:
            os.symlink(f, partial / cam / f.name)
    os.symlink(seq.calib_path, partial / "calib.txt")
    (tmp_path / "poses").mkdir()
    os.symlink(seq.poses_path, tmp_path / "poses" / f"{seq.id}.txt")
    short = read_sequence(tmp_path, seq.id, ("image_0", "image_1"), require_poses=True)
    seen = []
    results = _run_baselines(short, make_pose(np.eye(3), np.array([0.0, 0.0, 2.8])), progress=seen.append)
    n = len(corridor.poses)
    assert sum(seen) == 2 * n + 2 * m - 2
    stereo, mono = results["classical_stereo"], results["classical_mono"]
    assert stereo.poses.shape == (m, 4, 4) and stereo.counts["frames"] == m and len(stereo.seconds) == m - 1
    assert mono.poses.shape == (n, 4, 4) and mono.counts["frames"] == n
    # the stereo part is the same estimate as on the full sequence, frame for frame
    full = _run_baselines(seq, make_pose(np.eye(3), np.array([0.0, 0.0, 2.8])))
    np.testing.assert_allclose(stereo.poses, full["classical_stereo"].poses[:m])
    for k in range(2, m):
        os.unlink(partial / "image_1" / f"{k:06d}.png")
    with pytest.raises(DataError, match="image_1: 2 right frames; the classical stereo baseline needs at least 3"):
        _run_baselines(read_sequence(tmp_path, seq.id, ("image_0", "image_1")), np.eye(4))
