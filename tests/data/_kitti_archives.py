"""Test fixtures for the KITTI sources: tiny KITTI-layout folders, the four odometry archives built
from them (ZIP64, stored and deflated members), and a local HTTP server with misbehaviours."""

from __future__ import annotations

import contextlib
import io
import socket
import struct
import threading
import zipfile
from collections.abc import Iterator, Mapping
from dataclasses import dataclass, field
from http.server import BaseHTTPRequestHandler, ThreadingHTTPServer
from pathlib import Path

import cv2
import numpy as np

from wganvo.data.kitti import write_calib, write_poses, write_times
from wganvo.geometry.se3 import make_pose

FX, CX, CY, BASELINE = 718.856, 607.1928, 185.2157, 0.537


def tiny_png(rng: np.random.Generator, w: int = 40, h: int = 12, channels: int = 1) -> bytes:
    """A random-noise PNG (incompressible, so archive byte counts mean something)."""
    shape = (h, w) if channels == 1 else (h, w, channels)
    ok, buf = cv2.imencode(".png", rng.integers(0, 256, size=shape, dtype=np.uint8))
    assert ok
    return buf.tobytes()


def calib_matrices() -> dict[str, np.ndarray]:
    K = np.array([[FX, 0, CX], [0, FX, CY], [0, 0, 1.0]])
    P0 = np.hstack([K, np.zeros((3, 1))])
    P1 = P0.copy()
    P1[0, 3] = -FX * BASELINE
    Tr = np.hstack([np.eye(3), np.array([[0.0], [-0.08], [-0.27]])])
    return {"P0": P0, "P1": P1, "P2": P0.copy(), "P3": P1.copy(), "Tr": Tr}


def make_kitti_tree(
    root: Path,
    frames: Mapping[str, int],
    cameras: tuple[str, ...] = ("image_0", "image_1", "image_2", "image_3"),
    seed: int = 0,
) -> Path:
    """A KITTI odometry folder: `root/sequences/XX/...` and `root/poses/XX.txt` (00-10 only)."""
    rng = np.random.default_rng(seed)
    for seq, n in frames.items():
        folder = root / "sequences" / seq
        for cam in cameras:
            (folder / cam).mkdir(parents=True, exist_ok=True)
            colour = cam in ("image_2", "image_3")
            for i in range(n):
                (folder / cam / f"{i:06d}.png").write_bytes(tiny_png(rng, channels=3 if colour else 1))
        write_calib(folder / "calib.txt", calib_matrices())
        write_times(folder / "times.txt", [0.1 * i for i in range(n)])
        if int(seq) <= 10:
            (root / "poses").mkdir(parents=True, exist_ok=True)
            t = np.stack([np.zeros(n), np.zeros(n), np.arange(n) * 1.0], axis=1)
            write_poses(root / "poses" / f"{seq}.txt", make_pose(np.broadcast_to(np.eye(3), (n, 3, 3)), t))
    return root


