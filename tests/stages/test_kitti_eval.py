"""`wganvo kitti-eval`: the JSON shape, plots, and one-line errors with exit code 2."""

import json
import re
import subprocess
import sys

import pytest
from typer.testing import CliRunner

from stages.cli import app
from tests.evaluation.test_kitti_metric import drive
from wganvo.data.kitti import write_poses


@pytest.fixture
def dirs(tmp_path):
    gt, est = tmp_path / "gt", tmp_path / "est"
    for seq, n in (("03", 400), ("05", 300)):
        write_poses(gt / f"{seq}.txt", drive(n, step=1.0, turn=0.002))
        noisy = drive(n, step=1.05, turn=0.0025)
        write_poses(est / f"{seq}.txt", noisy)
    return gt, est


def test_json_shape_and_plots(dirs, tmp_path):
    gt, est = dirs
    out = tmp_path / "scores.json"
    plots = tmp_path / "plots"
    result = CliRunner().invoke(
        app,
        [
            "kitti-eval",
            "--gt",
            str(gt),
            "--est",
            str(est),
            "--align",
            "sim3",
            "--json",
            str(out),
            "--plots",
            str(plots),
        ],
    )
    assert result.exit_code == 0, result.output
    doc = json.loads(out.read_text())
    assert list(doc) == ["align", "sequences", "pooled"]
    assert doc["align"] == "sim3"
    assert list(doc["sequences"]) == ["03", "05"]
    for entry in doc["sequences"].values():
        assert list(entry) == ["t_rel", "r_rel", "ate", "rpe_t", "rpe_r", "segments"]
        assert isinstance(entry["segments"], int) and isinstance(entry["t_rel"], float)
    assert list(doc["pooled"]) == ["t_rel", "r_rel", "segments"]
    assert doc["pooled"]["segments"] == sum(e["segments"] for e in doc["sequences"].values())
    assert sorted(p.name for p in plots.iterdir()) == [
        "03_errors.png",
        "03_trajectory.png",
        "05_errors.png",
        "05_trajectory.png",
    ]
    assert "pooled" in result.output


def test_seq_option_selects(dirs, tmp_path):
    gt, est = dirs
    out = tmp_path / "s.json"
    result = CliRunner().invoke(
        app, ["kitti-eval", "--gt", str(gt), "--est", str(est), "--seq", "05", "--json", str(out)]
    )
    assert result.exit_code == 0, result.output
    assert list(json.loads(out.read_text())["sequences"]) == ["05"]


def test_reproduces_published_figures(shared_kitti, tmp_path):
    out = tmp_path / "a.json"
    result = CliRunner().invoke(
        app,
        [
            "kitti-eval",
            "--gt",
            str(shared_kitti / "poses"),
            "--est",
            str(shared_kitti / "trajectories" / "a"),
            "--align",
            "sim3",
            "--json",
            str(out),
        ],
    )
    assert result.exit_code == 0, result.output
    seqs = json.loads(out.read_text())["sequences"]
    assert f"{seqs['09']['t_rel']:.10g}" == "2.884112511"
    assert f"{seqs['09']['r_rel']:.9f}" == "0.249056187"
    assert f"{seqs['10']['t_rel']:.10g}" == "3.297839537"
    assert f"{seqs['10']['r_rel']:.9f}" == "0.304589952"
    assert round(seqs["09"]["ate"], 4) == 8.3866 and round(seqs["10"]["ate"], 4) == 6.6302


def run_cli(*args):
    return subprocess.run([sys.executable, "-m", "stages.cli", *args], capture_output=True, text=True)


@pytest.mark.parametrize(
    "corrupt, match",
    [
        (lambda p: p.write_text("1 0 0 0 0 1 0 0 0 0 1\n"), r"05\.txt:1: expected 12 numbers"),
        (lambda p: p.write_text(p.read_text().replace("e", "x", 1)), r"05\.txt:1: number \d+ is not a number"),
        (lambda p: p.unlink(), r"05\.txt: no such trajectory"),
        (lambda p: p.write_text(""), r"05\.txt: empty pose file"),
    ],
)
def test_bad_input_one_line_exit_2(dirs, tmp_path, corrupt, match):
    gt, est = dirs
    corrupt(est / "05.txt")
    out = tmp_path / "never.json"
    proc = run_cli("kitti-eval", "--gt", str(gt), "--est", str(est), "--seq", "03", "--seq", "05", "--json", str(out))
    assert proc.returncode == 2
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1 and "Traceback" not in proc.stderr, proc.stderr
    assert re.search(match, lines[0]), lines[0]
    assert not out.exists()


def test_missing_ground_truth_folder(dirs, tmp_path):
    _, est = dirs
    proc = run_cli("kitti-eval", "--gt", str(tmp_path / "nope"), "--est", str(est))
    assert proc.returncode == 2 and "no such ground-truth folder" in proc.stderr


def test_a_trajectory_of_another_length_needs_frame_indices(dirs, tmp_path):
    """As in the KITTI devkit: 250 unindexed poses for 300 frames is an error that says how to fix it;
    the same poses with their frame indices (13 numbers a line) are scored on those frames."""
    from wganvo.data.kitti import read_poses

    gt, est = dirs
    poses = read_poses(est / "05.txt")[:250]
    write_poses(est / "05.txt", poses)
    result = CliRunner().invoke(app, ["kitti-eval", "--gt", str(gt), "--est", str(est), "--seq", "05"])
    assert result.exit_code == 2
    (line,) = result.stderr.strip().splitlines()
    assert "05.txt: 250 poses for 300 ground-truth frames" in line and "frame index" in line
    write_poses(est / "05.txt", poses, frames=range(250))
    result = CliRunner().invoke(app, ["kitti-eval", "--gt", str(gt), "--est", str(est), "--seq", "05"])
    assert result.exit_code == 0, result.output


def test_frame_scale_scores_an_estimate_of_right_directions_and_wrong_lengths(tmp_path):
    import numpy as np

    from wganvo.geometry.se3 import accumulate, relative_poses

    gt_dir, est_dir = tmp_path / "gt", tmp_path / "est"
    gt = drive(400, step=1.0, turn=0.002)
    rel = relative_poses(gt)
    rel[:, :3, 3] *= np.linspace(0.3, 2.0, len(rel))[:, None]  # a speed error drifting from -70 % to +100 %
    write_poses(gt_dir / "03.txt", gt)
    write_poses(est_dir / "03.txt", accumulate(rel))
    scores = {}
    for align in ("none", "frame_scale"):
        out = tmp_path / f"{align}.json"
        args = ["kitti-eval", "--gt", str(gt_dir), "--est", str(est_dir), "--align", align, "--json", str(out)]
        result = CliRunner().invoke(app, args)
        assert result.exit_code == 0, result.output
        doc = json.loads(out.read_text())
        assert doc["align"] == align
        scores[align] = doc["sequences"]["03"]["t_rel"]
    assert scores["frame_scale"] == pytest.approx(0, abs=1e-6) and scores["none"] > 20


def test_the_table_keeps_its_units(dirs):
    """The column headers' units in brackets are text, not rich markup (`[m]` was dropped)."""
    gt, est = dirs
    result = CliRunner().invoke(app, ["kitti-eval", "--gt", str(gt), "--est", str(est)], env={"COLUMNS": "160"})
    assert result.exit_code == 0, result.output
    for header in ("t_rel [%]", "r_rel [deg/100m]", "ATE [m]", "RPE t [m]", "RPE r [deg]"):
        assert header in result.output, result.output
