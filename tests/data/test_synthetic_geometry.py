"""The synthetic world's geometry, tested the way one would test a camera rig.

SIFT stereo matches of frame i (ratio test, same row), triangulated with P0 and P1 of the
sequence's calib.txt, moved by the ground-truth motion T_(i+1)_i = inv(T_w_(i+1)) T_w_i into
frame i+1 and projected with K, land on their SIFT matches in frame i+1: median error under
0.5 px, in town, in a sharp turn and at motorway speed. The identity motion, or the motion in the
wrong direction, misses by many pixels.
"""

from __future__ import annotations

import functools

import cv2
import numpy as np
import pytest

from wganvo.config import KITTI_SEQUENCES, SyntheticConfig
from wganvo.data import kitti
from wganvo.data.synthetic import make_sequence, make_trajectory_for, render_frame, write_sequence_files
from wganvo.geometry.projection import project
from wganvo.geometry.se3 import inverse, relative_poses, rotation_angle, transform_points

CFG = SyntheticConfig()  # the default world: seed 0, 150 frames a sequence


@functools.lru_cache(maxsize=4)
def _sequence(sid: str):
    return make_sequence(sid, CFG)


def _sift(image: np.ndarray):
    keypoints, descriptors = cv2.SIFT_create().detectAndCompute(image, None)
    return np.array([k.pt for k in keypoints], dtype=np.float64), descriptors


def _ratio_matches(d1: np.ndarray, d2: np.ndarray, ratio: float = 0.8) -> np.ndarray:
    """(M, 2) index pairs passing Lowe's ratio test."""
    pairs = cv2.BFMatcher(cv2.NORM_L2).knnMatch(d1, d2, k=2)
    return np.array(
        [(a.queryIdx, a.trainIdx) for a, b in (p for p in pairs if len(p) == 2) if a.distance < ratio * b.distance]
    )


def stereo_tracks(left, right, following, P0, P1):
    """Triangulate stereo SIFT matches of (left, right) and find them again in `following`.

    Returns (number of stereo matches, (m, 3) points of the tracked ones in camera-0 coordinates of
    the stereo frame, (m, 2) their SIFT positions in `following`).
    """
    pl, dl = _sift(left)
    pr, dr = _sift(right)
    pn, dn = _sift(following)
    st = _ratio_matches(dl, dr)
    dy = np.abs(pl[st[:, 0], 1] - pr[st[:, 1], 1])
    disparity = pl[st[:, 0], 0] - pr[st[:, 1], 0]
    st = st[(dy <= 1.0) & (disparity > 1.0)]  # rectified: same row; in front, nearer than fx b (386 m)
    X = cv2.triangulatePoints(P0, P1, pl[st[:, 0]].T, pr[st[:, 1]].T)
    X = (X[:3] / X[3]).T
    temporal = dict(_ratio_matches(dl, dn).tolist())
    tracked = np.array([k for k, i in enumerate(st[:, 0]) if i in temporal])
    return len(st), X[tracked], pn[[temporal[i] for i in st[tracked, 0]]]


def _errors(K, T_next_this, X, observed) -> np.ndarray:
    return np.linalg.norm(project(K, transform_points(T_next_this, X)) - observed, axis=1)


def _frame(case: str) -> tuple[str, int]:
    if case == "town":
        return "00", 10
    if case == "sharp turn":  # the frame of the default dataset that turns most
        turns = {sid: rotation_angle(relative_poses(make_trajectory_for(sid, CFG).poses)) for sid in KITTI_SEQUENCES}
        sid = max(turns, key=lambda k: turns[k].max())
        return sid, int(np.argmax(turns[sid]))
    return "01", 10  # motorway


@pytest.mark.parametrize("case", ["town", "sharp turn", "highway"])
def test_stereo_points_moved_by_ground_truth_land_on_their_matches(case, tmp_path):
    sid, i = _frame(case)
    seq = _sequence(sid)
    write_sequence_files(tmp_path, sid, seq.trajectory)
    calib = kitti.read_calib(kitti.sequence_dir(tmp_path, sid) / "calib.txt")
    poses = kitti.read_poses(kitti.poses_path(tmp_path, sid))
    T_next_this = inverse(poses[i + 1]) @ poses[i]
    if case == "sharp turn":
        assert np.degrees(rotation_angle(T_next_this)) > 2.0  # > 20 deg/s at 10 Hz
    if case == "highway":
        assert np.linalg.norm(T_next_this[:3, 3]) * 10 > 60 / 3.6  # > 60 km/h
    this = render_frame(seq, i, ["image_0", "image_1"], CFG)
    following = render_frame(seq, i + 1, ["image_0"], CFG)["image_0"]

    n, X, observed = stereo_tracks(this["image_0"], this["image_1"], following, calib["P0"], calib["P1"])
    assert n >= 200, f"only {n} stereo matches"
    assert len(X) >= 100, f"only {len(X)} stereo matches tracked into frame {i + 1}"
    K = calib.intrinsics("P0")
    err = np.median(_errors(K, T_next_this, X, observed))
    assert err < 0.5, f"median reprojection error {err:.3f} px"
    # Counter-examples: standing still, or the motion inverted (T_i_(i+1)), miss by far.
    err_identity = np.median(_errors(K, np.eye(4), X, observed))
    err_inverted = np.median(_errors(K, inverse(T_next_this), X, observed))
    assert err_identity > 3.0 and err_identity > 8 * err, (err, err_identity)
    assert err_inverted > 8 * err, (err, err_inverted)
