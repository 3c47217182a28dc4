"""The KITTI odometry metric: published figures, hand-built trajectories with known error."""

import numpy as np
import pytest

from tests.poses import random_poses
from wganvo.data.kitti import read_pose_file, read_poses
from wganvo.errors import DataError
from wganvo.evaluation.alignment import align_trajectory
from wganvo.evaluation.kitti_metric import (
    pool_scores,
    score_trajectory,
    segment_errors,
    segment_errors_naive,
    trajectory_distances,
)
from wganvo.geometry.se3 import accumulate, make_pose


def yaw(angle):
    c, s = np.cos(angle), np.sin(angle)
    return np.array([[c, 0, s], [0, 1, 0], [-s, 0, c]])


def drive(n, step=0.5, turn=0.0):
    """A car-like trajectory: `step` metres forward a frame, turning `turn` rad a frame."""
    rel = np.broadcast_to(make_pose(yaw(turn), np.array([0.0, 0.0, step])), (n - 1, 4, 4))
    return accumulate(rel)


@pytest.mark.parametrize(
    "seq, t_rel, r_rel, ate",
    [("09", 2.884112511, 0.249056187, 8.3866), ("10", 3.297839537, 0.304589952, 6.6302)],
)
def test_published_figures_sim3(shared_kitti, seq, t_rel, r_rel, ate):
    gt = read_poses(shared_kitti / "poses" / f"{seq}.txt")
    est = read_pose_file(shared_kitti / "trajectories" / "a" / f"{seq}.txt")
    assert est.indexed and est.frames[0] > 0  # the file skips frames: re-anchoring matters
    score = score_trajectory(gt, est.poses, est.frames, align="sim3")
    assert score.t_rel == pytest.approx(t_rel, rel=1e-7)
    assert score.r_rel == pytest.approx(r_rel, rel=1e-7)
    assert score.ate == pytest.approx(ate, abs=5e-5)


def test_vectorised_equals_naive_on_real_data(shared_kitti):
    gt = read_poses(shared_kitti / "poses" / "04.txt")
    est = read_pose_file(shared_kitti / "trajectories" / "c" / "04.txt").poses
    fast, slow = segment_errors(gt, est), segment_errors_naive(gt, est)
    assert len(fast) == len(slow) > 0
    np.testing.assert_array_equal(fast.first, slow.first)
    np.testing.assert_array_equal(fast.last, slow.last)
    np.testing.assert_allclose(fast.t_err, slow.t_err, rtol=1e-12, atol=1e-15)
    np.testing.assert_allclose(fast.r_err, slow.r_err, rtol=1e-9, atol=1e-12)


def test_vectorised_equals_naive_with_missing_frames(rng):
    gt = drive(900, step=1.1, turn=0.01)
    noise = random_poses(rng, 899, scale=0.05)
    noise[:, :3, :3] = np.eye(3) + 0.0  # translation noise only ...
    est = accumulate((np.linalg.inv(gt[:-1]) @ gt[1:]) @ noise)
    estimated = rng.random(900) > 0.2
    fast = segment_errors(gt, est, estimated)
    slow = segment_errors_naive(gt, est, estimated)
    assert len(fast) == len(slow) > 50
    np.testing.assert_array_equal(fast.first, slow.first)
    np.testing.assert_allclose(fast.t_err, slow.t_err, rtol=1e-12)


def test_segment_ends_first_frame_exceeding_length():
    gt = drive(600, step=0.5)  # dist[i] = 0.5 i exactly
    errs = segment_errors(gt, gt)
    first0 = errs.first == 0
    # dist > 100 first at frame 201 (dist[200] = 100 exactly does not exceed).
    assert errs.last[first0 & (errs.length == 100)][0] == 201
    assert set(errs.length[first0]) == {100.0, 200.0}  # 300 m would need frame 601
    # first frames every 10 frames
    assert set(np.unique(errs.first)) == set(range(0, 600 - 201, 10))
    np.testing.assert_allclose(trajectory_distances(gt)[:3], [0, 0.5, 1.0])


