"""`wganvo preprocess`, `mirror`, `features`, `triangulate`: a smoke run, and one-line errors for bad input."""

import subprocess
import sys

import numpy as np
import pytest
from typer.testing import CliRunner

from stages.cli import app
from tests.data.kitti_fixture import calib, write_sequence
from wganvo.data.frames import open_frames
from wganvo.data.kitti import poses_path, write_calib
from wganvo.data.points import open_points

PARAMS = """\
folds: ['00']
data:
  sequences: ['00']
preprocess:
  crop: [500, 375]
  size: [128, 96]
  workers: 2
features:
  features: 1000
  workers: 2
triangulate:
  max_points: 64
  workers: 2
mirror:
  paper_translation: false
"""


@pytest.fixture
def project(tmp_path):
    write_sequence(tmp_path / "raw", "00", n=3)
    (tmp_path / "params.yaml").write_text(PARAMS)
    return tmp_path


def run(root, *args):
    result = CliRunner().invoke(app, [*args, "--params", str(root / "params.yaml")])
    return result


def preprocess(root, seq="00"):
    return run(
        root, "preprocess", "--raw", str(root / "raw"), "--sequence", seq, "--out", str(root / f"frames/{seq}.arrow")
    )


def features(root, seq="00"):
    return run(root, "features", "--raw", str(root / "raw"), "--sequence", seq, "--out", str(root / f"features/{seq}"))


def triangulate(root, seq="00"):
    """The features stage, then triangulate (where features succeeded)."""
    result = features(root, seq)
    if result.exit_code != 0:
        return result
    return run(
        root,
        "triangulate",
        "--raw",
        str(root / "raw"),
        "--sequence",
        seq,
        "--frames",
        str(root / f"frames/{seq}.arrow"),
        "--features",
        str(root / f"features/{seq}"),
        "--out",
        str(root / f"points/{seq}.arrow"),
        "--out-mirrored",
        str(root / f"points/{seq}m.arrow"),
    )


def assert_one_line_error(result, *fragments):
    assert result.exit_code == 2, result.output
    errors = [line for line in result.stderr.splitlines() if line.startswith("error:")]
    assert len(errors) == 1, result.stderr
    assert "Traceback" not in result.stderr
    for fragment in fragments:
        assert fragment in errors[0], errors[0]


def assert_nothing_written(folder):
    assert not folder.exists() or list(folder.iterdir()) == []


def test_the_features_stage_writes_one_table_per_camera(project):
    from wganvo.data.keypoints import open_features

    for k in (1, 2):  # the right camera holds frame 0 only
        (project / f"raw/sequences/00/image_1/{k:06d}.png").unlink()
    result = features(project)
    assert result.exit_code == 0, result.output
    assert "image_0 3 frames, image_1 1 frames" in result.output
    left = open_features(project / "features/00/image_0.arrow", "00", "image_0")
    right = open_features(project / "features/00/image_1.arrow", "00", "image_1")
    assert len(left) == 3 and len(right) == 1 and left.image_size == (1241, 376)
    assert left.metadata["features"] == 1000 and left.metadata["precise_upscale"] is True
    assert 100 < np.diff(left.offsets).min() and np.diff(left.offsets).max() <= 1000 + 50  # orientation twins
    assert left.descriptors.dtype == np.uint8 and (left.seconds > 0).all()


