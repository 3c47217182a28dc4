"""The speed reading: per held-out quarter of true pair lengths, every method's estimated length; the
training pairs' lengths per domain."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from tests.evaluation.test_against import _table as blank_table
from wganvo.data.kitti import write_poses
from wganvo.errors import DataError
from wganvo.evaluation.speed import (
    FoldReading,
    curvatures,
    quarters,
    reading_rows,
    speed_reading,
    step_lengths,
    step_motion,
    tightest_turns,
    training_lengths,
    turn_groups,
    turns_rows,
)
from wganvo.geometry.se3 import accumulate, compose, inverse, make_pose

ROOT = Path(__file__).resolve().parents[2]


def drive(lengths: np.ndarray, yaw: float = 0.05) -> np.ndarray:
    """(N + 1, 4, 4) T_w_i: each step `lengths[i]` forward along the camera's z, then a yaw turn."""
    c, s = np.cos(yaw), np.sin(yaw)
    R = np.array([[c, 0, s], [0, 1, 0], [-s, 0, c]])
    return accumulate(np.stack([make_pose(R, np.array([0.0, 0.0, v])) for v in lengths]))


def test_step_lengths_are_the_camera_steps_of_T_i_to_i_plus_1():
    lengths = np.linspace(0.3, 2.0, 40)
    poses = drive(lengths)
    poses[:, :3, 3] += [50.0, 0.0, -20.0]  # far from the origin, where the two conventions part
    assert step_lengths(poses) == pytest.approx(lengths)
    # the flipped convention T_(i+1) inv(T_i) gives other lengths on a turning path: this test tells them apart
    flipped = np.linalg.norm(compose(poses[1:], inverse(poses[:-1]))[:, :3, 3], axis=-1)
    assert not np.allclose(flipped, lengths, atol=0.05)


def test_quarters_cut_by_true_length_and_average_the_seeds():
    true = np.array([0.8, 0.1, 0.4, 0.2, 0.7, 0.3, 0.6, 0.5])
    got = quarters(true, {"a": [2 * true, 4 * true], "flat": [np.full(8, 0.9)]})
    assert [(q.low, q.high, q.pairs) for q in got] == [(0.1, 0.2, 2), (0.3, 0.4, 2), (0.5, 0.6, 2), (0.7, 0.8, 2)]
    assert [q.true_mean for q in got] == pytest.approx([0.15, 0.35, 0.55, 0.75])
    assert [q.estimated["a"] / q.true_mean for q in got] == pytest.approx([3.0] * 4)  # (2x + 4x) / 2
    assert [q.estimated["flat"] for q in got] == pytest.approx([0.9] * 4)
    with pytest.raises(DataError, match="a: 7 pair lengths, the ground truth has 8"):
        quarters(true, {"a": [true[:7]]})


def test_turns_split_by_the_training_pairs_tightest_curvature():
    true = np.array([1.0, 1.0, 0.5, 0.5, 0.4, 0.4])
    rotations = np.array([0.2, 0.9, 1.5, 2.0, 3.6, 4.0])  # deg: two straight, then 3, 4, 9 and 10 deg/m
    estimated = {"net": [true * [1, 1, 1, 1, 2, 2]]}
    straight, within, tighter = turn_groups(true, rotations, estimated, tightest=5.0)
    assert (straight.pairs, within.pairs, tighter.pairs) == (2, 2, 2)
    assert "<= 5.00 deg/m" in within.name and "> 5.00 deg/m" in tighter.name
    assert within.estimated["net"] / within.true_mean == pytest.approx(1.0)
    assert tighter.estimated["net"] / tighter.true_mean == pytest.approx(2.0)
    assert [g.pairs for g in turn_groups(true, rotations, estimated, tightest=None)] == [2, 4]
    reading = FoldReading("r00", [], [straight, within, tighter], {"net": 1.0}, true, estimated)
    header, rows = turns_rows([reading])
    assert header[-1] == "net (m, x true)" and [r[2] for r in rows] == ["2", "2", "2"]
    assert rows[2][-1] == "0.80 (2.00x)"
    assert [g.pairs for g in turn_groups(true, rotations, estimated, tightest=20.0)] == [2, 4]  # none tighter
    assert curvatures(true, rotations) == pytest.approx([3.0, 4.0, 9.0, 10.0])
    # a stride-2 pair of a constant turn turns twice as far over twice the length: the same curvature
    poses = drive(np.full(12, 0.5), yaw=np.radians(2.0))
    (c1, c2) = (curvatures(*step_motion(poses, k)) for k in (1, 2))
    assert c1 == pytest.approx(np.full(12, 4.0)) and c2 == pytest.approx(np.full(11, 4.0), rel=1e-3)


