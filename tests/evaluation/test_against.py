"""wganvo results --against: two finished projects paired by fold, method and seed; the frames runs learnt from."""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import numpy as np
import pytest
from typer.testing import CliRunner

from tests.evaluation.test_results import make_project
from tests.results_tables import block
from wganvo.config import load_params
from wganvo.data.frames import write_frames
from wganvo.errors import ConfigError, DataError
from wganvo.evaluation.against import pair_projects, params_difference, training_frames
from wganvo.evaluation.results import write_results

ROOT = Path(__file__).resolve().parents[2]
OFFSETS = {("03", 0): 1.0, ("03", 1): 2.0, ("03", 2): -0.5, ("07", 0): 3.0, ("07", 1): 0.25, ("07", 2): 4.0}


@pytest.fixture(scope="module")
def pair(tmp_path_factory) -> tuple[Path, Path]:
    """Two projects of the same runs; the other's wganvo_L_beta unaligned t_rel raised by OFFSETS."""
    this = make_project(tmp_path_factory.mktemp("this"), (0, 1, 2))
    other = tmp_path_factory.mktemp("other") / "synthetic_only"
    shutil.copytree(this, other)
    for (fold, seed), offset in OFFSETS.items():
        path = other / "eval" / fold / "wganvo_L_beta" / f"s{seed}" / "metrics.json"
        metrics = json.loads(path.read_text())
        metrics["unaligned"]["t_rel"] += offset
        path.write_text(json.dumps(metrics))
    text = (other / "params.yaml").read_text().replace("  lr: 1.0e-4 ", "  lr: 2.0e-4 ", 1)
    assert text != (other / "params.yaml").read_text()
    (other / "params.yaml").write_text(text)
    return this, other


def _metric(project: Path, fold: str, run: str, seed: int, scoring: str, metric: str = "t_rel") -> float:
    return json.loads((project / "eval" / fold / run / f"s{seed}" / "metrics.json").read_text())[scoring][metric]


def test_the_pairs_are_the_same_fold_and_seed(pair):
    this, other = pair
    got = {(g.method, g.scoring, g.metric): g for g in pair_projects(this, other)}
    g = got[("wganvo_L_beta", "unaligned", "t_rel")]
    d = -np.array(list(OFFSETS.values()))  # this - other, pair by pair
    assert g.comparison.n_pairs == 6 and g.comparison.unpaired == 0
    assert g.comparison.keys == tuple(sorted(OFFSETS))
    assert g.comparison.differences == pytest.approx(tuple(-OFFSETS[k] for k in sorted(OFFSETS)))
    assert g.comparison.difference.mean == pytest.approx(d.mean())
    assert g.comparison.p_improvement == pytest.approx(5 / 6)  # one offset is negative: there the other is better
    this_values = [_metric(this, f, "wganvo_L_beta", s, "unaligned") for f, s in sorted(OFFSETS)]
    assert g.this_mean == pytest.approx(np.mean(this_values))
    assert g.other_mean == pytest.approx(np.mean(this_values) + np.mean(list(OFFSETS.values())))
    # exact, two-sided: the one positive difference (+0.5) has rank 2 of 6, W+ = 2, P(W+ <= 2) = 3/64
    assert g.comparison.wilcoxon.p == pytest.approx(2 * 3 / 64)
    # what the change did not touch pairs to zero; the alignments and r_rel are there
    assert got[("wganvo_L_beta", "sim3", "t_rel")].comparison.difference.mean == 0.0
    assert got[("only_vo_L_beta", "unaligned", "t_rel")].comparison.difference.mean == 0.0
    assert ("wganvo_L_beta", "unaligned", "r_rel") in got


def test_only_what_both_ran_is_paired(pair, tmp_path):
    this, other = pair
    fewer = tmp_path / "fewer"
    shutil.copytree(other, fewer)
    text = (fewer / "params.yaml").read_text()
    runs_line = next(line for line in text.splitlines() if line.startswith("runs:"))
    text = text.replace(runs_line, "runs: [wganvo_L_beta]").replace("seeds: [0, 1, 2]", "seeds: [0, 2]")
    (fewer / "params.yaml").write_text(text)
    got = pair_projects(this, fewer)
    assert {g.method for g in got} == {"wganvo_L_beta"}
    g = next(g for g in got if (g.scoring, g.metric) == ("unaligned", "t_rel"))
    assert g.comparison.keys == (("03", 0), ("03", 2), ("07", 0), ("07", 2))
    assert g.comparison.unpaired == 2  # seed 1 of both folds: only this project ran it


