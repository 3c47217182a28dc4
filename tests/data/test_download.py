"""The KITTI range-request download against a local HTTP server: ZIP64 central directories, only
the chosen members' bytes, coalesced requests, resume after a dropped connection, the whole-file
fallback, CRC errors that leave nothing corrupt, 404/403, retries, and unsafe names or URLs."""

from __future__ import annotations

import io
import zipfile
from pathlib import Path

import pytest

from tests.data._kitti_archives import (
    ServerConfig,
    build_archives,
    build_zip,
    make_kitti_tree,
    member_ranges,
    serve,
)
from wganvo.data.download import CALIB, COLOR, GRAY, POSES, fetch_kitti, plan_kitti
from wganvo.data.http_range import RemoteFile
from wganvo.data.zipremote import TAIL, extract_member, read_central_directory, safe_member_path
from wganvo.errors import DownloadError

FRAMES = {"00": 3, "01": 4, "11": 2}


@pytest.fixture(autouse=True)
def _no_proxy(monkeypatch):
    monkeypatch.setenv("no_proxy", "127.0.0.1,localhost")
    monkeypatch.setenv("NO_PROXY", "127.0.0.1,localhost")


@pytest.fixture(scope="module")
def tree(tmp_path_factory) -> Path:
    return make_kitti_tree(tmp_path_factory.mktemp("kitti"), FRAMES)


@pytest.fixture(scope="module")
def archives(tree) -> dict[str, bytes]:
    return build_archives(tree)


def _fetch(url: str, tmp_path: Path, sequences=("01",), cameras=("image_0",), retries=2) -> Path:
    """Plan and fetch; the progress callback must add up to the planned byte count."""
    out = tmp_path / "raw"
    plan = plan_kitti(url, sequences, cameras, tmp_path / "cache", retries=retries, backoff=0.001)
    reported = []
    fetch_kitti(plan, out, reported.append)
    assert sum(reported) == plan.fetch_bytes
    return out


def _assert_same_files(out: Path, tree: Path, sequences, cameras) -> None:
    expected = set()
    for s in sequences:
        for cam in cameras:
            expected |= {p.relative_to(tree) for p in (tree / "sequences" / s / cam).iterdir()}
        expected |= {Path("sequences", s, "calib.txt"), Path("sequences", s, "times.txt")}
        if int(s) <= 10:
            expected.add(Path("poses", f"{s}.txt"))
    got = {p.relative_to(out) for p in out.rglob("*") if p.is_file()}
    assert got == expected
    for rel in expected:
        assert (out / rel).read_bytes() == (tree / rel).read_bytes(), rel


def _member_start(data: bytes, name: str) -> tuple[int, int]:
    return member_ranges(data)[name]


# --------------------------------------------------------------------------------------------
# Central directory and extraction, without HTTP


class _Unseekable(io.RawIOBase):
    def __init__(self):
        self.buf = bytearray()

    def writable(self):
        return True

    def write(self, b):
        self.buf += b
        return len(b)


def _data_descriptor_zip(entries) -> bytes:
    sink = _Unseekable()
    with zipfile.ZipFile(sink, "w", compression=zipfile.ZIP_DEFLATED) as zf:
        for name, payload in entries:
            zf.writestr(name, payload)
    return bytes(sink.buf)


@pytest.mark.parametrize("kind", ["zip64", "plain", "long-comment", "data-descriptor"])
def test_central_directory_and_extraction_match_zipfile(kind, tmp_path):
    entries = [(f"dataset/sequences/00/image_0/{i:06d}.png", bytes(range(256)) * (i + 1)) for i in range(5)]
    entries.append(("dataset/sequences/00/calib.txt", b"P0: 1 2 3\n" * 50))
    if kind == "data-descriptor":
        data = _data_descriptor_zip(entries)
    else:
        data = build_zip(
            entries, zipfile.ZIP_DEFLATED, zip64=kind == "zip64", comment=b"x" * 3000 if kind == "long-comment" else b""
        )
    if kind == "zip64":
        assert data[-22:-18] == b"PK\x05\x06" and data[-12:-4] == b"\xff" * 8  # the ZIP64 path is taken
    reads = []

    def read(a, b):
        reads.append((a, b))
        return data[a:b]

    members = read_central_directory(read, len(data), "test.zip")
    zf = zipfile.ZipFile(io.BytesIO(data))
    assert zf.testzip() is None
    ref = {zi.filename: zi for zi in zf.infolist()}
    assert [m.name for m in members] == [zi.filename for zi in zf.infolist()]
    for m in members:
        zi = ref[m.name]
        assert (m.header_offset, m.compressed_size, m.size, m.crc) == (
            zi.header_offset,
            zi.compress_size,
            zi.file_size,
            zi.CRC,
        )
        extract_member(io.BytesIO(data[m.header_offset : m.span_end]), m, tmp_path / "x", "test.zip")
        assert (tmp_path / "x").read_bytes() == zf.read(m.name)
    if kind == "long-comment":
        assert len(reads) >= 2  # the 1 KiB tail missed the end record; the long tail found it


