"""The frames table: schema, round trip, zero-copy memory-mapped reading, bad files."""

import numpy as np
import pyarrow as pa
import pytest

from tests.poses import random_poses
from wganvo.data.frames import open_frames, write_frames
from wganvo.errors import DataError


def _write(path, rng, n=7, poses=True, **kw):
    images = rng.integers(0, 256, size=(n, 96, 128), dtype=np.uint8)
    T = random_poses(rng, n) if poses else None
    K = np.array([[184.0, 0, 63.2], [0, 184.0, 47.1], [0, 0, 1]])
    write_frames(
        path, sequence="05", images=images, K=K, native_size=(1241, 376), crop_box=(370, 0, 500, 375), poses=T, **kw
    )
    return images, T, K


def test_round_trip_and_schema(tmp_path, rng):
    path = tmp_path / "05.arrow"
    images, T, K = _write(path, rng)
    table = open_frames(path)
    np.testing.assert_array_equal(table.images, images)
    np.testing.assert_allclose(table.poses, T, rtol=0, atol=0)
    np.testing.assert_array_equal(table.K, K)
    np.testing.assert_array_equal(table.frames, np.arange(7))
    assert (table.sequence, table.mirrored, table.name) == ("05", False, "05")
    assert table.native_size == (1241, 376) and table.crop_box == (370, 0, 500, 375)
    assert table.image_size == (128, 96) and len(table) == 7

    # The schema the README documents (Data files), read back with plain pyarrow.
    schema = pa.ipc.open_file(pa.memory_map(str(path))).schema
    assert schema.field("frame").type == pa.int32()
    assert schema.field("image").type == pa.binary(96 * 128)
    assert schema.field("T_w_c").type == pa.list_(pa.float64(), 12)
    meta = {k.decode(): v.decode() for k, v in schema.metadata.items()}
    assert meta["sequence"] == '"05"' and meta["mirrored"] == "false"
    assert meta["native_size"] == "[1241, 376]" and meta["crop_box"] == "[370, 0, 500, 375]"


def test_open_is_zero_copy(tmp_path, rng):
    path = tmp_path / "05.arrow"
    _write(path, rng, n=50)
    before = pa.total_allocated_bytes()
    table = open_frames(path)
    # Nothing of the 600 kB of images was copied into Arrow or numpy memory.
    assert pa.total_allocated_bytes() - before < 4096
    assert not table.images.flags.owndata and not table.images.flags.writeable
    assert not table.pose_rows.flags.owndata
    # The view is of the mapped file itself: its bytes are at the file's image buffer.
    raw = path.read_bytes()
    assert raw.find(table.images[3].tobytes()) > 0


def test_no_ground_truth_has_no_pose_column(tmp_path, rng):
    path = tmp_path / "11.arrow"
    _write(path, rng, poses=False)
    table = open_frames(path)
    assert table.poses is None and table.pose_rows is None
    assert "T_w_c" not in pa.ipc.open_file(pa.memory_map(str(path))).schema.names


def test_bad_files_raise_one_line_errors(tmp_path, rng):
    junk = tmp_path / "junk.arrow"
    junk.write_bytes(b"not arrow at all")
    with pytest.raises(DataError, match="junk.arrow: not an Arrow IPC file"):
        open_frames(junk)
    with pytest.raises(DataError, match="missing.arrow: no such frames table"):
        open_frames(tmp_path / "missing.arrow")
    other = tmp_path / "other.arrow"
    batch = pa.record_batch([pa.array([1, 2], pa.int32())], names=["frame"])
    with pa.OSFile(str(other), "wb") as sink, pa.ipc.new_file(sink, batch.schema) as w:
        w.write_batch(batch)
    with pytest.raises(DataError, match="metadata lacks"):
        open_frames(other)


def test_an_interrupted_write_leaves_the_old_table(tmp_path, rng, monkeypatch):
    path = tmp_path / "05.arrow"
    _write(path, rng)
    before = path.read_bytes()

    def dies_half_way(sink, schema):
        sink.write(b"ARROW1 half a file")
        raise KeyboardInterrupt

    monkeypatch.setattr(pa.ipc, "new_file", dies_half_way)
    with pytest.raises(KeyboardInterrupt):
        _write(path, rng)
    assert path.read_bytes() == before
    assert sorted(p.name for p in tmp_path.iterdir()) == ["05.arrow"]
