"""Nothing crashes below Python (issue 20, class 4) and images of the wrong kind (class 7).

Every reader of the project's input files, times every hostile kind of path (a name that is not
UTF-8, a dangling link, a link loop, a folder where the file should be, a missing file) and, for
text, content that is not UTF-8: one DataError line naming the file, never a crash. The image
readers, times every kind of PNG a grey camera must not hold (colour, palette, grey + alpha,
16-bit) and every truncation of a JPEG or PNG. The process-level cases (OpenCV segfaults on a
non-UTF-8 name) run `wganvo` in a subprocess, so a crash is a failed test, not a dead test run."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import cv2
import numpy as np
import pytest

from wganvo.data import images, kitti, local
from wganvo.errors import DataError
from wganvo.fsutil import read_json

ROOT = Path(__file__).resolve().parents[2]
BAD_NAME = os.fsdecode(b"frame\xff\xfe")  # not UTF-8: a surrogate-escaped str, as os.listdir returns it


def _png(image: np.ndarray) -> bytes:
    return cv2.imencode(".png", image)[1].tobytes()


GREY = np.tile(np.arange(64, dtype=np.uint8), (48, 1))
GOOD = {
    "png": _png(GREY),
    "calib": b"P0: " + b" ".join([b"1"] * 12) + b"\n",
    "times": b"0.0\n0.1\n",
    "poses": b"1 0 0 0 0 1 0 0 0 0 1 0\n",
    "json": b'{"a": 1}\n',
}
READERS = {
    "read_grey": ("png", images.read_grey),
    "read_image_grey": ("png", images.read_image_grey),
    "png_size (local source check)": ("png", local.png_size),
    "read_calib": ("calib", kitti.read_calib),
    "read_times": ("times", kitti.read_times),
    "read_pose_file": ("poses", kitti.read_pose_file),
    "read_json": ("json", read_json),
}
PATH_KINDS = ["missing", "dangling_link", "link_loop", "folder", "non_utf8_text"]


@pytest.mark.parametrize("kind", PATH_KINDS)
@pytest.mark.parametrize("reader", sorted(READERS))
def test_every_reader_gives_one_line_for_every_bad_path(tmp_path, reader, kind):
    content, fn = READERS[reader]
    path = tmp_path / f"x.{content}"
    if kind == "dangling_link":
        path.symlink_to(tmp_path / "gone")
    elif kind == "link_loop":
        path.symlink_to(tmp_path / "loop2")
        (tmp_path / "loop2").symlink_to(path)
    elif kind == "folder":
        path.mkdir()
    elif kind == "non_utf8_text":
        if content == "png":
            pytest.skip("an image is not text")
        path.write_bytes(GOOD[content][:3] + b"\xff\xfe" + GOOD[content][3:])
    with pytest.raises(DataError) as e:
        fn(path)
    assert "\n" not in str(e.value) and str(path) in str(e.value)


@pytest.mark.parametrize("reader", sorted(READERS))
def test_every_reader_reads_a_non_utf8_file_name(tmp_path, reader):
    content, fn = READERS[reader]
    path = tmp_path / f"{BAD_NAME}.{content}"
    path.write_bytes(GOOD[content])
    fn(path)  # reads it (OpenCV never sees the name)


def _colour_kinds() -> dict[str, bytes]:
    rgb = np.dstack([GREY, GREY[:, ::-1], GREY // 2])
    palette = _png_palette()
    return {
        "colour (RGB)": _png(rgb),
        "colour (RGBA)": _png(np.dstack([rgb, GREY])),
        "16-bit grey": _png(GREY.astype(np.uint16) * 257),
        "16-bit colour": _png(rgb.astype(np.uint16) * 257),
        "palette": palette,
        "grey + alpha": _png_grey_alpha(),
    }


def _chunk(kind: bytes, data: bytes) -> bytes:
    import zlib

    return len(data).to_bytes(4, "big") + kind + data + zlib.crc32(kind + data).to_bytes(4, "big")


def _raw_png(colour_type: int, channels: int, plte: bytes = b"") -> bytes:
    import zlib

    h, w = GREY.shape
    ihdr = w.to_bytes(4, "big") + h.to_bytes(4, "big") + bytes([8, colour_type, 0, 0, 0])
    rows = b"".join(b"\x00" + bytes(np.repeat(GREY[y], channels)) for y in range(h))
    body = _chunk(b"IHDR", ihdr) + (_chunk(b"PLTE", plte) if plte else b"") + _chunk(b"IDAT", zlib.compress(rows))
    return images.PNG_SIGNATURE + body + _chunk(b"IEND", b"")


def _png_palette() -> bytes:
    return _raw_png(3, 1, bytes(range(256)) * 3)


def _png_grey_alpha() -> bytes:
    return _raw_png(4, 2)


COLOUR = _colour_kinds()


@pytest.mark.parametrize("reader", ["read_grey", "png_size (local source check)"])
@pytest.mark.parametrize("kind", sorted(COLOUR))
def test_a_grey_camera_refuses_every_other_kind_of_png(tmp_path, reader, kind):
    path = tmp_path / "000000.png"
    path.write_bytes(COLOUR[kind])
    with pytest.raises(DataError, match=r"000000\.png: a .*PNG, but a grey camera's frames are 8-bit grey") as e:
        READERS[reader][1](path)
    assert kind.split(" (")[0].split()[-1] in str(e.value)


def _truncations(data: bytes) -> list[bytes]:
    return [data[:n] for n in (len(data) // 4, len(data) // 2, len(data) - 40, len(data) - 2)]


JPEG = cv2.imencode(".jpg", np.dstack([GREY] * 3))[1].tobytes()
TRUNCATED = {
    f"{kind}_{k}": (kind, cut)
    for kind, data in (("jpg", JPEG), ("png", GOOD["png"]))
    for k, cut in enumerate(_truncations(data))
}


@pytest.mark.parametrize("case", sorted(TRUNCATED))
def test_infer_refuses_every_truncated_image(tmp_path, case):
    suffix, data = TRUNCATED[case]
    path = tmp_path / f"000001.{suffix}"
    path.write_bytes(data)
    with pytest.raises(DataError, match="truncated") as e:
        images.read_image_grey(path)
    assert str(path) in str(e.value)


@pytest.mark.parametrize("kind", ["16-bit grey", "16-bit colour"])
def test_infer_refuses_16_bit_images(tmp_path, kind):
    path = tmp_path / "a.png"
    path.write_bytes(COLOUR[kind])
    with pytest.raises(DataError, match="16-bit"):
        images.read_image_grey(path)


def test_infer_takes_colour_and_grey_8_bit_images(tmp_path):
    for name, data in (("a.jpg", JPEG), ("b.png", COLOUR["colour (RGB)"]), ("c.png", GOOD["png"])):
        (tmp_path / name).write_bytes(data)
        assert images.read_image_grey(tmp_path / name).shape == GREY.shape


# ---- the whole command, in a subprocess: a crash below Python is a failure here, not a dead test run


def _wganvo(*args: str, cwd: Path) -> subprocess.CompletedProcess:
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    cmd = [sys.executable, "-m", "stages.cli", *args]
    return subprocess.run(cmd, cwd=cwd, env=env, capture_output=True, timeout=300)


def _frames_folder(tiny_project: Path, tmp: Path, names: list[str]) -> Path:
    src = sorted((tiny_project / "raw/sequences/03/image_0").glob("*.png"))
    folder = tmp / "frames"
    folder.mkdir()
    for k, name in enumerate(names):
        (folder / name).write_bytes(src[k].read_bytes())
    return folder


INFER_FOLDERS = {
    "non_utf8_names": ([f"{BAD_NAME}{k:02d}.png" for k in range(4)], 0),
    "a_folder_named_as_a_frame": (["000000.png", "000001.png"], "000002.png/"),
    "a_dangling_link_as_a_frame": (["000000.png", "000001.png"], "000002.png@"),
    "a_truncated_jpeg": (["000000.png", "000001.png"], "000002.jpg~"),
}


@pytest.mark.slow
@pytest.mark.parametrize("case", sorted(INFER_FOLDERS))
def test_infer_on_hostile_folders(tiny_project, tmp_path, case):
    from tests.faults._project import CROP

    names, extra = INFER_FOLDERS[case]
    folder = _frames_folder(tiny_project, tmp_path, names)
    if extra == "000002.png/":
        (folder / "000002.png").mkdir()
    elif extra == "000002.png@":
        (folder / "000002.png").symlink_to(tmp_path / "gone.png")
    elif extra == "000002.jpg~":
        (folder / "000002.jpg").write_bytes(JPEG[: len(JPEG) // 2])
    out = tmp_path / "t.txt"
    res = _wganvo(
        "infer",
        "--model",
        str(tiny_project / "model.pt"),
        "--images",
        os.fsencode(folder).decode("utf-8", "surrogateescape"),
        "--crop",
        str(CROP[0]),
        str(CROP[1]),
        "--out",
        str(out),
        cwd=tmp_path,
    )
    assert res.returncode >= 0, f"killed by signal {-res.returncode}: {res.stderr[-2000:]!r}"
    if extra == 0:
        assert res.returncode == 0, res.stderr
        assert out.is_file()
    else:
        errors = [line for line in res.stderr.decode(errors="replace").splitlines() if line.startswith("error:")]
        assert res.returncode == 2 and len(errors) == 1 and "000002" in errors[0], res.stderr
        assert not out.exists()


@pytest.mark.slow
def test_infer_on_a_video_with_a_non_utf8_name_is_one_line(tiny_project, tmp_path):
    video = Path(os.fsencode(tmp_path).decode("utf-8", "surrogateescape")) / f"{BAD_NAME}.avi"
    video.write_bytes(b"not really a video")
    res = _wganvo(
        "infer",
        "--model",
        str(tiny_project / "model.pt"),
        "--video",
        str(video),
        "--out",
        str(tmp_path / "t.txt"),
        cwd=tmp_path,
    )
    assert res.returncode == 2, f"rc {res.returncode}: {res.stderr[-2000:]!r}"
    assert b"not UTF-8" in res.stderr
