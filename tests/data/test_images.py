"""Raw PNG reading: corrupt, truncated and missing files are named; the pool keeps order and errors."""

import threading

import cv2
import numpy as np
import pytest

from wganvo.data.images import check_png, map_ordered, read_grey
from wganvo.errors import DataError


def test_corrupt_pngs_are_named(tmp_path):
    good = tmp_path / "good.png"
    cv2.imwrite(str(good), np.arange(64 * 48, dtype=np.uint16).reshape(48, 64).astype(np.uint8))
    data = good.read_bytes()
    check_png(data, good)
    (tmp_path / "short.png").write_bytes(data[: len(data) // 2])
    flipped = bytearray(data)
    flipped[len(data) // 2] ^= 0x10
    (tmp_path / "flip.png").write_bytes(bytes(flipped))
    (tmp_path / "text.png").write_text("hello")
    with pytest.raises(DataError, match=r"short\.png: truncated PNG"):
        read_grey(tmp_path / "short.png")
    with pytest.raises(DataError, match=r"flip\.png: corrupt PNG \(CRC mismatch"):
        read_grey(tmp_path / "flip.png")
    with pytest.raises(DataError, match=r"text\.png: not a PNG file"):
        read_grey(tmp_path / "text.png")
    with pytest.raises(DataError, match=r"gone\.png: no such image"):
        read_grey(tmp_path / "gone.png")


def test_pool_raises_the_first_failure_in_index_order():
    done = []
    lock = threading.Lock()

    def work(i):
        if i in (3, 7):
            raise DataError(f"frame {i}")
        with lock:
            done.append(i)

    with pytest.raises(DataError, match="frame 3"):
        map_ordered(work, 10, workers=2)
    ticks = []
    map_ordered(lambda i: None, 5, workers=2, progress=ticks.append)
    assert ticks == [1] * 5
