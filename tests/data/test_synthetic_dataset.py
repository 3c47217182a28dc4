"""The synthetic dataset on disk: KITTI's layout and formats, deterministic, the poses it was rendered from."""

from __future__ import annotations

import dataclasses
import hashlib
import re
from pathlib import Path

import cv2
import numpy as np
import pytest

from wganvo.config import SyntheticConfig
from wganvo.data import kitti
from wganvo.data.synthetic import make_sequence, render_dataset, render_frame, render_sequence, rig
from wganvo.data.synthetic.dataset import plan_chunks
from wganvo.errors import ConfigError

SEQUENCES = ["00", "01"]
CFG = SyntheticConfig(frames=3, workers=2)


def _digests(root: Path) -> dict[str, str]:
    return {
        str(p.relative_to(root)): hashlib.sha256(p.read_bytes()).hexdigest()
        for p in sorted(root.rglob("*"))
        if p.is_file()
    }


@pytest.fixture(scope="module")
def dataset(tmp_path_factory) -> tuple[Path, list[int]]:
    """The two sequences rendered by two worker processes; the progress calls it made."""
    root = tmp_path_factory.mktemp("synthetic")
    calls: list[int] = []
    render_dataset(root, SEQUENCES, ["image_0", "image_1"], CFG, calls.append)
    return root, calls


def test_kitti_layout_and_formats(dataset):
    root, calls = dataset
    assert calls == [1] * (len(SEQUENCES) * CFG.frames)  # one call a stereo frame
    for sid in SEQUENCES:
        seq = kitti.read_sequence(root, sid, cameras=("image_0", "image_1"), require_poses=True)
        assert len(seq) == CFG.frames
        for cam in ("image_0", "image_1"):
            assert [p.name for p in seq.images[cam]] == [f"{i:06d}.png" for i in range(CFG.frames)]
            image = cv2.imread(str(seq.images[cam][1]), cv2.IMREAD_UNCHANGED)
            assert image.dtype == np.uint8 and image.shape == (376, 1241)  # grey, KITTI 00-02's size
            assert image.std() > 20
        calib = seq.calib()
        assert list(calib) == ["P0", "P1", "P2", "P3", "Tr"]
        np.testing.assert_allclose(calib.intrinsics("P0"), [[718.856, 0, 607.1928], [0, 718.856, 185.2157], [0, 0, 1]])
        np.testing.assert_allclose(calib.intrinsics("P1"), calib.intrinsics("P0"))
        assert calib["P1"][0, 3] == pytest.approx(-718.856 * 0.537)
        assert calib.baseline() == pytest.approx(0.537)
        np.testing.assert_allclose(kitti.read_times(seq.times_path), [0.0, 0.1, 0.2])
        poses = seq.poses()
        assert np.array_equal(poses[0], np.eye(4))


def test_pose_file_holds_exactly_the_rendered_poses(dataset):
    root, _ = dataset
    seq = make_sequence("01", CFG)
    poses = kitti.read_poses(kitti.poses_path(root, "01"))
    assert np.array_equal(poses, seq.trajectory.poses)  # bit for bit: rendered from the file's numbers
    # And the image on disk is the rendering from the pose read back from the file.
    image = cv2.imread(str(kitti.sequence_dir(root, "01") / "image_1" / "000002.png"), cv2.IMREAD_UNCHANGED)
    seq_from_file = dataclasses.replace(seq, trajectory=dataclasses.replace(seq.trajectory, poses=poses))
    assert np.array_equal(image, render_frame(seq_from_file, 2, ["image_1"], CFG)["image_1"])


def test_same_seed_same_bytes_in_one_process_or_several(dataset, tmp_path):
    root, _ = dataset
    again = tmp_path / "again"
    again.mkdir()
    render_dataset(again, SEQUENCES, ["image_0", "image_1"], SyntheticConfig(frames=3, workers=1))
    assert _digests(again) == _digests(root)
    other = tmp_path / "other"
    other.mkdir()
    render_sequence(other, "00", ["image_0"], SyntheticConfig(frames=3, workers=1, seed=1))
    theirs = _digests(other)
    assert not (other / "sequences" / "00" / "image_1").exists()  # only the cameras asked for
    for name in ("sequences/00/image_0/000001.png", "poses/00.txt"):
        assert theirs[name] != _digests(root)[name]  # another seed, another world


@pytest.mark.parametrize(
    ("sequences", "cameras", "cfg", "message"),
    [
        (["00"], ["image_2"], CFG, "data.cameras: the synthetic source renders image_0 and image_1 only"),
        (["8"], ["image_0"], CFG, "data.sequences[0]: expected a two-digit sequence id"),
        (["00", "00"], ["image_0"], CFG, "data.sequences: '00' is listed twice"),
        (["00"], ["image_0"], SyntheticConfig(frames=0), "data.synthetic.frames: 0 is out of range (allowed: >= 1)"),
        (["00"], ["image_0"], SyntheticConfig(noise=-1.0), "data.synthetic.noise"),
        (["00"], ["image_0"], SyntheticConfig(vignetting=1.5), "data.synthetic.vignetting: 1.5 is out of range"),
        (["00"], ["image_0"], SyntheticConfig(png_compression=10), "data.synthetic.png_compression"),
    ],
)
def test_bad_input_is_one_clear_error_and_writes_nothing(sequences, cameras, cfg, message, tmp_path):
    with pytest.raises(ConfigError, match=re.escape(message)):
        render_dataset(tmp_path, sequences, cameras, cfg)
    assert list(tmp_path.iterdir()) == []


def test_the_rig_is_kitti_00_02():
    P = rig.calibration()
    assert P["P2"][0, 3] == pytest.approx(45.38225) and P["P3"][0, 3] == pytest.approx(-337.2877)
    R = P["Tr"][:, :3]
    np.testing.assert_allclose(R @ R.T, np.eye(3), atol=1e-6)  # velodyne -> camera: a rotation
    np.testing.assert_allclose(R @ [1, 0, 0], [0, 0, 1], atol=0.02)  # velodyne forward = camera z


@pytest.mark.parametrize(("n", "frames", "workers"), [(11, 150, 2), (2, 3, 2), (1, 7, 4), (5, 10, 1)])
def test_work_is_whole_sequences_then_chunks_covering_every_frame_once(n, frames, workers):
    sequences = [f"{i:02d}" for i in range(n)]
    chunks = plan_chunks(sequences, frames, workers)
    covered = sorted((s, i) for s, a, b in chunks for i in range(a, b))
    assert covered == [(s, i) for s in sequences for i in range(frames)]
    whole = [s for s, a, b in chunks if (a, b) == (0, frames)]
    expected = sequences if workers == 1 else sequences[: max(n - workers, 0)]
    assert whole[: len(expected)] == expected  # the first ones go whole, each to one process