def _params(root: Path) -> None:
    """Fold r00 of synthetic 00 and real 00, 01 (a folder that need not exist: nothing here reads it), seeds 0, 1."""
    text = (ROOT / "params.yaml").read_text()
    synthetic = "  sequences: ['00', '01', '02', '03', '04', '05', '06', '07', '08', '09', '10']"
    for old, new in [
        ("folds: ['03', '07']", "folds: ['r00']"),
        ("seeds: [0]", "seeds: [0, 1]"),
        (
            "runs: [wganvo_L_beta, only_vo_L_beta, simultaneous_L_beta, wganvo_L_p]",
            "runs: [wganvo_L_beta, only_vo_L_beta]",
        ),
        ("  root: ''                   # e.g. ../shared/kitti ('' = off", "  root: ../kitti # ('' = off"),
        ("  sequences: []              # labelled", "  sequences: ['00', '01'] # labelled"),
    ]:
        assert old in text, old
        text = text.replace(old, new, 1)
    text = text.replace(synthetic, "  sequences: ['00']", 1)
    (root / "params.yaml").write_text(text)


def _finished(root: Path) -> np.ndarray:
    """eval/r00 of runs wganvo_L_beta (1.2x and 1.4x the truth) and only_vo_L_beta (a flat 1.0 m)."""
    true = np.linspace(0.4, 1.2, 41)
    eval_dir = root / "eval" / "r00"
    write_poses(eval_dir / "baselines" / "ground_truth.txt", drive(true))
    write_poses(eval_dir / "baselines" / "trajectories" / "constant_motion.txt", drive(np.full(41, 0.9)))
    for seed, scale in ((0, 1.2), (1, 1.4)):
        write_poses(eval_dir / "wganvo_L_beta" / f"s{seed}" / "trajectory.txt", drive(scale * true, yaw=0.04))
        write_poses(eval_dir / "only_vo_L_beta" / f"s{seed}" / "trajectory.txt", drive(np.ones(41)))
    return true


def test_speed_reading_of_a_finished_project(tmp_path):
    _params(tmp_path)
    true = _finished(tmp_path)
    (reading,) = speed_reading(tmp_path)
    assert reading.fold == "r00"
    assert reading.overall["wganvo_L_beta"] == pytest.approx(1.3)
    assert reading.overall["only_vo_L_beta"] == pytest.approx(1.0 / true.mean())
    assert reading.overall["constant_motion"] == pytest.approx(0.9 / true.mean())
    assert [q.pairs for q in reading.quarters] == [11, 10, 10, 10]
    slowest, fastest = reading.quarters[0], reading.quarters[-1]
    assert slowest.low == pytest.approx(0.4) and fastest.high == pytest.approx(1.2)
    # a flat estimate overshoots the slow quarter and undershoots the fast one
    slow, fast = (q.estimated["only_vo_L_beta"] / q.true_mean for q in (slowest, fastest))
    assert slow > 1.5 > 1 > fast
    header, rows = reading_rows([reading])
    assert header[4:] == ["wganvo_L_beta (m, x true)", "only_vo_L_beta (m, x true)", "constant_motion (m, x true)"]
    assert rows[0][4].endswith("(1.30x)") and rows[-1][1:5] == ["all", "41", "", "1.30x"]
    (tmp_path / "eval" / "r00" / "only_vo_L_beta" / "s1" / "trajectory.txt").unlink()
    with pytest.raises(DataError, match=r"only_vo_L_beta/s1/trajectory.txt: no such trajectory"):
        speed_reading(tmp_path)


def _table(frames: Path, name: str, lengths: np.ndarray | None) -> None:
    """A frames table driving straight at `lengths` (one more frame than steps), or one frame without poses."""
    if lengths is None:
        blank_table(frames, name, 1)
    else:
        blank_table(frames, name, len(lengths) + 1, drive(lengths, yaw=0.0))