def to_zip64(data: bytes) -> bytes:
    """Rewrite an archive's central directory and end records in ZIP64 form: every size and offset
    0xFFFFFFFF in the fixed fields with the real values in a ZIP64 extra field, a ZIP64 end record
    and locator. (`zipfile` writes these only past 4 GiB or 65535 members.)"""
    zf = zipfile.ZipFile(io.BytesIO(data))
    infos = zf.infolist()
    cd_offset = zf.start_dir
    cd = bytearray()
    for zi in infos:
        name, flags = zi._encodeFilenameFlags()
        extra = struct.pack("<HHQQQ", 1, 24, zi.file_size, zi.compress_size, zi.header_offset)
        dt = zi.date_time
        dosdate = (dt[0] - 1980) << 9 | dt[1] << 5 | dt[2]
        dostime = dt[3] << 11 | dt[4] << 5 | (dt[5] // 2)
        cd += (
            struct.pack(
                "<4sHHHHHHIIIHHHHHII",
                b"PK\x01\x02",
                (zi.create_system << 8) | 45,
                45,
                flags,
                zi.compress_type,
                dostime,
                dosdate,
                zi.CRC,
                0xFFFFFFFF,
                0xFFFFFFFF,
                len(name),
                len(extra),
                0,
                0,
                zi.internal_attr,
                zi.external_attr,
                0xFFFFFFFF,
            )
            + name
            + extra
        )
    n = len(infos)
    eocd64 = struct.pack("<4sQHHIIQQQQ", b"PK\x06\x06", 44, 45, 45, 0, 0, n, n, len(cd), cd_offset)
    locator = struct.pack("<4sIQI", b"PK\x06\x07", 0, cd_offset + len(cd), 1)
    eocd = struct.pack("<4sHHHHIIH", b"PK\x05\x06", 0, 0, 0xFFFF, 0xFFFF, 0xFFFFFFFF, 0xFFFFFFFF, 0)
    return data[:cd_offset] + bytes(cd) + eocd64 + locator + eocd


def build_zip(entries: list[tuple[str, bytes]], method: int, zip64: bool = False, comment: bytes = b"") -> bytes:
    buf = io.BytesIO()
    with zipfile.ZipFile(buf, "w", compression=method) as zf:
        for name, payload in entries:
            with zf.open(zipfile.ZipInfo(name, date_time=(2013, 1, 1, 0, 0, 0)), "w", force_zip64=zip64) as f:
                f.write(payload)
        zf.comment = comment
    data = buf.getvalue()
    return to_zip64(data) if zip64 else data


def build_archives(tree: Path, zip64: bool = True) -> dict[str, bytes]:
    """The four KITTI odometry archives of a folder made by `make_kitti_tree`, in the official layout
    (`dataset/...`), members ordered as in the real ones (sequence, camera, frame). The grey archive
    is ZIP64 with deflated members; colour is stored (and ZIP64); calib and poses plain deflated."""

    def files(pattern: str) -> list[tuple[str, bytes]]:
        found = sorted(p for p in tree.glob(pattern) if p.is_file())
        return [("dataset/" + p.relative_to(tree).as_posix(), p.read_bytes()) for p in found]

    gray = files("sequences/*/image_0/*.png") + files("sequences/*/image_1/*.png")
    gray.sort(key=lambda e: e[0])
    color = files("sequences/*/image_2/*.png") + files("sequences/*/image_3/*.png")
    color.sort(key=lambda e: e[0])
    calib = sorted(files("sequences/*/calib.txt") + files("sequences/*/times.txt"))
    return {
        "data_odometry_gray.zip": build_zip(gray, zipfile.ZIP_DEFLATED, zip64=zip64),
        "data_odometry_color.zip": build_zip(color, zipfile.ZIP_STORED, zip64=zip64),
        "data_odometry_calib.zip": build_zip(calib, zipfile.ZIP_DEFLATED),
        "data_odometry_poses.zip": build_zip(files("poses/*.txt"), zipfile.ZIP_DEFLATED),
    }


def member_ranges(data: bytes) -> dict[str, tuple[int, int]]:
    """name -> [start, end) of each member's local header and data, read with `zipfile`."""
    zf = zipfile.ZipFile(io.BytesIO(data))
    out = {}
    for zi in zf.infolist():
        nlen, xlen = struct.unpack_from("<HH", data, zi.header_offset + 26)
        out[zi.filename] = (zi.header_offset, zi.header_offset + 30 + nlen + xlen + zi.compress_size)
    return out


# --------------------------------------------------------------------------------------------
# HTTP server


@dataclass
class Served:
    path: str
    status: int
    start: int
    end: int  # exclusive, as sent
    ranged: bool


@dataclass
class ServerConfig:
    files: dict[str, bytes]
    honour_range: bool = True
    drop_at: dict[str, int] = field(default_factory=dict)  # path -> absolute offset; cut once
    corrupt_at: dict[str, int] = field(default_factory=dict)  # path -> absolute offset of a flipped byte
    status: dict[str, int] = field(default_factory=dict)  # path -> HTTP error to answer
    fail_first: dict[str, int] = field(default_factory=dict)  # path -> number of 503s before answering
    redirect: dict[str, str] = field(default_factory=dict)  # path -> Location
    log: list[Served] = field(default_factory=list)

    def sent(self, path: str) -> int:
        return sum(s.end - s.start for s in self.log if s.path == path)


class _Handler(BaseHTTPRequestHandler):
    server_version = "kitti-test/1.0"

    def log_message(self, *args) -> None:  # quiet
        pass

    def do_GET(self) -> None:
        cfg: ServerConfig = self.server.cfg  # type: ignore[attr-defined]
        path = self.path.lstrip("/")
        if path in cfg.redirect:
            self.send_response(302)
            self.send_header("Location", cfg.redirect[path])
            self.send_header("Content-Length", "0")
            self.end_headers()
            return
        if cfg.fail_first.get(path, 0) > 0:
            cfg.fail_first[path] -= 1
            self.send_error(503)
            return
        if path in cfg.status:
            self.send_error(cfg.status[path])
            return
        if path not in cfg.files:
            self.send_error(404)
            return
        data = cfg.files[path]
        size = len(data)
        start, end, ranged = 0, size, False
        header = self.headers.get("Range")
        if header and cfg.honour_range:
            spec = header.removeprefix("bytes=")
            a, _, b = spec.partition("-")
            if a == "":
                start, end = size - int(b), size
            else:
                start, end = int(a), (int(b) + 1 if b else size)
            end = min(end, size)
            ranged = True
        body = bytearray(data[start:end])
        if path in cfg.corrupt_at and start <= cfg.corrupt_at[path] < end:
            body[cfg.corrupt_at[path] - start] ^= 0xFF
        cut = None
        probe = header == "bytes=0-0"  # the client's first request: never the one to drop
        if path in cfg.drop_at and start < cfg.drop_at[path] < end and not probe:
            cut = cfg.drop_at.pop(path)
        self.send_response(206 if ranged else 200)
        if ranged:
            self.send_header("Content-Range", f"bytes {start}-{end - 1}/{size}")
        self.send_header("Content-Length", str(end - start))
        self.send_header("Accept-Ranges", "bytes" if cfg.honour_range else "none")
        self.end_headers()
        # Logged before the body goes out: the client may be done before this thread runs again.
        cfg.log.append(Served(path, 206 if ranged else 200, start, end if cut is None else cut, ranged))
        with contextlib.suppress(BrokenPipeError, ConnectionResetError):  # the client hung up (a probe)
            if cut is None:
                self.wfile.write(body)
            else:
                self.wfile.write(body[: cut - start])
                self.wfile.flush()
                self.connection.shutdown(socket.SHUT_RDWR)
                self.close_connection = True


@contextlib.contextmanager
def serve(cfg: ServerConfig) -> Iterator[str]:
    """Serve `cfg.files` on 127.0.0.1; yields the base URL."""
    server = ThreadingHTTPServer(("127.0.0.1", 0), _Handler)
    server.cfg = cfg  # type: ignore[attr-defined]
    server.daemon_threads = True
    thread = threading.Thread(target=server.serve_forever, kwargs={"poll_interval": 0.01}, daemon=True)
    thread.start()
    try:
        yield f"http://127.0.0.1:{server.server_address[1]}/"
    finally:
        server.shutdown()
        server.server_close()
        thread.join()