def test_the_features_stage_detects_in_windows_unless_the_sequence_is_a_fold(project):
    """With --frames (as dvc.yaml runs it): a fold gets whole frames, the very features the baselines
    would detect themselves; any other sequence triangulation's windows of the crop box."""
    from wganvo.data.features import DetectOptions
    from wganvo.data.keypoints import open_features
    from wganvo.data.kitti import read_sequence
    from wganvo.evaluation.baselines.sequence import detect_features

    assert preprocess(project).exit_code == 0
    cmd = ["features", "--raw", str(project / "raw"), "--sequence", "00", "--frames", str(project / "frames/00.arrow")]
    result = run(project, *cmd, "--out", str(project / "features/fold"))  # 00 is PARAMS' fold
    assert result.exit_code == 0, result.output
    assert "(whole frames)" in " ".join(result.output.split())  # rich wraps the line
    own = detect_features(read_sequence(project / "raw", "00", ("image_0", "image_1")), DetectOptions(1000))
    for camera, found in (("image_0", own.left), ("image_1", own.right)):
        table = open_features(project / f"features/fold/{camera}.arrow", "00", camera)
        assert table.window is None and len(table) == len(found) == 3
        for k, f in enumerate(found):
            got = table.features(k)
            np.testing.assert_array_equal(got.points, f.points)
            np.testing.assert_array_equal(got.descriptors, f.descriptors)
    other = PARAMS.replace("folds: ['00']", "folds: ['03']").replace("sequences: ['00']", "sequences: ['00', '03']")
    (project / "params.yaml").write_text(other)
    result = run(project, *cmd, "--out", str(project / "features/00"))
    assert result.exit_code == 0, result.output
    assert "image_0 x 352..886, image_1 x 208..886" in " ".join(
        result.output.split()
    )  # min_depth 3 m: 128.7 px of disparity
    left = open_features(project / "features/00/image_0.arrow", "00", "image_0")
    right = open_features(project / "features/00/image_1.arrow", "00", "image_1")
    assert left.window == ((352, 886), (0, 376)) and right.window == ((208, 886), (0, 376))
    result = run(project, *cmd, "--whole", "--out", str(project / "features/whole"))
    assert result.exit_code == 0 and "(whole frames)" in " ".join(result.output.split())
    result = run(  # triangulate reads the windows
        project,
        "triangulate",
        "--raw",
        str(project / "raw"),
        "--sequence",
        "00",
        "--frames",
        str(project / "frames/00.arrow"),
        "--features",
        str(project / "features/00"),
        "--out",
        str(project / "points/00.arrow"),
        "--out-mirrored",
        str(project / "points/00m.arrow"),
    )
    assert result.exit_code == 0, result.output
    assert (open_points(project / "points/00.arrow").counts == 64).all()


def test_the_features_stage_names_a_bad_png_and_writes_nothing(project):
    (project / "raw/sequences/00/image_1/000002.png").write_bytes(b"\x89PNG\r\n\x1a\n broken")
    assert_one_line_error(features(project), "image_1/000002.png: truncated PNG")
    assert_nothing_written(project / "features/00")


def test_the_four_stages_write_their_tables(project):
    assert preprocess(project).exit_code == 0
    result = run(
        project, "mirror", "--frames", str(project / "frames/00.arrow"), "--out", str(project / "frames/00m.arrow")
    )
    assert result.exit_code == 0, result.output
    result = triangulate(project)
    assert result.exit_code == 0, result.output
    frames, mirrored = open_frames(project / "frames/00.arrow"), open_frames(project / "frames/00m.arrow")
    assert len(frames) == len(mirrored) == 3 and mirrored.mirrored
    points, points_m = open_points(project / "points/00.arrow"), open_points(project / "points/00m.arrow")
    counts = points.counts
    assert (counts > 20).all() and (counts <= 64).all()
    np.testing.assert_array_equal(points_m.values, points.values * np.float32([-1, 1, 1]))
    # The fixture's stereo pairs are a plane at 10 m.
    assert np.abs(np.median(points.values[:, 2]) - 10.0) < 0.05


def test_bad_png_through_the_real_command_line(project):
    """The real command line: exit status and stderr as a user sees them."""
    (project / "raw/sequences/00/image_0/000001.png").write_bytes(b"\x89PNG\r\n\x1a\n broken")
    out = subprocess.run(
        [
            sys.executable,
            "-m",
            "stages.cli",
            "preprocess",
            "--raw",
            str(project / "raw"),
            "--sequence",
            "00",
            "--out",
            str(project / "frames/00.arrow"),
            "--params",
            str(project / "params.yaml"),
        ],
        capture_output=True,
        text=True,
    )
    assert out.returncode == 2
    assert out.stderr.strip().splitlines()[-1].startswith("error: ")
    assert "000001.png: truncated PNG" in out.stderr
    assert_nothing_written(project / "frames")


def test_corrupt_png_is_named(project):
    png = project / "raw/sequences/00/image_0/000002.png"
    png.write_bytes(png.read_bytes()[:5000])
    assert_one_line_error(preprocess(project), "000002.png", "truncated PNG")
    assert_nothing_written(project / "frames")


def test_missing_png_is_named(project):
    (project / "raw/sequences/00/image_0/000001.png").unlink()
    assert_one_line_error(preprocess(project), "image_0/000001.png: no such frame, but 000002.png exists")
    assert_nothing_written(project / "frames")