def test_training_lengths_per_domain_never_read_the_held_out_sequence(tmp_path):
    _params(tmp_path)
    frames = tmp_path / "data" / "frames"
    for name in ("00", "00m"):
        _table(frames, name, np.full(20, 1.5))  # synthetic, 1.5 m a frame
    for name in ("r01", "r01m"):
        _table(frames, name, np.linspace(1.0, 2.0, 11))  # real, 1.0-2.0 m a frame
    _table(frames, "r00", None)  # the held-out one: no poses, so reading it would fail
    got = {d.domain: d for d in training_lengths(tmp_path)}
    assert np.isnan(got["real"].tightest)  # a straight road
    assert tightest_turns(list(got.values())) == {}
    assert set(got) == {"synthetic", "real"}
    assert (got["synthetic"].tables, got["synthetic"].pairs) == (2, 2 * (20 + 19))  # strides 1 and 2
    assert got["synthetic"].low == pytest.approx(1.5) and got["synthetic"].high == pytest.approx(3.0)
    real = got["real"]
    assert (real.tables, real.pairs) == (2, 2 * (11 + 10))
    assert real.low == pytest.approx(1.0) and real.high == pytest.approx(2 * 1.9 + 0.1)  # 1.9 + 2.0 at stride 2
    assert real.low <= real.p5 <= real.median <= real.p95 <= real.high


def test_a_real_projects_results_section_holds_the_speed_reading(tmp_path):
    """wganvo results: a project with real sequences in training gets both tables, from its own files."""
    from tests.evaluation.test_results import make_project
    from tests.results_tables import block
    from wganvo.evaluation.results import write_results

    project = make_project(tmp_path / "run", (0,))
    text = (project / "params.yaml").read_text()
    synthetic = "  sequences: ['00', '01', '02', '03', '04', '05', '06', '07', '08', '09', '10']"
    for old, new in [
        (synthetic, "  sequences: ['03', '07']"),
        ("  root: ''                   # e.g. ../shared/kitti ('' = off", "  root: ../kitti # ('' = off"),
        ("  sequences: []              # labelled", "  sequences: ['00'] # labelled"),
    ]:
        assert old in text, old
        text = text.replace(old, new, 1)
    (project / "params.yaml").write_text(text)
    frames = project / "data" / "frames"
    for fold in ("03", "07"):
        (project / "poses" / f"{fold}.txt").rename(project / "eval" / fold / "baselines" / "ground_truth.txt")
        for name in (fold, fold + "m"):
            _table(frames, name, np.full(30, 1.5))
    for name in ("r00", "r00m"):
        _table(frames, name, np.full(30, 0.75))
    out = tmp_path / "docs" / "results.md"
    write_results(project, "mixed", out)
    section = block(out.read_text(), "mixed")
    assert section is not None and "### Speed reading" in section
    part = section.split("### Speed reading")[1].split("\n### ")[0]
    rows = [[c.strip() for c in line.strip("|").split("|")] for line in part.splitlines() if line.startswith("|")]
    rows = [r for r in rows if set(r) != {"---"}]
    starts = [k for k, r in enumerate(rows) if r[0] == "Fold"] + [len(rows)]
    reading, lengths, turning = (rows[a:b] for a, b in zip(starts, starts[1:], strict=False))
    assert turning[0][:2] == ["Fold", "pairs that are"]
    overall = {row[0]: row for row in reading[1:] if row[1] == "all"}
    methods = reading[0][4:]
    assert methods[0] == "wganvo_L_beta (m, x true)" and methods[-1] == "constant_motion (m, x true)"
    assert overall["03"][4] == "1.03x" and overall["03"][-1] == "1.00x"  # the eval tree's scale errors
    assert [row[:4] for row in lengths[1:]] == [
        ["03", "synthetic", "2", str(2 * (30 + 29))],
        ["03", "real", "2", str(2 * (30 + 29))],
        ["07", "synthetic", "2", str(2 * (30 + 29))],
        ["07", "real", "2", str(2 * (30 + 29))],
    ]
    assert lengths[2][4] == "0.75" and lengths[2][-2:] == ["1.50", "–"]  # real: 0.75 m at stride 1, 1.5 at 2; no turn
    assert "![speed_03](images/results/mixed/speed_03.png)" in section
    assert [r[1] for r in turning[1:] if r[0] == "03"] == ["straight (turns <= 1 deg)"]  # 0.57 deg a frame

    assert (tmp_path / "docs" / "images" / "results" / "mixed" / "speed_07.png").stat().st_size > 10_000
