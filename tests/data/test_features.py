"""The one SIFT detector and matcher (data/features.py) and the features table (data/keypoints.py)."""

from __future__ import annotations

import numpy as np
import pyarrow as pa
import pytest

from tests.data.kitti_fixture import texture
from wganvo.data.features import (
    TRIANGULATION,
    DetectOptions,
    Features,
    MatchPolicy,
    detect,
    match_band,
    match_ratio,
)
from wganvo.data.keypoints import features_batch, open_features, write_features
from wganvo.errors import DataError


def _features(points, descriptors):
    return Features(np.asarray(points, np.float32), np.asarray(descriptors, np.float32))


@pytest.fixture(scope="module")
def image():
    return texture(np.random.default_rng(3), (640, 240))


# ---------------------------------------------------------------------------------- detection


def test_precise_upscale_removes_the_quarter_pixel_shift(image):
    """A keypoint of the image flipped left-right, flipped back, lands where the original's is; with
    OpenCV's default upscale each lands 0.25 px right, so the flipped ones are 0.5 px off."""
    w = image.shape[1]

    def offset(precise):
        opts = DetectOptions(features=500, precise_upscale=precise)
        a, b = detect(image, opts), detect(image[:, ::-1].copy(), opts)
        back = b.points.copy()
        back[:, 0] = (w - 1) - back[:, 0]
        d = np.abs(a.points[:, None, :] - back[None, :, :]).sum(axis=2)
        near = d.min(axis=1) < 1.0
        i, j = np.flatnonzero(near), d.argmin(axis=1)[near]
        return float(np.median(back[j, 0] - a.points[i, 0]))

    assert abs(offset(True)) < 0.05
    assert abs(offset(False) + 0.5) < 0.1


def test_a_window_gives_whole_image_positions(image):
    opts = DetectOptions(features=300)
    window = detect(image, opts, window=((200, 520), (40, 200)))
    assert len(window) > 50
    assert (window.points[:, 0] >= 200).all() and (window.points[:, 0] < 520).all()
    assert (window.points[:, 1] >= 40).all() and (window.points[:, 1] < 200).all()
    assert len(detect(image, opts, window=((10, 11), (0, 100)))) == 0


def test_descriptors_are_integers_0_to_255(image):
    f = detect(image, DetectOptions(features=500))
    assert f.descriptors.dtype == np.float32 and len(f) > 100
    np.testing.assert_array_equal(f.descriptors, f.descriptors.astype(np.uint8))


# ---------------------------------------------------------------------------------- matching


def test_band_matching_keeps_rows_and_positive_disparity():
    d = np.eye(4, 128) * 10
    left = _features([[100, 50], [200, 80], [300, 20], [50, 60]], d)
    # right: 0 on the same row with disparity 10; 1 on another row; 2 negative disparity; 3 fine
    right = _features([[90, 50.5], [190, 90], [310, 20], [20, 60]], d)
    lone = MatchPolicy(0.8, lone=True, one_to_one="unique")
    assert match_band(left, right, lone, max_dy=1.0).tolist() == [[0, 0], [3, 3]]
    # each of those has a single candidate in its band: the strict policy drops them
    assert match_band(left, right, TRIANGULATION, max_dy=1.0).tolist() == []
    assert len(match_ratio(left, right, MatchPolicy(0.8, one_to_one="none"))) == 4


def test_ratio_test_among_band_candidates():
    base = np.zeros((3, 128))
    base[0, 0], base[1, 1], base[2, 2] = 10, 10, 10
    left = _features([[100, 50]], base[:1])
    # two candidates on the row: one near, one far -> passes; two equally near -> fails
    right = _features([[90, 50], [80, 50]], [base[0] + 0.1, base[1]])
    assert match_band(left, right, TRIANGULATION, 1.0).tolist() == [[0, 0]]
    right = _features([[90, 50], [80, 50]], [base[0] + 0.1, base[0] - 0.1])
    assert match_band(left, right, TRIANGULATION, 1.0).tolist() == []


def test_mutual_and_unique_differ_where_the_nearest_source_fails_its_ratio_test():
    """Left 0 is right 0's nearest, but fails its ratio test (a twin of right 0 in its band); left 1,
    on a row that does not see the twin, passes with right 0. "unique" keeps left 1 (the closest of
    the sources that passed); "mutual" drops it (right 0's nearest left keypoint is left 0)."""
    e = np.eye(128, dtype=np.float32)
    left = _features([[100, 50], [110, 51.5]], [10 * e[0] + 3 * e[1], 10 * e[0] + 4 * e[2]])
    right = _features([[90, 50.75], [80, 49.5], [70, 51.5]], [10 * e[0], 10 * e[0] + 0.001 * e[5], 10 * e[3]])
    assert match_band(left, right, MatchPolicy(0.8, one_to_one="unique"), 1.0).tolist() == [[1, 0]]
    assert match_band(left, right, MatchPolicy(0.8, one_to_one="mutual"), 1.0).tolist() == []
    assert match_band(left, right, MatchPolicy(0.8, one_to_one="none"), 1.0).tolist() == [[1, 0]]


