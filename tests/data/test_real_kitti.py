"""Real KITTI frames (../shared/kitti) through the data stages: the geometry they must confirm.

Sequence 00 of the slice holds 300 left frames, of which 0-99 have their right partner. The module
fixture runs the stages' own functions on it (the local source with max_frames 100, preprocess,
mirror, triangulate) and the tests check the tables against the real images and ground truth:

- the points of frame i, moved by the ground-truth T_i_j into frame j = i + 1 and projected with
  P0's K, land on the SIFT matches of frame j (median under 1 px on frames 20-98; the first frames,
  where the car starts slowly, have a less precise ground truth: up to 2.5 px), far from them for
  the identity pose and the pose the other way round;
- the same on the mirrored tables, with flipped images, mirrored poses, points and K;
- the points projected with the 128x96 frames' K land on the small images' own SIFT features
  (median under 0.5 px of the small image), for 00 (1241x376) and 06 (1226x370, the crop cut to fit).

Features are matched by descriptor (Lowe's ratio test, both ways, mutual best) and the median is
taken over the matches, so a few wrong matches do not decide. SIFT runs with the precise upscale,
whose keypoints follow this project's pixel convention (centres at integers).
"""

from __future__ import annotations

import os
from dataclasses import dataclass, field
from pathlib import Path

import cv2
import numpy as np
import pytest

from tests.shared_data import SHARED_KITTI
from wganvo.config import FeaturesConfig, PreprocessConfig, TriangulateConfig
from wganvo.data.features import Features, MatchPolicy, match_ratio
from wganvo.data.frames import FrameTable
from wganvo.data.images import read_grey
from wganvo.data.keypoints import detect_sequence
from wganvo.data.kitti import Calibration, read_calib, read_poses, write_prefix
from wganvo.data.local import link_local
from wganvo.data.mirror import mirror_table
from wganvo.data.points import PointTable
from wganvo.data.preprocess import preprocess_sequence
from wganvo.data.triangulate import stereo_points, triangulate_sequence
from wganvo.geometry.mirror import mirror_intrinsics
from wganvo.geometry.projection import project
from wganvo.geometry.se3 import inverse, transform_points

pytestmark = pytest.mark.slow  # real frames through SIFT: minutes; `pytest -m "not slow"` skips them

STEREO_FRAMES = 100  # 00's frames with a right image in the slice
TESTED = list(range(20, 99, 6))  # 14 frames spread over 20-98
EARLY = [2, 6, 10, 14]  # the car starts slowly here; its ground truth is less precise
CAMS = ("image_0", "image_1")


@dataclass(frozen=True)
class Real00:
    raw: Path
    calib: Calibration
    frames: FrameTable
    mirrored: FrameTable
    points: PointTable
    points_m: PointTable
    cfg: TriangulateConfig
    cache: dict = field(default_factory=dict)  # frame -> StereoPoints, computed once per module

    def left(self, k: int) -> np.ndarray:
        return read_grey(self.raw / f"sequences/00/image_0/{k:06d}.png")

    def right(self, k: int) -> np.ndarray:
        return read_grey(self.raw / f"sequences/00/image_1/{k:06d}.png")

    def stereo(self, k: int):
        """The stage's stereo points of frame k with their descriptors (the same call as the stage's)."""
        if k in self.cache:
            return self.cache[k]
        c = self.cfg
        sp = stereo_points(
            self.left(k),
            self.right(k),
            self.calib["P0"],
            self.calib["P1"],
            features=2000,
            ratio=c.ratio,
            max_dy=c.max_dy,
            min_depth=c.min_depth,
            max_depth=c.max_depth,
            box=self.frames.crop_box,
            max_points=c.max_points,
            seed=(c.seed, k),
        )
        np.testing.assert_array_equal(sp.points.astype(np.float32), self.points.points(k))
        self.cache[k] = sp
        return sp


