"""The points table: schema, ragged round trip (empty frames too), zero-copy reading."""

import numpy as np
import pyarrow as pa
import pytest

from wganvo.data.points import open_points, write_points
from wganvo.errors import DataError


def test_round_trip_with_empty_frames(tmp_path, rng):
    rows = [rng.normal(size=(n, 3)).astype(np.float32) for n in (5, 0, 3, 0, 7)]
    path = tmp_path / "04.arrow"
    write_points(path, sequence="04", points=rows, extra={"max_points": 256})
    table = open_points(path)
    assert len(table) == 5 and table.name == "04" and not table.mirrored
    np.testing.assert_array_equal(table.counts, [5, 0, 3, 0, 7])
    for k, expected in enumerate(rows):
        np.testing.assert_array_equal(table.points(k), expected)
    assert table.metadata["max_points"] == 256
    assert not table.values.flags.owndata and not table.offsets.flags.owndata
    schema = pa.ipc.open_file(pa.memory_map(str(path))).schema
    assert schema.field("frame").type == pa.int32()
    assert schema.field("points").type == pa.list_(pa.list_(pa.float32(), 3))


def test_not_a_points_table(tmp_path, rng):
    from wganvo.data.frames import write_frames

    path = tmp_path / "00.arrow"
    write_frames(
        path,
        sequence="00",
        images=np.zeros((2, 4, 4), np.uint8),
        K=np.eye(3),
        native_size=(4, 4),
        crop_box=(0, 0, 4, 4),
        poses=None,
    )
    with pytest.raises(DataError, match="expected columns frame"):
        open_points(path)