def test_unique_keeps_the_closest_of_two_sources():
    e = np.eye(128, dtype=np.float32)
    left = _features([[100, 50], [110, 50]], [10 * e[0] + e[1], 10 * e[0] + 2 * e[1]])
    right = _features([[90, 50], [60, 50]], [10 * e[0], 10 * e[2]])
    assert match_band(left, right, MatchPolicy(0.8, one_to_one="none"), 1.0).tolist() == [[0, 0], [1, 0]]
    for rule in ("unique", "mutual"):
        assert match_band(left, right, MatchPolicy(0.8, one_to_one=rule), 1.0).tolist() == [[0, 0]], rule


def test_temporal_matching_is_one_to_one():
    rng = np.random.default_rng(0)
    d = rng.standard_normal((50, 128)).astype(np.float32)
    a = _features(rng.random((50, 2)) * 100, d)
    b = _features(rng.random((50, 2)) * 100, d[::-1] + 0.01 * rng.standard_normal((50, 128)))
    for rule in ("unique", "mutual", "none"):
        pairs = match_ratio(a, b, MatchPolicy(0.8, one_to_one=rule))
        assert len(pairs) == 50, rule
        np.testing.assert_array_equal(pairs[:, 1], 49 - pairs[:, 0])


def test_lone_target_in_whole_image_matching():
    a = _features([[0, 0]], np.eye(1, 128))
    b = _features([[5, 5]], np.eye(1, 128))
    assert match_ratio(a, b, MatchPolicy(0.8, lone=True, one_to_one="unique")).tolist() == [[0, 0]]
    assert match_ratio(a, b, MatchPolicy(0.8, lone=False)).tolist() == []


# ---------------------------------------------------------------------------------- the table


def _table(image):
    opts = DetectOptions(features=400)
    found = [detect(image, opts), Features.empty(), detect(image[:, ::-1].copy(), opts)]
    return found, dict(
        sequence="04", camera="image_1", features=found, seconds=[0.1, 0.2, 0.3], image_size=(640, 240), opts=opts
    )


def test_the_table_round_trips_losslessly(tmp_path, image):
    found, kw = _table(image)
    write_features(tmp_path / "f.arrow", **kw)
    table = open_features(tmp_path / "f.arrow", "04", "image_1")
    assert len(table) == 3 and table.image_size == (640, 240) and table.detect_options == kw["opts"]
    assert table.window is None  # the whole image
    np.testing.assert_array_equal(table.seconds, [0.1, 0.2, 0.3])
    for k, f in enumerate(found):
        got = table.features(k)
        np.testing.assert_array_equal(got.points, f.points)
        np.testing.assert_array_equal(got.descriptors, f.descriptors)  # uint8 on disk, exact in float32
        assert got.descriptors.dtype == np.float32
    # 8 bytes of position and 128 of descriptor per keypoint, plus a little
    keypoints = sum(len(f) for f in found)
    assert (tmp_path / "f.arrow").stat().st_size < keypoints * 136 + 4096


def test_the_table_refuses_what_it_cannot_hold(tmp_path, image):
    found, kw = _table(image)
    blurred = Features(found[0].points, found[0].descriptors + 0.5)
    with pytest.raises(ValueError, match="not integers in 0..255"):
        features_batch(**{**kw, "features": [blurred], "seconds": [0.1]})
    write_features(tmp_path / "f.arrow", **kw)
    with pytest.raises(DataError, match="holds camera image_1, expected image_0"):
        open_features(tmp_path / "f.arrow", camera="image_0")
    with pytest.raises(DataError, match="holds sequence 04, expected 05"):
        open_features(tmp_path / "f.arrow", sequence="05")


def test_the_table_keeps_its_window_and_refuses_the_older_format(tmp_path, image):
    _, kw = _table(image)
    write_features(tmp_path / "w.arrow", **{**kw, "window": ((96, 400), (0, 240))})
    assert open_features(tmp_path / "w.arrow").window == ((96, 400), (0, 240))
    batch = features_batch(**kw)
    meta = {k.decode(): v for k, v in batch.schema.metadata.items()}
    for changes, message in (
        ({"format": b'"wganvo.features/1"'}, "an older format .* run features again"),
        ({"window": b"[96, 400]"}, r"metadata window is \[96, 400\], expected null or"),
    ):
        old = batch.replace_schema_metadata({**meta, **changes})
        with pa.OSFile(str(tmp_path / "old.arrow"), "wb") as sink, pa.ipc.new_file(sink, old.schema) as writer:
            writer.write_batch(old)
        with pytest.raises(DataError, match=message):
            open_features(tmp_path / "old.arrow")


def test_a_flipped_byte_is_named(tmp_path, image):
    _, kw = _table(image)
    path = tmp_path / "f.arrow"
    write_features(path, **kw)
    data = bytearray(path.read_bytes())
    # a byte in the middle of the descriptors (the largest buffer)
    data[len(data) // 2] ^= 0x01
    path.write_bytes(bytes(data))
    with pytest.raises(DataError, match="does not match its checksum"):
        open_features(path)
    with pytest.raises(DataError, match="no such features table"):
        open_features(tmp_path / "missing.arrow")
