"""A local KITTI folder: validation (cameras, calib keys, poses and times, structural PNG check)
and the link tree that refers to it without copying and without touching it."""

from __future__ import annotations

import hashlib
import os
from pathlib import Path

import numpy as np
import pytest

from tests.data._kitti_archives import make_kitti_tree, tiny_png
from wganvo.data.kitti import read_poses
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


def test_missing_left_camera(kitti, tmp_path):
    import shutil

    shutil.rmtree(kitti / "sequences/00/image_0")
    _expect(kitti, tmp_path, r"sequences/00/image_0: camera folder missing")


def test_an_absent_or_shorter_camera_has_fewer_frames(kitti, tmp_path):
    (kitti / "sequences/00/image_1/000002.png").unlink()  # the right camera holds frames 0-1 of 0-2
    out = tmp_path / "raw"
    notes = link_local(kitti, out, ["00"], ("image_0", "image_1", "image_2"), with_poses=["00"])
    assert notes == ["sequence 00: 3 frames (image_0); image_1 2, image_2 0 frames"]
    assert sorted(p.name for p in (out / "sequences/00/image_1").iterdir()) == ["000000.png", "000001.png"]
    assert (out / "sequences/00/image_2").is_dir() and not any((out / "sequences/00/image_2").iterdir())
    assert (out / "poses/00.txt").is_symlink()  # nothing to cut: still a link
    seq = validate_tree(out, ["00"], ("image_0", "image_1", "image_2"), ["00"])[0]
    assert (len(seq), seq.frames("image_1"), seq.frames("image_2"), seq.stereo_frames) == (3, 2, 0, 2)


def test_a_camera_longer_than_the_left_one_is_cut(kitti, tmp_path):
    (kitti / "sequences/00/image_0/000002.png").unlink()
    notes = link_local(kitti, tmp_path / "raw", ["00"], CAMS, with_poses=["00"])
    assert notes == [
        "sequence 00: 2 frames (image_0); image_1 3 -> 2 frames; cut to the frames present: "
        "times.txt 3 -> 2 lines, 00.txt 3 -> 2 lines"
    ]
    assert sorted(p.name for p in (tmp_path / "raw/sequences/00/image_1").iterdir()) == ["000000.png", "000001.png"]


def test_a_partial_folder_gets_poses_and_times_cut_to_its_frames(kitti, tmp_path):
    """A prefix of a sequence (a partial download): times and poses run on past the frames."""
    poses, times = kitti / "poses/00.txt", kitti / "sequences/00/times.txt"
    for k in (2, 1):
        (kitti / f"sequences/00/image_0/00000{k}.png").unlink()
    (kitti / "sequences/00/image_1/000002.png").unlink()
    before = _snapshot(kitti)
    out = tmp_path / "raw"
    notes = link_local(kitti, out, ["00", "13"], CAMS, with_poses=["00"])
    assert notes == [
        "sequence 00: 1 frames (image_0); image_1 2 -> 1 frames; cut to the frames present: "
        "times.txt 3 -> 1 lines, 00.txt 3 -> 1 lines"
    ]
    for cut, full in ((out / "poses/00.txt", poses), (out / "sequences/00/times.txt", times)):
        assert not cut.is_symlink() and cut.read_bytes() == full.read_bytes().splitlines(True)[0]
    assert _snapshot(kitti) == before  # the cut files are copies: the user's files are untouched
    np.testing.assert_array_equal(validate_tree(out, ["00"], CAMS, ["00"])[0].poses(), read_poses(poses)[:1])


def test_max_frames_keeps_the_first_frames_and_ignores_what_follows(kitti, tmp_path):
    (kitti / "sequences/00/image_1/000002.png").unlink()  # beyond max_frames: not a gap, not a short camera
    out = tmp_path / "raw"
    notes = link_local(kitti, out, ["00", "13"], CAMS, with_poses=["00"], max_frames=2)
    assert notes == [
        "sequence 00: 2 frames (image_0); cut to the frames present: times.txt 3 -> 2 lines, 00.txt 3 -> 2 lines"
    ]
    for cam in CAMS:
        assert sorted(p.name for p in (out / "sequences/00" / cam).iterdir()) == ["000000.png", "000001.png"]
    assert len((out / "poses/00.txt").read_text().splitlines()) == 2
    assert (out / "sequences/13/times.txt").is_symlink()  # 13 has only 2 frames: nothing cut
    assert count_files(kitti, ["00", "13"], CAMS, max_frames=2) == 8 and count_files(kitti, ["00"], CAMS) == 5


def test_truncated_png(kitti, tmp_path):
    png = kitti / "sequences/00/image_1/000002.png"
    png.write_bytes(png.read_bytes()[:-30])
    _expect(kitti, tmp_path, rf"{png}: truncated PNG")


def test_calib_without_p1(kitti, tmp_path):
    calib = kitti / "sequences/00/calib.txt"
    calib.write_text("".join(line + "\n" for line in calib.read_text().splitlines() if not line.startswith("P1")))
    _expect(kitti, tmp_path, rf"{calib}: no P1 \(needed for camera image_1; it has P0, P2, P3, Tr\)")


def test_a_pose_file_shorter_than_the_frames(kitti, tmp_path):
    poses = kitti / "poses/00.txt"
    poses.write_text("".join(poses.read_text().splitlines(True)[:2]))
    _expect(kitti, tmp_path, rf"{poses}: 2 poses but 3 frames in .*image_0 \(frame 000002.png has no pose")


def test_times_shorter_than_the_frames(kitti, tmp_path):
    times = kitti / "sequences/00/times.txt"
    times.write_text("".join(times.read_text().splitlines(True)[:1]))
    _expect(kitti, tmp_path, rf"{times}: 1 timestamps but 3 frames .*\(frame 000001.png has no timestamp\)")


def test_p1_not_a_rectified_partner_of_p0(kitti, tmp_path):
    calib = kitti / "sequences/00/calib.txt"
    lines = calib.read_text().splitlines()
    P1 = [float(v) for v in lines[1].split()[1:]]
    P1[7] = 3.0  # a vertical offset: the right camera is not on the left camera's rows
    calib.write_text("\n".join([lines[0], "P1: " + " ".join(map(str, P1)), *lines[2:]]) + "\n")
    _expect(kitti, tmp_path, rf"{calib}:2: P1 is not a rectified stereo partner of P0: P\[1:, 3\] differ")
    # without the right camera, P1 does not matter
    link_local(kitti, tmp_path / "mono", ["00"], ["image_0"], with_poses=["00"])


def test_missing_poses_for_a_sequence_with_ground_truth(kitti, tmp_path):
    (kitti / "poses/00.txt").unlink()
    _expect(kitti, tmp_path, r"poses/00.txt: no such pose file \(sequence 00 needs ground truth\)")


def test_missing_times_and_frame_gap_and_size_change(kitti, tmp_path):
    (kitti / "sequences/13/times.txt").unlink()
    _expect(kitti, tmp_path, r"sequences/13/times.txt: no such times file", sequences=("13",))
    (kitti / "sequences/00/image_0/000001.png").rename(kitti / "sequences/00/image_0/000007.png")
    _expect(kitti, tmp_path, r"sequences/00/image_0/000001.png: no such frame, but 000002.png exists")
    (kitti / "sequences/00/image_0/000007.png").rename(kitti / "sequences/00/image_0/000001.png")
    png = kitti / "sequences/00/image_1/000001.png"
    png.write_bytes(tiny_png(np.random.default_rng(0), w=41))
    _expect(kitti, tmp_path, rf"{png}: 41x12 but 000000.png is 40x12 \(one size per camera\)")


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