@pytest.fixture(scope="module")
def real00(tmp_path_factory) -> Real00:
    if not SHARED_KITTI.is_dir():
        pytest.skip("../shared/kitti is not present")
    root = tmp_path_factory.mktemp("real00")
    raw = root / "raw"
    link_local(SHARED_KITTI, raw, ["00"], CAMS, ["00"], max_frames=STEREO_FRAMES)
    frames = preprocess_sequence(raw, "00", root / "frames/00.arrow", PreprocessConfig())
    mirrored = mirror_table(frames, root / "frames/00m.arrow")
    cfg = TriangulateConfig()
    detect_sequence(raw, "00", root / "features/00", FeaturesConfig())
    points, points_m = triangulate_sequence(
        raw, "00", frames.path, root / "features/00", root / "points/00.arrow", root / "points/00m.arrow", cfg
    )
    return Real00(raw, read_calib(raw / "sequences/00/calib.txt"), frames, mirrored, points, points_m, cfg)


_SIFT = cv2.SIFT_create(nfeatures=4000, enable_precise_upscale=True)


def sift(image: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    keypoints, desc = _SIFT.detectAndCompute(image, None)
    return cv2.KeyPoint_convert(keypoints).reshape(-1, 2).astype(np.float64), desc


def ratio_matches(desc_a: np.ndarray, desc_b: np.ndarray, ratio: float) -> tuple[np.ndarray, np.ndarray]:
    a, b = (Features(np.zeros((len(d), 2), np.float32), np.asarray(d, np.float32)) for d in (desc_a, desc_b))
    pairs = match_ratio(a, b, MatchPolicy(ratio, one_to_one="none"))
    return pairs[:, 0], pairs[:, 1]


def mutual_matches(desc_a: np.ndarray, desc_b: np.ndarray, ratio: float = 0.8) -> tuple[np.ndarray, np.ndarray]:
    """Ratio-test matches a -> b that are also b -> a's."""
    ia, ib = ratio_matches(desc_a, desc_b, ratio)
    jb, ja = ratio_matches(desc_b, desc_a, ratio)
    back = np.full(len(desc_b), -1)
    back[jb] = ja
    keep = back[ib] == ia
    return ia[keep], ib[keep]


def median_px(K: np.ndarray, T_j_i: np.ndarray, points_i: np.ndarray, uv_j: np.ndarray) -> float:
    return float(np.median(np.linalg.norm(project(K, transform_points(T_j_i, points_i)) - uv_j, axis=1)))


def test_the_slice_is_partial_and_the_tables_say_so(real00):
    assert len(real00.frames) == STEREO_FRAMES and real00.frames.native_size == (1241, 376)
    assert real00.frames.crop_box == (370, 0, 500, 375)
    np.testing.assert_array_equal(real00.frames.poses, read_poses(SHARED_KITTI / "poses/00.txt")[:STEREO_FRAMES])
    assert (real00.points.counts == real00.cfg.max_points).mean() > 0.9  # the cap binds on real frames


def test_stereo_points_land_on_the_next_frames_matches_under_the_ground_truth(real00):
    K = real00.calib.intrinsics("P0")
    T = real00.frames.poses
    rows = []
    for i in EARLY + TESTED:
        sp = real00.stereo(i)
        uv_j, desc_j = sift(real00.left(i + 1))
        ia, ib = mutual_matches(sp.descriptors, desc_j)
        assert len(ia) >= 50, (i, len(ia))
        T_i_j = inverse(T[i]) @ T[i + 1]
        X, uv = sp.points[ia], uv_j[ib]
        rows.append(
            (
                i,
                len(ia),
                median_px(K, inverse(T_i_j), X, uv),
                median_px(K, np.eye(4), X, uv),
                median_px(K, T_i_j, X, uv),
            )
        )
    print("\nframe  matches  ground truth  identity  reversed (median px)")
    for i, n, gt, ident, rev in rows:
        print(f"{i:5d}  {n:7d}  {gt:12.3f}  {ident:8.2f}  {rev:8.2f}")
    for i, _, gt, ident, rev in rows:
        if i >= 20:
            # under a pixel; far for the identity and for the pose the other way round (T_i_j for T_j_i)
            assert gt < 1.0 and ident > max(3.0, 3 * gt) and rev > max(3.0, 3 * gt), (i, gt, ident, rev)
        else:  # the car creeps at first (identity errors of 4-7 px), and the ground truth is less precise
            assert gt < 2.5 and ident > gt + 1.5 and rev > gt + 1.5, (i, gt, ident, rev)


def test_the_mirrored_tables_fit_the_flipped_images(real00):
    """Flipped images, the mirror stage's poses and K, the mirrored points: the same check."""
    W = real00.frames.native_size[0]
    K_m = mirror_intrinsics(real00.calib.intrinsics("P0"), W)
    T_m = real00.mirrored.poses
    T = real00.frames.poses
    rows = []
    for i in TESTED:
        X_m = real00.points_m.points(i).astype(np.float64)
        np.testing.assert_array_equal(X_m * [-1, 1, 1], real00.points.points(i))
        # descriptors of the flipped frame i at its keypoints where the mirrored points project
        uv_i, desc_i = sift(cv2.flip(real00.left(i), 1))
        at = project(K_m, X_m)
        dist = np.linalg.norm(at[:, None] - uv_i[None], axis=2)
        nearest = dist.argmin(axis=1)
        found = dist[np.arange(len(X_m)), nearest] < 0.75  # the triangulation splits a row offset between views
        assert found.mean() > 0.8, (i, found.mean())
        uv_j, desc_j = sift(cv2.flip(real00.left(i + 1), 1))
        ia, ib = mutual_matches(desc_i[nearest[found]], desc_j)
        assert len(ia) >= 50, (i, len(ia))
        X, uv = X_m[found][ia], uv_j[ib]
        T_i_j = inverse(T_m[i]) @ T_m[i + 1]
        unmirrored = inverse(inverse(T[i]) @ T[i + 1])
        unmirrored_K = real00.calib.intrinsics("P0")  # c_x not mirrored
        rows.append(
            (
                i,
                median_px(K_m, inverse(T_i_j), X, uv),
                median_px(K_m, np.eye(4), X, uv),
                median_px(K_m, unmirrored, X, uv),
                median_px(unmirrored_K, inverse(T_i_j), X, uv),
            )
        )
    print("\nframe  mirrored pose  identity  unmirrored pose  unmirrored K (median px)")
    for i, gt, ident, unm, unk in rows:
        print(f"{i:5d}  {gt:13.3f}  {ident:8.2f}  {unm:15.2f}  {unk:14.2f}")
    for i, gt, ident, _, unk in rows:
        assert gt < 1.0 and ident > max(3.0, 3 * gt) and unk > 10.0, (i, gt, ident, unk)
    # where the car turns (frames 92-98 of 00), the unmirrored rotation is visibly wrong
    assert max(r[3] for r in rows) > 3.0 and max(r[3] - r[1] for r in rows) > 2.0, rows


def _small_image_medians(small: np.ndarray, K: np.ndarray, points: np.ndarray, desc: np.ndarray, box, native_K):
    """Median px (small image) between the points projected with K and the small image's own SIFT
    matches; and the same for two wrong K: c -> c s instead of (c + 0.5) s - 0.5, and no crop shift."""
    uv, d = sift(small)
    ia, ib = mutual_matches(desc, d)
    assert len(ia) >= 12, len(ia)
    x0, y0, cw, ch = box
    (w, h) = small.shape[1], small.shape[0]
    corner = K.copy()
    corner[0, 2], corner[1, 2] = (native_K[0, 2] - x0) * w / cw, (native_K[1, 2] - y0) * h / ch
    uncropped = K.copy()
    uncropped[0, 2], uncropped[1, 2] = (native_K[0, 2] + 0.5) * w / cw - 0.5, (native_K[1, 2] + 0.5) * h / ch - 0.5
    eye = np.eye(4)
    return [median_px(k, eye, points[ia], uv[ib]) for k in (K, corner, uncropped)]


def test_points_land_on_the_128x96_frames_features(real00):
    native_K = real00.calib.intrinsics("P0")
    W = real00.frames.native_size[0]
    for i in TESTED[::2]:
        sp = real00.stereo(i)
        ours, corner, uncropped = _small_image_medians(
            real00.frames.images[i], real00.frames.K, sp.points, sp.descriptors, real00.frames.crop_box, native_K
        )
        print(f"\n00 frame {i}: {ours:.3f} px (128x96), c s: {corner:.3f}, no crop shift: {uncropped:.1f}")
        assert ours < 0.5 and corner > ours + 0.2 and uncropped > 10.0, (i, ours, corner, uncropped)
        # the mirrored table: its flipped small image, its K, the mirrored points, descriptors of the flipped frame
        flipped = cv2.flip(real00.left(i), 1)
        uv_f, desc_f = sift(flipped)
        at = project(mirror_intrinsics(native_K, W), sp.points * [-1, 1, 1])
        dist = np.linalg.norm(at[:, None] - uv_f[None], axis=2)
        near, found = dist.argmin(axis=1), dist.min(axis=1) < 0.75
        box = real00.frames.crop_box
        mirrored_box = (W - box[0] - box[2], box[1], box[2], box[3])
        ours_m, _, _ = _small_image_medians(
            real00.mirrored.images[i],
            real00.mirrored.K,
            real00.points_m.points(i)[found],
            desc_f[near[found]],
            mirrored_box,
            mirror_intrinsics(native_K, W),
        )
        assert ours_m < 0.5, (i, ours_m)


def test_06_frames_crop_cut_to_370_rows(tmp_path):
    """KITTI 06 is 1226x370: the 500x375 crop is cut to 370 rows and K follows (frame 12 of the slice)."""
    if not (SHARED_KITTI / "sequences/06/image_1/000012.png").is_file():
        pytest.skip("../shared/kitti is not present")
    src = SHARED_KITTI / "sequences/06"
    seq = tmp_path / "raw/sequences/06"
    for cam, ks in (("image_0", (12, 13)), ("image_1", (12,))):
        (seq / cam).mkdir(parents=True)
        for new, k in enumerate(ks):  # the slice holds frames 12-13: renumber them from 0
            os.symlink(src / cam / f"{k:06d}.png", seq / cam / f"{new:06d}.png")
    os.symlink(src / "calib.txt", seq / "calib.txt")
    (tmp_path / "raw/poses").mkdir()
    (tmp_path / "raw/poses/06.txt").write_text(
        "".join((SHARED_KITTI / "poses/06.txt").read_text().splitlines(True)[12:14])
    )
    write_prefix(src / "times.txt", seq / "times.txt", 2)
    table = preprocess_sequence(tmp_path / "raw", "06", tmp_path / "06.arrow", PreprocessConfig())
    assert table.native_size == (1226, 370) and table.crop_box == (363, 0, 500, 370)
    calib = read_calib(src / "calib.txt")
    cfg = TriangulateConfig()
    sp = stereo_points(
        read_grey(seq / "image_0/000000.png"),
        read_grey(seq / "image_1/000000.png"),
        calib["P0"],
        calib["P1"],
        min_depth=cfg.min_depth,
        max_depth=cfg.max_depth,
        box=table.crop_box,
        max_points=cfg.max_points,
    )
    ours, corner, uncropped = _small_image_medians(
        table.images[0], table.K, sp.points, sp.descriptors, table.crop_box, calib.intrinsics("P0")
    )
    # K as if the crop had its 375 rows (f_y and c_y scaled by 96/375 instead of 96/370)
    as_if_375 = table.K.copy()
    as_if_375[1, 1] = calib.intrinsics("P0")[1, 1] * 96 / 375
    uv, d = sift(table.images[0])
    ia, ib = mutual_matches(sp.descriptors, d)
    wrong_h = median_px(as_if_375, np.eye(4), sp.points[ia], uv[ib])
    print(
        f"\n06 frame 12: {ours:.3f} px (128x96), c s: {corner:.3f}, no crop shift: {uncropped:.1f}, "
        f"f_y of a 375-row crop: {wrong_h:.3f}"
    )
    assert ours < 0.5 and corner > ours + 0.2 and uncropped > 10.0, (ours, corner, uncropped)
    assert wrong_h > ours, (ours, wrong_h)