def test_frames_of_different_sizes(project):
    import cv2

    cv2.imwrite(str(project / "raw/sequences/00/image_0/000001.png"), np.zeros((375, 1242), np.uint8))
    assert_one_line_error(preprocess(project), "000001.png", "1242x375", "1241x376")
    assert_nothing_written(project / "frames")


def test_crop_larger_than_the_image(project):
    (project / "params.yaml").write_text(PARAMS.replace("crop: [500, 375]", "crop: [500, 400]"))
    assert_one_line_error(preprocess(project), "000000.png", "crop 500x400", "larger than the 1241x376 image")
    assert_nothing_written(project / "frames")


def test_fewer_poses_than_frames(project):
    pose_file = poses_path(project / "raw", "00")
    pose_file.write_text("".join(pose_file.read_text().splitlines(keepends=True)[:2]))
    assert_one_line_error(preprocess(project), "00.txt", "2 poses but 3 frames")
    assert_nothing_written(project / "frames")


def test_calib_without_p1_when_triangulating(project):
    assert preprocess(project).exit_code == 0
    write_calib(project / "raw/sequences/00/calib.txt", calib((1241, 376), with_p1=False))
    assert_one_line_error(triangulate(project), "calib.txt", "no P1")
    assert_nothing_written(project / "points")


def test_frames_without_a_right_image_have_no_points(project):
    """A partial folder: the right camera holds frame 0 only (as 00 of ../shared/kitti holds 0-99 of 300)."""
    for k in (1, 2):
        (project / f"raw/sequences/00/image_1/{k:06d}.png").unlink()
    assert preprocess(project).exit_code == 0
    result = triangulate(project)
    assert result.exit_code == 0, result.output
    for name in ("00", "00m"):
        table = open_points(project / f"points/{name}.arrow")
        assert table.frames.tolist() == [0, 1, 2] and table.counts.tolist() == [64, 0, 0]
    import shutil

    shutil.rmtree(project / "raw/sequences/00/image_1")  # a mono folder: no points at all, and no P1 needed
    write_calib(project / "raw/sequences/00/calib.txt", calib((1241, 376), with_p1=False))
    assert triangulate(project).exit_code == 0
    assert open_points(project / "points/00.arrow").counts.tolist() == [0, 0, 0]


def test_p1_not_rectified_when_triangulating(project):
    assert preprocess(project).exit_code == 0
    c = calib((1241, 376))
    c["P1"][2, 3] = 0.5  # a depth offset: not a rectified partner
    write_calib(project / "raw/sequences/00/calib.txt", c)
    assert_one_line_error(triangulate(project), "calib.txt:2: P1 is not a rectified stereo partner of P0")
    assert_nothing_written(project / "points")


def test_a_failed_run_keeps_the_previous_table(project):
    assert preprocess(project).exit_code == 0
    before = (project / "frames/00.arrow").read_bytes()
    png = project / "raw/sequences/00/image_0/000002.png"
    png.write_bytes(png.read_bytes()[:-30])
    assert_one_line_error(preprocess(project), "000002.png")
    assert (project / "frames/00.arrow").read_bytes() == before
    assert [p.name for p in (project / "frames").iterdir()] == ["00.arrow"]


def test_a_sequence_without_ground_truth(project):
    write_sequence(project / "raw", "11", n=2, poses=False)
    assert preprocess(project, "11").exit_code == 0
    result = run(
        project, "mirror", "--frames", str(project / "frames/11.arrow"), "--out", str(project / "frames/11m.arrow")
    )
    assert result.exit_code == 0 and "no poses" in result.stderr
    assert open_frames(project / "frames/11m.arrow").poses is None


def test_out_of_range_params_name_their_key(project):
    (project / "params.yaml").write_text(PARAMS.replace("max_points: 64", "max_points: 64\n  min_depth: 0.0"))
    # The whole file is validated by every stage: preprocess refuses it too, before writing anything.
    assert_one_line_error(preprocess(project), "triangulate.min_depth: 0.0 is out of range (allowed: > 0)")
    assert not (project / "frames").exists()
    assert_one_line_error(triangulate(project), "triangulate.min_depth", "allowed: > 0")
    (project / "params.yaml").write_text(PARAMS.replace("size: [128, 96]", "size: [0, 96]"))
    assert_one_line_error(preprocess(project), "preprocess.size")