@pytest.mark.parametrize("s", [0.9, 1.05, 1.3])
def test_constant_scale_error(s):
    gt = drive(5000, step=0.05)  # 250 m
    est = gt.copy()
    est[:, :3, 3] *= s
    score = score_trajectory(gt, est)
    # |E.t| = |1 - s| * |displacement| and displacement is length + one step (< 0.05 %).
    assert score.t_rel == pytest.approx(abs(1 - s) * 100, rel=1e-3)
    assert score.r_rel == pytest.approx(0.0, abs=1e-9)
    exact = (
        abs(1 - s)
        * 100
        * np.mean(
            (trajectory_distances(gt)[score.errors.last] - trajectory_distances(gt)[score.errors.first])
            / score.errors.length
        )
    )
    assert score.t_rel == pytest.approx(exact, rel=1e-9)


def test_constant_yaw_drift():
    omega = np.radians(2.0) / 100  # 2 deg per 100 m
    step = 0.05
    gt = drive(3000, step=step)
    est = drive(3000, step=step, turn=omega * step)
    score = score_trajectory(gt, est)
    assert score.r_rel == pytest.approx(2.0, rel=1e-3)
    # Counter-example: the same drift in the ground truth's own direction is no error at all.
    assert score_trajectory(est, est).r_rel == pytest.approx(0.0, abs=1e-9)


def test_pooled_is_mean_over_all_segments():
    a = score_trajectory(drive(2000, 0.25), drive(2000, 0.25 * 1.1))  # 10 % error, many segments
    b = score_trajectory(drive(500, 0.5), drive(500, 0.5 * 1.2))  # 20 % error, few segments
    pooled = pool_scores([a, b])
    assert pooled["segments"] == a.segments + b.segments
    expected = (a.t_rel * a.segments + b.t_rel * b.segments) / (a.segments + b.segments)
    assert pooled["t_rel"] == pytest.approx(expected, rel=1e-12)
    assert pooled["t_rel"] != pytest.approx((a.t_rel + b.t_rel) / 2, rel=1e-3)


def test_alignments_undo_what_they_model(rng):
    gt = drive(800, step=0.6, turn=0.004)
    X = random_poses(rng, 1)[0]  # an arbitrary world frame
    s = 2.5

    def similarity(T, scale):
        out = T.copy()
        out[:, :3, 3] *= scale
        return X @ out

    rigid_est, sim_est = similarity(gt, 1.0), similarity(gt, s)
    # Re-anchoring alone removes a rigid change of world frame ...
    assert score_trajectory(gt, rigid_est).t_rel == pytest.approx(0, abs=1e-8)
    # ... but not a scale, which `scale` and `sim3` remove and `se3` cannot.
    assert score_trajectory(gt, sim_est).t_rel > 100  # |1 - s| = 150 % of the (curved) segments' chords
    assert score_trajectory(gt, sim_est, align="sim3").t_rel == pytest.approx(0, abs=1e-6)
    assert score_trajectory(gt, sim_est, align="scale").t_rel == pytest.approx(0, abs=1e-6)
    assert score_trajectory(gt, sim_est, align="se3").t_rel > 50
    assert score_trajectory(gt, sim_est, align="sim3").ate == pytest.approx(0, abs=1e-6)


def test_reanchoring_at_the_first_estimated_frame(rng):
    gt = drive(700, step=1.0, turn=0.003)
    frames = np.arange(5, 700)
    X = random_poses(rng, 1)[0]
    est = X @ gt[frames]  # starts anywhere, in any frame
    score = score_trajectory(gt, est, frames)
    assert score.t_rel == pytest.approx(0, abs=1e-8) and score.segments > 0
    assert (score.errors.first >= 5).all()
    np.testing.assert_allclose(score.gt_anchored[5], np.eye(4), atol=1e-12)