def test_extraction_refuses_a_corrupt_or_short_member(tmp_path):
    payload = bytes(range(256)) * 40
    for method in (zipfile.ZIP_STORED, zipfile.ZIP_DEFLATED):
        data = build_zip([("a.bin", payload)], method)
        (m,) = read_central_directory(lambda a, b, d=data: d[a:b], len(data))
        span = bytearray(data[m.header_offset : m.span_end])
        span[len(span) // 2] ^= 0x01
        with pytest.raises(DownloadError, match="a.bin: (CRC-32 mismatch|corrupt deflate|inflates|extracted)"):
            extract_member(io.BytesIO(bytes(span)), m, tmp_path / "a.bin")
        with pytest.raises(DownloadError, match="a.bin: .*(ends|incomplete|extracted)"):
            extract_member(io.BytesIO(data[m.header_offset : m.header_offset + 200]), m, tmp_path / "a.bin")
        assert not (tmp_path / "a.bin").exists()
        assert not list(tmp_path.iterdir())  # no temporary left either


@pytest.mark.parametrize("name", ["/etc/passwd", "dataset/../../evil.png", "..", "a/../../b", "C:/x", "a\\..\\b", ""])
def test_unsafe_member_names_are_refused(name):
    with pytest.raises(DownloadError, match="unsafe"):
        safe_member_path(name, "x.zip")


def test_safe_member_names_pass():
    assert str(safe_member_path("dataset/sequences/00/calib.txt")) == "dataset/sequences/00/calib.txt"


# --------------------------------------------------------------------------------------------
# Over HTTP


def test_range_requests_fetch_only_the_chosen_members(tree, archives, tmp_path):
    cfg = ServerConfig(files=dict(archives))
    with serve(cfg) as url:
        out = _fetch(url, tmp_path, sequences=("01",), cameras=("image_0",))
    _assert_same_files(out, tree, ["01"], ["image_0"])
    assert COLOR not in {s.path for s in cfg.log}  # no colour camera asked for: archive untouched
    frame = (out / "sequences/01/image_0/000000.png").stat()
    assert frame.st_nlink == 2 and frame.st_mode & 0o777 == 0o444  # hard link of the read-only cached member

    data = archives[GRAY]
    ranges = member_ranges(data)
    cd_start = zipfile.ZipFile(io.BytesIO(data)).start_dir
    index_start = min(cd_start, len(data) - TAIL)  # end records and central directory
    chosen = {n for n in ranges if n.startswith("dataset/sequences/01/image_0/")}
    member_reads = [s for s in cfg.log if s.path == GRAY and s.start < index_start and s.end > 1]
    for s in member_reads:
        for name, (a, b) in ranges.items():
            if name not in chosen:
                assert not (s.start < b and a < s.end), f"bytes of {name} were requested"
    chosen_bytes = sum(b - a for n, (a, b) in ranges.items() if n in chosen)
    assert sum(s.end - s.start for s in member_reads) >= chosen_bytes
    # adjacent members travel in one coalesced request; spans may include only the gap to the next member
    assert len(member_reads) == 1
    assert cfg.sent(GRAY) < 0.45 * len(data)
    assert all(s.ranged for s in cfg.log)


def test_grey_and_colour_cameras_of_several_sequences(tree, archives, tmp_path):
    cfg = ServerConfig(files=dict(archives))
    cams = ("image_0", "image_1", "image_2", "image_3")
    with serve(cfg) as url:
        out = _fetch(url, tmp_path, sequences=("00", "11"), cameras=cams)
    _assert_same_files(out, tree, ["00", "11"], cams)
    assert not (out / "poses" / "11.txt").exists()  # 11-21 have no ground truth


def test_rerun_reuses_the_cache(tree, archives, tmp_path):
    cfg = ServerConfig(files=dict(archives))
    with serve(cfg) as url:
        _fetch(url, tmp_path)
        cfg.log.clear()
        plan = plan_kitti(url, ["01"], ["image_0"], tmp_path / "cache", retries=0)
        assert plan.fetch_bytes == 0
        fetch_kitti(plan, tmp_path / "raw")
    member_reads = [s for s in cfg.log if s.path == GRAY and s.end - s.start > 1 and s.start < 3000]
    assert member_reads == []
    _assert_same_files(tmp_path / "raw", tree, ["01"], ["image_0"])


def test_dropped_connection_is_resumed_by_a_retry(tree, archives, tmp_path):
    a, b = _member_start(archives[GRAY], "dataset/sequences/01/image_0/000001.png")
    drop = (a + b) // 2
    cfg = ServerConfig(files=dict(archives), drop_at={GRAY: drop})
    with serve(cfg) as url:
        out = _fetch(url, tmp_path, retries=2)
    _assert_same_files(out, tree, ["01"], ["image_0"])
    starts = [s.start for s in cfg.log if s.path == GRAY]
    assert drop in starts  # continued from the byte where the connection dropped, nothing re-sent


def test_interrupted_run_keeps_partial_files_and_the_next_run_resumes(tree, archives, tmp_path):
    a, b = _member_start(archives[GRAY], "dataset/sequences/01/image_0/000002.png")
    drop = (a + b) // 2
    cfg = ServerConfig(files=dict(archives), drop_at={GRAY: drop})
    with serve(cfg) as url:
        with pytest.raises(DownloadError, match=r"data_odometry_gray.zip: connection closed .* \(gave up after 0"):
            _fetch(url, tmp_path, retries=0)
        assert not (tmp_path / "raw").exists()  # nothing half-written
        parts = list((tmp_path / "cache").rglob("*.part"))
        assert [p.name.split(".")[0] for p in parts] == ["000002"]
        assert parts[0].stat().st_size == drop - a
        done = list((tmp_path / "cache" / "data_odometry_gray").rglob("*.png.*"))
        assert sorted(p.name[:6] for p in done if not p.name.endswith(".part")) == ["000000", "000001"]
        cfg.log.clear()
        out = _fetch(url, tmp_path, retries=0)
    _assert_same_files(out, tree, ["01"], ["image_0"])
    member_reads = [s for s in cfg.log if s.path == GRAY and s.start < a + 2 * (b - a) and s.end > 1]
    assert [s.start for s in member_reads] == [drop]  # only the missing bytes came again


def test_server_ignoring_range_gets_the_whole_file(tree, archives, tmp_path):
    cfg = ServerConfig(files=dict(archives), honour_range=False)
    with serve(cfg) as url:
        out = _fetch(url, tmp_path, sequences=("00", "01"), cameras=("image_0", "image_1"))
    _assert_same_files(out, tree, ["00", "01"], ["image_0", "image_1"])
    assert (tmp_path / "cache" / GRAY).read_bytes() == archives[GRAY]
    assert not list((tmp_path / "cache").rglob("*.part"))


def test_whole_file_fallback_resumes_too(tree, archives, tmp_path):
    drop = len(archives[GRAY]) // 2
    cfg = ServerConfig(files=dict(archives), honour_range=False, drop_at={GRAY: drop})
    with serve(cfg) as url:
        with pytest.raises(DownloadError, match="gave up"):
            _fetch(url, tmp_path, retries=0)
        part = tmp_path / "cache" / f"{GRAY}.part"
        assert part.stat().st_size == drop and not (tmp_path / "raw").exists()
        out = _fetch(url, tmp_path, retries=0)
    _assert_same_files(out, tree, ["01"], ["image_0"])
    assert (tmp_path / "cache" / GRAY).read_bytes() == archives[GRAY]


@pytest.mark.parametrize("archive,camera", [(GRAY, "image_0"), (COLOR, "image_2")])  # deflated, stored
def test_corrupted_byte_is_a_crc_error_and_nothing_corrupt_remains(tree, archives, tmp_path, archive, camera):
    name = f"dataset/sequences/01/{camera}/000001.png"
    a, b = _member_start(archives[archive], name)
    cfg = ServerConfig(files=dict(archives), corrupt_at={archive: b - 40})
    old = tmp_path / "raw"
    (old / "keep").mkdir(parents=True)
    with serve(cfg) as url, pytest.raises(DownloadError) as err:
        _fetch(url, tmp_path, cameras=(camera,))
    msg = str(err.value)
    assert name in msg and "\n" not in msg
    if archive == COLOR:
        assert "CRC-32 mismatch" in msg
    assert (old / "keep").is_dir() and not list(old.rglob("*.png"))  # the old output stands untouched
    cached = list((tmp_path / "cache").rglob("000001.png*"))
    assert cached == []  # neither a corrupt member nor its span is kept


@pytest.mark.parametrize("code", [404, 403])
def test_missing_or_forbidden_archive_is_a_clear_error(archives, tmp_path, code):
    cfg = ServerConfig(files=dict(archives), status={GRAY: code})
    with serve(cfg) as url, pytest.raises(DownloadError, match=f"data_odometry_gray.zip: HTTP {code}"):
        _fetch(url, tmp_path)
    assert len([s for s in cfg.log if s.path == GRAY]) == 0  # answered with an error, not retried
    assert not (tmp_path / "raw").exists()


def test_transient_errors_are_retried_with_backoff(tree, archives, tmp_path):
    cfg = ServerConfig(files=dict(archives), fail_first={CALIB: 2})
    with serve(cfg) as url:
        out = _fetch(url, tmp_path, retries=2)
        _assert_same_files(out, tree, ["01"], ["image_0"])
        cfg.fail_first[POSES] = 3
        with pytest.raises(DownloadError, match="HTTP 503 .*gave up after 2 retries"):
            _fetch(url, tmp_path, retries=2)


def test_archive_with_an_unsafe_member_is_refused(tree, archives, tmp_path):
    entries = [("dataset/sequences/01/image_0/000000.png", b"x"), ("dataset/../../evil.png", b"evil")]
    cfg = ServerConfig(files={**archives, GRAY: build_zip(entries, zipfile.ZIP_DEFLATED, zip64=True)})
    with serve(cfg) as url, pytest.raises(DownloadError, match=r"'dataset/\.\./\.\./evil.png' has an unsafe path"):
        _fetch(url, tmp_path)
    assert not list(tmp_path.rglob("evil.png")) and not (tmp_path.parent / "evil.png").exists()


def test_member_missing_from_the_archive_is_named(archives, tmp_path):
    with (
        serve(ServerConfig(files=dict(archives))) as url,
        pytest.raises(DownloadError, match=r"data_odometry_calib.zip: no member dataset/sequences/05/calib.txt"),
    ):
        _fetch(url, tmp_path, sequences=("05",))
    only_left = [(f"dataset/sequences/01/image_0/{i:06d}.png", b"x") for i in range(4)]
    cfg = ServerConfig(files={**archives, GRAY: build_zip(only_left, zipfile.ZIP_STORED)})
    with (
        serve(cfg) as url,
        pytest.raises(
            DownloadError, match=r"data_odometry_gray.zip: no frames dataset/sequences/01/image_1/NNNNNN.png"
        ),
    ):
        _fetch(url, tmp_path, cameras=("image_0", "image_1"))


def test_only_http_urls_and_redirects(archives, tmp_path):
    for bad in ("file:///etc/passwd", "ftp://example.org/x.zip", "http://"):
        with pytest.raises(DownloadError, match="only http"):
            RemoteFile(bad)
    for target, message in (
        ("file:///etc/passwd", "Redirection to url 'file:///etc/passwd' is not allowed"),
        ("ftp://example.org/x.zip", "redirected to 'ftp://example.org/x.zip', which is not http"),
    ):
        cfg = ServerConfig(files=dict(archives), redirect={CALIB: target})
        with serve(cfg) as url, pytest.raises(DownloadError, match=message):
            _fetch(url, tmp_path)
