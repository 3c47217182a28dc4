"""Reading the raw PNG frames, and the thread pool the data stages share.

Every file is first checked chunk by chunk (signature, lengths, CRCs, IEND), so that a corrupt file
is reported as one line naming it instead of libpng's own message on stderr; then OpenCV decodes it.
OpenCV releases the GIL while it decodes (and while SIFT runs), so a thread pool keeps every core
busy without copying images between processes.
"""

from __future__ import annotations

import os
import zlib
from collections.abc import Callable
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

import cv2
import numpy as np

from wganvo.errors import DataError
from wganvo.progress import ProgressFn

PNG_SIGNATURE = b"\x89PNG\r\n\x1a\n"


# --------------------------------------------------------------------------------------------
# Images


def check_png(data: bytes | memoryview, path: str | os.PathLike[str]) -> None:
    """Walk the PNG chunks of `data`: signature, chunk lengths, CRCs, and a final IEND.

    Costs a CRC pass (~0.1 ms for a KITTI frame); catches truncated, garbled and bit-flipped files.
    """
    view = memoryview(data)
    n = len(view)
    if bytes(view[:8]) != PNG_SIGNATURE:
        raise DataError(f"{path}: not a PNG file (bad signature)")
    pos = 8
    while True:
        if pos + 12 > n:
            raise DataError(f"{path}: truncated PNG ({n} bytes, no IEND chunk)")
        length = int.from_bytes(view[pos : pos + 4], "big")
        kind = bytes(view[pos + 4 : pos + 8]).decode("latin-1")
        end = pos + 12 + length
        if end > n:
            raise DataError(f"{path}: truncated PNG ({n} bytes; a {kind} chunk needs {end})")
        crc = int.from_bytes(view[end - 4 : end], "big")
        if zlib.crc32(view[pos + 4 : end - 4]) != crc:
            raise DataError(f"{path}: corrupt PNG (CRC mismatch in the {kind} chunk)")
        if kind == "IEND":
            return
        pos = end


def read_grey(path: str | os.PathLike[str]) -> np.ndarray:
    """(H, W) uint8 grey image of a PNG file; DataError naming the file when missing or corrupt."""
    try:
        data = Path(path).read_bytes()
    except FileNotFoundError:
        raise DataError(f"{path}: no such image") from None
    except IsADirectoryError:
        raise DataError(f"{path}: is a folder, expected a PNG image") from None
    check_png(data, path)
    image = cv2.imdecode(np.frombuffer(data, dtype=np.uint8), cv2.IMREAD_GRAYSCALE)
    if image is None:
        raise DataError(f"{path}: cannot decode the PNG image")
    return image


# --------------------------------------------------------------------------------------------
# Parallel work


def map_ordered(fn: Callable[[int], None], n: int, workers: int, progress: ProgressFn | None = None) -> None:
    """Run fn(0..n-1) on a thread pool; the first failure (in index order) is raised, the rest cancelled."""
    if workers <= 1:
        for i in range(n):
            fn(i)
            if progress:
                progress(1)
        return
    with ThreadPoolExecutor(max_workers=workers) as pool:
        futures = [pool.submit(fn, i) for i in range(n)]
        try:
            for fut in futures:
                fut.result()
                if progress:
                    progress(1)
        except BaseException:
            for fut in futures:
                fut.cancel()
            raise