def test_segments_need_both_ends_estimated():
    gt = drive(500, step=1.0)
    frames = np.array([f for f in range(500) if f != 120])  # frame 120 missing
    score = score_trajectory(gt, gt[frames], frames)
    full = score_trajectory(gt, gt)
    assert score.segments < full.segments
    assert 120 not in score.errors.first and 120 not in score.errors.last


def test_rpe_of_a_constant_per_frame_error():
    gt = drive(300, step=1.0)
    est = drive(300, step=1.1)
    score = score_trajectory(gt, est)
    assert score.rpe_t == pytest.approx(0.1, rel=1e-9)
    assert score.rpe_r == pytest.approx(0.0, abs=1e-9)


def test_bad_estimates():
    gt = drive(100)
    with pytest.raises(DataError, match="has frame 150 but the ground truth has only 100 frames"):
        score_trajectory(gt, gt[:3], np.array([0, 1, 150]))
    with pytest.raises(DataError, match="increasing"):
        score_trajectory(gt, gt[:3], np.array([0, 2, 1]))
    with pytest.raises(ValueError, match="align must be one of"):
        score_trajectory(gt, gt, align="sim2")


def test_short_trajectory_has_no_segments():
    score = score_trajectory(drive(50, step=1.0), drive(50, step=1.0))
    assert score.segments == 0 and np.isnan(score.t_rel)


def _scrambled_scales(gt, rng, rotation_error=0.0):
    """gt's relative motions with every translation scaled by its own factor (a slow drift from 0.2 to
    1.8 times a random 0.7 to 1.3: directions right, lengths wrong) and, optionally, `rotation_error`
    rad of extra yaw a frame."""
    rel = np.linalg.inv(gt[:-1]) @ gt[1:]
    drift = 1.0 + 0.8 * np.sin(np.arange(len(rel)) / 60.0)
    rel[:, :3, 3] *= (drift * rng.uniform(0.7, 1.3, size=len(rel)))[:, None]
    rel[:, :3, :3] = rel[:, :3, :3] @ yaw(rotation_error)
    return accumulate(rel)


def test_frame_scale_forgives_each_frames_length_and_nothing_else(rng):
    steps = 0.4 + 0.4 * np.abs(np.sin(np.arange(799) / 40))  # a varying speed: no single factor fits
    rel = np.stack([make_pose(yaw(0.004), np.array([0.05, 0.0, s])) for s in steps])
    gt = accumulate(rel)
    X = random_poses(rng, 1)[0]
    est = X @ _scrambled_scales(gt, rng)  # another world frame too: re-anchoring removes it
    # The lengths are the only error: gone at per-frame ground-truth scale, not unaligned nor after Sim(3).
    assert score_trajectory(gt, est, align="frame_scale").t_rel == pytest.approx(0, abs=1e-6)
    assert score_trajectory(gt, est).t_rel > 15
    assert score_trajectory(gt, est, align="sim3").t_rel > 15
    # A rotation error stays: in r_rel (as unaligned: rotations are the method's own) and in t_rel.
    turned = _scrambled_scales(gt, rng, rotation_error=2e-4)
    score = score_trajectory(gt, turned, align="frame_scale")
    assert score.t_rel > 1 and score.r_rel == pytest.approx(score_trajectory(gt, turned).r_rel)
    assert score.r_rel == pytest.approx(np.degrees(2e-4) * 100 / steps.mean(), rel=0.1)  # deg/100m of 2e-4 rad/frame


def test_frame_scale_rescales_gt_over_estimated_and_keeps_a_standstill():
    gt = drive(5, step=1.0)
    rel = np.linalg.inv(gt[:-1]) @ gt[1:]
    rel[:, :3, 3] *= np.array([[2.0], [0.0], [0.5], [1.0]])  # twice, none, half, right
    out = align_trajectory(accumulate(rel), gt, "frame_scale")
    steps = np.linalg.norm(np.diff(out[:, :3, 3], axis=0), axis=1)
    np.testing.assert_allclose(steps, [1.0, 0.0, 1.0, 1.0], atol=1e-12)  # no direction to rescale: stays still
