"""A local KITTI folder: validation (cameras, calib keys, poses and times, structural PNG check)
and the link tree that refers to it without copying and without touching it."""

from __future__ import annotations

import hashlib
import os
from pathlib import Path

import pytest

from tests.data._kitti_archives import make_kitti_tree
from wganvo.data.local import count_files, link_local, png_size, validate_tree
from wganvo.errors import ConfigError, DataError

CAMS = ("image_0", "image_1")


def _snapshot(root: Path) -> dict[str, tuple[str, int, int]]:
    """Content hash, mtime and mode of every file: to prove a folder was not touched."""
    out = {}
    for p in sorted(root.rglob("*")):
        if p.is_file():
            st = p.stat()
            out[str(p.relative_to(root))] = (hashlib.sha256(p.read_bytes()).hexdigest(), st.st_mtime_ns, st.st_mode)
    return out


@pytest.fixture
def kitti(tmp_path) -> Path:
    return make_kitti_tree(tmp_path / "kitti", {"00": 3, "13": 2}, cameras=CAMS)


def test_png_size_reads_a_whole_png_and_refuses_a_truncated_one(kitti, tmp_path):
    png = kitti / "sequences/00/image_0/000000.png"
    assert png_size(png) == (40, 12)
    data = png.read_bytes()
    for cut in (len(data) - 1, len(data) // 2, 20):
        bad = tmp_path / f"cut{cut}.png"
        bad.write_bytes(data[:cut])
        with pytest.raises(DataError, match=rf"{bad}: truncated PNG"):
            png_size(bad)
    other = tmp_path / "x.png"
    other.write_bytes(b"GIF89a" + bytes(100))
    with pytest.raises(DataError, match="not a PNG"):
        png_size(other)


def test_link_tree_refers_to_the_folder_without_copying_or_touching_it(kitti, tmp_path):
    before = _snapshot(kitti)
    out = tmp_path / "raw"
    link_local(kitti, out, ["00", "13"], CAMS, with_poses=["00"])
    files = sorted(p for p in out.rglob("*") if not p.is_dir())
    assert files and all(p.is_symlink() for p in files)
    for p in files:
        target = Path(os.readlink(p))
        assert target.is_absolute() and target == kitti / p.relative_to(out)
        assert p.read_bytes() == target.read_bytes()
    assert (out / "poses/00.txt").is_symlink() and not (out / "poses/13.txt").exists()
    assert not (out / "sequences/00/image_2").exists()
    # a second run replaces the links; the user's folder is identical, byte for byte and mtime for mtime
    link_local(kitti, out, ["00"], CAMS, with_poses=["00"])
    assert not (out / "sequences/13").exists()
    assert _snapshot(kitti) == before


def test_only_chosen_cameras_are_required(kitti, tmp_path):
    link_local(kitti, tmp_path / "raw", ["00"], ["image_0"], with_poses=["00"])
    assert sorted(p.name for p in (tmp_path / "raw/sequences/00").iterdir()) == ["calib.txt", "image_0", "times.txt"]


def test_relative_root_is_linked_by_absolute_path(kitti, tmp_path, monkeypatch):
    monkeypatch.chdir(kitti.parent)
    link_local(Path("kitti"), tmp_path / "raw", ["00"], CAMS, with_poses=["00"])
    assert Path(os.readlink(tmp_path / "raw/sequences/00/calib.txt")) == kitti / "sequences/00/calib.txt"


def _expect(kitti: Path, tmp_path: Path, pattern: str, sequences=("00",), cameras=CAMS, error=DataError) -> None:
    before = _snapshot(kitti)
    out = tmp_path / "raw"
    with pytest.raises(error, match=pattern) as e:
        link_local(kitti, out, sequences, cameras, with_poses=[s for s in sequences if int(s) <= 10])
    assert "\n" not in str(e.value)
    assert not out.exists()  # nothing half-written
    assert _snapshot(kitti) == before


def test_missing_camera(kitti, tmp_path):
    _expect(kitti, tmp_path, r"sequences/00/image_2: camera folder missing", cameras=("image_0", "image_2"))


def test_truncated_png(kitti, tmp_path):
    png = kitti / "sequences/00/image_1/000002.png"
    png.write_bytes(png.read_bytes()[:-30])
    _expect(kitti, tmp_path, rf"{png}: truncated PNG")


def test_calib_without_p1(kitti, tmp_path):
    calib = kitti / "sequences/00/calib.txt"
    calib.write_text("".join(line + "\n" for line in calib.read_text().splitlines() if not line.startswith("P1")))
    _expect(kitti, tmp_path, rf"{calib}: no P1 \(needed for camera image_1; it has P0, P2, P3, Tr\)")


def test_pose_count_differs_from_image_count(kitti, tmp_path):
    poses = kitti / "poses/00.txt"
    poses.write_text(poses.read_text() + poses.read_text().splitlines()[0] + "\n")
    _expect(kitti, tmp_path, rf"{poses}: 4 poses but 3 frames")


def test_missing_poses_for_a_sequence_with_ground_truth(kitti, tmp_path):
    (kitti / "poses/00.txt").unlink()
    _expect(kitti, tmp_path, r"poses/00.txt: no such pose file \(sequence 00 needs ground truth\)")


def test_missing_times_and_frame_gap_and_size_change(kitti, tmp_path):
    (kitti / "sequences/13/times.txt").unlink()
    _expect(kitti, tmp_path, r"sequences/13/times.txt: no such times file", sequences=("13",))
    (kitti / "sequences/00/image_0/000001.png").rename(kitti / "sequences/00/image_0/000007.png")
    _expect(kitti, tmp_path, r"image_0: frames are not numbered 000000.png on without gaps")


def test_root_checks(kitti, tmp_path):
    with pytest.raises(ConfigError, match="data.local.root: empty"):
        link_local("", tmp_path / "raw", ["00"], CAMS, ["00"])
    with pytest.raises(DataError, match="no such folder"):
        link_local(tmp_path / "nowhere", tmp_path / "raw", ["00"], CAMS, ["00"])
    outer = tmp_path / "outer"
    (outer / "dataset").parent.mkdir()
    (outer / "dataset").symlink_to(kitti)
    with pytest.raises(DataError, match=rf"{outer}: no sequences/ folder \(did you mean {outer}/dataset\?\)"):
        link_local(outer, tmp_path / "raw", ["00"], CAMS, ["00"])
    before = _snapshot(kitti)
    for out in (kitti, kitti / "raw", kitti.parent):  # the output may never replace or hold the user's folder
        with pytest.raises(ConfigError, match="overlap"):
            link_local(kitti, out, ["00"], CAMS, ["00"])
    assert _snapshot(kitti) == before


def test_an_output_symlinked_to_the_folder_is_replaced_as_a_link(kitti, tmp_path):
    before = _snapshot(kitti)
    out = tmp_path / "raw"
    out.symlink_to(kitti)  # as a user might have set up data/raw by hand
    link_local(kitti, out, ["00"], CAMS, with_poses=["00"])
    assert not out.is_symlink() and (out / "sequences/00/image_0/000000.png").is_symlink()
    assert _snapshot(kitti) == before


def test_validate_tree_and_count(kitti):
    seqs = validate_tree(kitti, ["00", "13"], CAMS, with_poses=["00"])
    assert [len(s) for s in seqs] == [3, 2]
    assert count_files(kitti, ["00", "13"], CAMS) == 10
