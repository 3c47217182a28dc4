"""KITTI file I/O: round trips, the 13-number form, and one clear line per bad input."""

import numpy as np
import pytest

from tests.poses import random_poses
from wganvo.data.kitti import (
    read_calib,
    read_pose_file,
    read_poses,
    read_sequence,
    read_times,
    write_calib,
    write_poses,
    write_times,
)
from wganvo.errors import DataError
from wganvo.geometry.se3 import to_kitti_rows


def test_pose_round_trip(tmp_path, rng):
    T = random_poses(rng, 20)
    write_poses(tmp_path / "00.txt", T)
    np.testing.assert_allclose(read_poses(tmp_path / "00.txt"), T, rtol=1e-9, atol=1e-12)
    pf = read_pose_file(tmp_path / "00.txt")
    assert not pf.indexed and list(pf.frames) == list(range(20))


def test_thirteen_number_form_with_missing_frames(tmp_path, rng):
    T = random_poses(rng, 3)
    write_poses(tmp_path / "09.txt", T, frames=[2, 3, 7])
    pf = read_pose_file(tmp_path / "09.txt")
    assert pf.indexed and list(pf.frames) == [2, 3, 7]
    np.testing.assert_allclose(pf.poses, T, rtol=1e-9, atol=1e-12)
    with pytest.raises(DataError, match="read_pose_file"):
        read_poses(tmp_path / "09.txt")


def rows_text(rng, n=3):
    return ["  ".join(f"{v:.6f}" for v in row) for row in to_kitti_rows(random_poses(rng, n))]


@pytest.mark.parametrize(
    "mutate, match",
    [
        (lambda lines: lines.__setitem__(1, " ".join(lines[1].split()[:11])), r":2: expected 12 numbers .*got 11"),
        (
            lambda lines: lines.__setitem__(2, lines[2].replace(lines[2].split()[4], "abc", 1)),
            r":3: number 5 is not a number: 'abc'",
        ),
        (lambda lines: lines.__setitem__(0, lines[0].replace(lines[0].split()[0], "nan", 1)), r":1: number 1 is nan"),
        (lambda lines: lines.__setitem__(1, lines[1].replace(lines[1].split()[3], "inf", 1)), r":2: number 4 is inf"),
        (
            lambda lines: lines.__setitem__(1, "1.5 " + " ".join(lines[1].split()[1:])),
            r":2: rotation is not orthonormal",
        ),
        (lambda lines: lines.__setitem__(2, "7 " + lines[2]), r":3: expected 12 numbers like the lines above"),
        (lambda lines: lines.clear(), r"empty pose file"),
    ],
)
def test_bad_pose_files(tmp_path, rng, mutate, match):
    lines = rows_text(rng)
    mutate(lines)
    path = tmp_path / "05.txt"
    path.write_text("\n".join(lines) + "\n")
    with pytest.raises(DataError, match=match) as info:
        read_pose_file(path)
    assert str(path) in str(info.value) and "\n" not in str(info.value)


def test_rotation_tolerance_accepts_small_rounding(tmp_path, rng):
    T = random_poses(rng, 2)
    T[:, :3, :3] *= 1 + 4e-4  # |R^T R - I| = 8e-4 < 1e-3
    path = tmp_path / "p.txt"
    write_poses(path, T)
    read_poses(path)


def test_calib_by_key(tmp_path):
    P0 = np.hstack([np.eye(3) * 700, np.zeros((3, 1))])
    P1 = P0.copy()
    P1[0, 3] = -700 * 0.54
    write_calib(tmp_path / "calib.txt", {"P0": P0, "P1": P1})
    calib = read_calib(tmp_path / "calib.txt")
    assert list(calib) == ["P0", "P1"] and "P2" not in calib
    np.testing.assert_allclose(calib["P1"], P1)
    assert calib.baseline() == pytest.approx(0.54)
    with pytest.raises(DataError, match=r"calib\.txt: no Tr \(it has P0, P1\)"):
        calib["Tr"]


def test_shared_calib_has_only_p0_p1(shared_kitti):
    calib = read_calib(shared_kitti / "sequences" / "06" / "calib.txt")
    assert set(calib) == {"P0", "P1"}
    assert 0.5 < calib.baseline() < 0.6


@pytest.mark.parametrize(
    "text, match",
    [
        ("P0: 1 2 3\n", r":1: P0 has 3 numbers, expected 12"),
        ("P0 1 2 3 4 5 6 7 8 9 10 11 12\n", r":1: expected 'KEY: 12 numbers'"),
        ("P0: " + "1 " * 11 + "x\n", r":1: number 12 is not a number"),
        ("", r"empty calibration file"),
    ],
)
def test_bad_calib(tmp_path, text, match):
    (tmp_path / "calib.txt").write_text(text)
    with pytest.raises(DataError, match=match):
        read_calib(tmp_path / "calib.txt")