def test_the_section_names_the_other_and_what_differs(pair, tmp_path):
    this, other = pair
    out = tmp_path / "results.md"
    write_results(this, "default", out, against=other, against_title="a higher learning rate")
    section = block(out.read_text(), "default")
    assert "### Against a higher learning rate" in section
    assert f"`{other}`: commit `" in section
    assert "`pretrain.lr` 0.0001 here, 0.0002 there" in section
    row = next(line for line in section.splitlines() if line.startswith("| wganvo_L_beta | t_rel unaligned |"))
    cells = [c.strip() for c in row.strip("|").split("|")]
    assert cells[2] == "6" and cells[5] == f"{-np.mean(list(OFFSETS.values())):.2f}"
    assert cells[7] == "0.094 (exact)" and cells[8] == "0.83"
    assert section.index("### Seeds") < section.index("### Against") < section.index("### Where the time went")
    plain = tmp_path / "plain.md"
    write_results(this, "default", plain)
    assert "### Against" not in plain.read_text()


def test_bad_against_is_refused_before_any_write(pair, tmp_path):
    this, other = pair
    out = tmp_path / "results.md"
    with pytest.raises(ConfigError, match=r"--against: .*: no params.yaml"):
        write_results(this, "default", out, against=tmp_path)
    with pytest.raises(ConfigError, match="is the project itself"):
        write_results(this, "default", out, against=this)
    broken = tmp_path / "broken"
    shutil.copytree(other, broken)
    missing = broken / "eval" / "07" / "only_vo_L_beta" / "s2" / "metrics.json"
    missing.unlink()
    with pytest.raises(DataError, match=rf"{missing}: no such file \(params.yaml lists fold 07, run only_vo_L_beta"):
        write_results(this, "default", out, against=broken)
    assert not out.exists()


def test_the_cli_takes_against_and_says_a_bad_one_in_one_line(pair, tmp_path):
    from stages.cli import app

    this, other = pair
    out = tmp_path / "results.md"
    args = ["results", "--project", str(this), "--section", "default", "--out", str(out)]
    ok = CliRunner().invoke(app, [*args, "--against", str(other), "--against-title", "the other"])
    assert ok.exit_code == 0, ok.output
    assert "### Against the other" in out.read_text()
    bad = CliRunner().invoke(app, [*args, "--out", str(tmp_path / "x.md"), "--against", str(tmp_path / "nowhere")])
    assert bad.exit_code == 2
    assert len(bad.output.strip().splitlines()) == 1 and "--against" in bad.output
    assert not (tmp_path / "x.md").exists()


def test_params_difference_lists_the_changed_keys(pair):
    this, other = pair
    diff = params_difference(load_params(this / "params.yaml"), load_params(other / "params.yaml"))
    assert diff == [("pretrain.lr", 1e-4, 2e-4)]


def _table(frames_dir: Path, name: str, n: int, poses: np.ndarray | None = None) -> None:
    """A tiny frames table `name` ('08', mirrored: '08m') of n blank frames, with `poses` (n, 4, 4) or none."""
    sequence, mirrored = name.rstrip("m"), name.endswith("m")
    write_frames(
        frames_dir / f"{name}.arrow",
        sequence=sequence,
        images=np.zeros((n, 4, 6), np.uint8),
        K=np.eye(3),
        native_size=(6, 4),
        crop_box=(0, 0, 6, 4),
        poses=poses,
        mirrored=mirrored,
    )


def test_training_frames_count_each_domain_and_never_the_held_out_sequence(tmp_path):
    text = (ROOT / "params.yaml").read_text()
    synthetic = "  sequences: ['00', '01', '02', '03', '04', '05', '06', '07', '08', '09', '10']"
    for old, new in [
        ("folds: ['03', '07']", "folds: ['r00', '01']"),
        (synthetic, "  sequences: ['00', '01']"),
        ("  root: ''                   # e.g. ../shared/kitti ('' = off", "  root: ../kitti # ('' = off"),
        ("  sequences: []              # labelled", "  sequences: ['00', '01'] # labelled"),
        ("  unlabelled: []", "  unlabelled: ['02']"),
    ]:
        assert old in text, old
        text = text.replace(old, new, 1)
    (tmp_path / "params.yaml").write_text(text)
    frames = tmp_path / "data" / "frames"
    sizes = {"00": 5, "01": 7, "r00": 9, "r01": 3, "r02": 4}
    for name, n in sizes.items():
        _table(frames, name, n)
        _table(frames, name + "m", n)
    got = {f.fold: (f.synthetic, f.real, f.unlabelled) for f in training_frames(tmp_path)}
    assert got["r00"] == (2 * (5 + 7), 2 * 3, 2 * 4)  # real 00's 9 frames (and its mirror's) in no count
    assert got["01"] == (2 * 5, 2 * (9 + 3), 2 * 4)  # fold 01: synthetic 01 out, real 00 in
    (frames / "r02m.arrow").unlink()
    with pytest.raises(DataError, match=r"r02m.arrow: no such frames table"):
        training_frames(tmp_path)
