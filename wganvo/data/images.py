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

import cv2
import numpy as np

from wganvo.errors import DataError
from wganvo.fsutil import read_bytes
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


_PNG_COLOUR = {0: "grey", 2: "colour (RGB)", 3: "palette", 4: "grey + alpha", 6: "colour (RGBA)"}


GREY_CAMERAS = ("image_0", "image_1")  # KITTI's grey cameras; image_2 and image_3 are colour (RGB)


def check_grey_header(data: bytes | memoryview, path: str | os.PathLike[str], grey: bool = True) -> None:
    """A grey camera's frame is an 8-bit grey PNG, a colour camera's an 8-bit RGB one (`grey=False`):
    its IHDR (bytes 8..33) says so, or a DataError.

    Decoding with IMREAD_GRAYSCALE would quietly turn a colour frame grey and a 16-bit one into its
    high byte: a frame of another camera, or another format, never reaches the network unnoticed."""
    head = bytes(memoryview(data)[:33])
    if len(head) < 33 or head[12:16] != b"IHDR":
        raise DataError(f"{path}: truncated PNG (no IHDR chunk)")
    depth, colour = head[24], head[25]
    if (depth, colour) != ((8, 0) if grey else (8, 2)):
        kind = f"{depth}-bit {_PNG_COLOUR.get(colour, f'colour type {colour}')}"
        wanted = "a grey camera's frames are 8-bit grey" if grey else "a colour camera's frames are 8-bit RGB"
        raise DataError(f"{path}: a {kind} PNG, but {wanted}")


def read_grey(path: str | os.PathLike[str]) -> np.ndarray:
    """(H, W) uint8 grey image of an 8-bit grey PNG file; DataError naming the file when missing,
    corrupt or of another kind (colour, 16-bit). Decoded from bytes: OpenCV never sees the name."""
    data = read_bytes(path, "image")
    check_png(data, path)
    check_grey_header(data, path)
    image = cv2.imdecode(np.frombuffer(data, dtype=np.uint8), cv2.IMREAD_GRAYSCALE)
    if image is None:
        raise DataError(f"{path}: cannot decode the PNG image")
    return image


def opencv_path(path: str | os.PathLike[str]) -> str:
    """`path` as the str an OpenCV function may be given: OpenCV's Python binding crashes the process
    (SIGSEGV, no message) on a name that is not UTF-8, so such a name is one DataError line instead.
    Only for what OpenCV must open itself (a video); images are decoded from bytes."""
    text = os.fspath(path)
    try:
        text.encode("utf-8")
    except UnicodeEncodeError:
        raise DataError(f"{text!r}: the file name is not UTF-8, which OpenCV cannot open (rename it)") from None
    return text


def check_jpeg(data: bytes | memoryview, path: str | os.PathLike[str]) -> None:
    """A JPEG starts with SOI and ends with EOI (after optional padding); libjpeg decodes a truncated
    one anyway, grey below the cut, with only a warning on stderr."""
    view = bytes(data[:2]), bytes(data[-64:]).rstrip(b"\x00\r\n ")
    if view[0] != b"\xff\xd8":
        raise DataError(f"{path}: not a JPEG file (bad signature)")
    if not view[1].endswith(b"\xff\xd9"):
        raise DataError(f"{path}: truncated JPEG ({len(data)} bytes, no end-of-image marker)")


def read_image_grey(path: str | os.PathLike[str]) -> np.ndarray:
    """(H, W) uint8 grey image of any 8-bit image file OpenCV decodes (colour is converted, as a video's
    frames are); one DataError line naming the file when it is missing, truncated, undecodable or
    not 8-bit. Decoded from bytes: OpenCV never sees the file name."""
    data = read_bytes(path, "image")
    suffix = os.path.splitext(os.fspath(path))[1].lower()
    if suffix == ".png":
        check_png(data, path)
    elif suffix in (".jpg", ".jpeg"):
        check_jpeg(data, path)
    image = cv2.imdecode(np.frombuffer(data, dtype=np.uint8), cv2.IMREAD_UNCHANGED)
    if image is None:
        raise DataError(f"{path}: not a readable image")
    if image.dtype != np.uint8:
        raise DataError(f"{path}: a {image.dtype} image ({image.dtype.itemsize * 8}-bit), expected 8-bit")
    if image.ndim == 3 and image.shape[2] == 1:
        image = image[:, :, 0]
    elif image.ndim == 3:
        code = cv2.COLOR_BGRA2GRAY if image.shape[2] == 4 else cv2.COLOR_BGR2GRAY
        image = cv2.cvtColor(image, code)
    return np.ascontiguousarray(image)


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