def test_times(tmp_path):
    write_times(tmp_path / "times.txt", [0.0, 0.1, 0.2])
    np.testing.assert_allclose(read_times(tmp_path / "times.txt"), [0.0, 0.1, 0.2])
    (tmp_path / "bad.txt").write_text("0.0\n0.2\n0.1\n")
    with pytest.raises(DataError, match=r"bad\.txt:3: timestamp 0\.1 is earlier"):
        read_times(tmp_path / "bad.txt")


def make_sequence(root, seq, n, cameras=("image_0", "image_1"), poses=None):
    folder = root / "sequences" / seq
    for cam in cameras:
        (folder / cam).mkdir(parents=True)
        for i in range(n):
            (folder / cam / f"{i:06d}.png").write_bytes(b"")
    write_calib(folder / "calib.txt", {"P0": np.zeros((3, 4)), "P1": np.zeros((3, 4))})
    write_times(folder / "times.txt", np.arange(n) * 0.1)
    if poses is not None:
        write_poses(root / "poses" / f"{seq}.txt", poses)


def test_read_sequence(tmp_path, rng):
    make_sequence(tmp_path, "04", 5, poses=random_poses(rng, 5))
    seq = read_sequence(tmp_path, "04", cameras=("image_0", "image_1"))
    assert len(seq) == 5 and [p.name for p in seq.images["image_1"]][-1] == "000004.png"
    assert seq.poses().shape == (5, 4, 4)
    make_sequence(tmp_path, "11", 3)
    assert read_sequence(tmp_path, "11").poses_path is None
    with pytest.raises(DataError, match="no such pose file"):
        read_sequence(tmp_path, "11", require_poses=True)


def test_read_sequence_errors(tmp_path, rng):
    make_sequence(tmp_path, "00", 5, poses=random_poses(rng, 4))
    with pytest.raises(DataError, match=r"poses/00\.txt: 4 poses but 5 frames"):
        read_sequence(tmp_path, "00")
    make_sequence(tmp_path, "01", 3, cameras=("image_1",))
    with pytest.raises(DataError, match=r"01/image_0: camera folder missing"):
        read_sequence(tmp_path, "01", cameras=("image_0", "image_1"))
    (tmp_path / "sequences/01/image_0").mkdir()
    with pytest.raises(DataError, match=r"01/image_0: no NNNNNN.png frames"):
        read_sequence(tmp_path, "01", cameras=("image_0", "image_1"))
    with pytest.raises(DataError, match="no such sequence folder"):
        read_sequence(tmp_path, "07")


def test_partial_sequences(tmp_path, rng):
    """Cameras with fewer frames than image_0, and poses and times running past the frames."""
    T = random_poses(rng, 5)
    make_sequence(tmp_path, "02", 5, poses=T)
    for k in (3, 4):
        (tmp_path / f"sequences/02/image_0/00000{k}.png").unlink()
    for k in (1, 2, 3, 4):
        (tmp_path / f"sequences/02/image_1/00000{k}.png").unlink()
    seq = read_sequence(tmp_path, "02", cameras=("image_0", "image_1", "image_2"))
    assert (len(seq), seq.frames("image_1"), seq.frames("image_2"), seq.stereo_frames) == (3, 1, 0, 1)
    assert (seq.poses_lines, seq.times_lines) == (5, 5)
    np.testing.assert_array_equal(seq.poses(), read_poses(tmp_path / "poses/02.txt")[:3])
    assert seq.times().tolist() == [0.0, 0.1, 0.2]
    assert seq.partial_note() == (
        "sequence 02: 3 frames (image_0); image_1 1, image_2 0 frames; cut to the frames "
        "present: times.txt 5 -> 3 lines, 02.txt 5 -> 3 lines"
    )
    short = read_sequence(tmp_path, "02", cameras=("image_0", "image_1"), max_frames=1)
    assert (len(short), short.stereo_frames) == (1, 1)
    # the counter-example: a full sequence has nothing to say
    make_sequence(tmp_path, "03", 2, poses=random_poses(rng, 2))
    assert read_sequence(tmp_path, "03", cameras=("image_0", "image_1")).partial_note() is None


def test_read_poses_limit_parses_only_the_lines_needed(tmp_path, rng):
    path = tmp_path / "p.txt"
    write_poses(path, random_poses(rng, 3))
    path.write_text(path.read_text() + "not a pose\n")
    assert read_poses(path, limit=3).shape == (3, 4, 4)
    with pytest.raises(DataError, match=r"p.txt:4: expected 12 numbers"):
        read_poses(path)


def test_real_kitti_poses_read(shared_kitti):
    for seq in ("00", "09"):
        T = read_poses(shared_kitti / "poses" / f"{seq}.txt")
        np.testing.assert_allclose(T[0], np.eye(4), atol=1e-9)
