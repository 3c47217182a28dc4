"""Profiles: `wganvo profile paper` / `cpu` rewrite only their keys, keep comments and quotes."""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

from wganvo.config import load_params
from wganvo.errors import ConfigError
from wganvo.profiles import apply_profile, available_profiles, profile_path, read_profile

ROOT = Path(__file__).resolve().parents[1]


@pytest.fixture
def project(tmp_path) -> Path:
    shutil.copy(ROOT / "params.yaml", tmp_path / "params.yaml")
    shutil.copytree(ROOT / "profiles", tmp_path / "profiles")
    return tmp_path


def test_the_cpu_profile_is_the_default_params():
    """profiles/cpu.yaml holds exactly the values params.yaml ships with (so switching back restores them)."""
    changes = apply_profile(ROOT / "params.yaml", read_profile(ROOT / "profiles" / "cpu.yaml"), dry_run=True)
    assert changes == []
    paper = set(_keys(read_profile(ROOT / "profiles" / "paper.yaml")))
    assert paper <= set(_keys(read_profile(ROOT / "profiles" / "cpu.yaml")))  # every key switches back


def _keys(data, prefix=""):
    for k, v in data.items():
        if isinstance(v, dict):
            yield from _keys(v, f"{prefix}{k}.")
        else:
            yield f"{prefix}{k}"


def test_paper_then_cpu_round_trip_keeps_comments_quotes_and_other_keys(project):
    params = project / "params.yaml"
    before_text = params.read_text()
    before = load_params(params)
    changes = apply_profile(params, read_profile(profile_path("paper", params)))
    keys = {c.key for c in changes}
    assert {
        "model.width",
        "train.batch",
        "folds",
        "model.layer_norm",
        "finetune.betas",
        "pretrain.iterations",
        "finetune.iterations.wganvo_L_beta",
    } <= keys
    paper = load_params(params)
    assert paper.model.width == 1.0 and paper.train.batch == 100
    assert paper.folds == tuple(f"{i:02d}" for i in range(11))
    assert paper.model.layer_norm == "channel" and paper.finetune.betas == (0.0, 0.9)  # the authors' code
    assert paper.pretrain.iterations == 10000
    assert paper.finetune.iterations == {
        "wganvo_L_beta": 40000,
        "only_vo_L_beta": 50000,
        "simultaneous_L_beta": 50000,
        "wganvo_L_p": 40000,
    }
    assert paper.data == before.data and paper.evaluate == before.evaluate  # other sections untouched
    text = params.read_text()
    assert "folds: ['00', '01', '02'," in text  # quoted ids, flow style kept
    comments = [line for line in before_text.splitlines() if "#" in line]
    for line in comments:
        if not any(line.strip().startswith(f"{k.split('.')[-1]}:") for k in keys):
            assert line in text  # every comment of an unchanged line survives verbatim
    apply_profile(params, read_profile(profile_path("cpu", params)))
    assert load_params(params) == before
    assert params.read_text().count("#") == before_text.count("#")


def test_bad_profiles_change_nothing(project):
    params = project / "params.yaml"
    text = params.read_text()
    bad = project / "bad.yaml"
    bad.write_text("model:\n  widht: 2.0\n")
    with pytest.raises(ConfigError, match=r"bad.yaml: model.widht: unknown key"):
        apply_profile(params, read_profile(bad))
    bad.write_text("folds: [3]\n")
    with pytest.raises(ConfigError, match="quoted sequence id"):
        read_profile(bad)
    assert params.read_text() == text
    assert available_profiles(params) == ["claim", "cpu", "paper", "sim2real"]


def test_sim2real_then_cpu_round_trip(project):
    """sim2real holds real 00 out and trains on real 01, 02, 06 beside the synthetic world; the cpu
    profile switches it off again and leaves valid, quoted YAML (an empty [] replaced, then restored)."""
    params = project / "params.yaml"
    apply_profile(params, read_profile(profile_path("sim2real", params)))
    p = load_params(params)
    assert p.folds == ("r00",) and p.real.root == "../shared/kitti"
    assert p.labelled == (*p.data.sequences, "r00", "r01", "r02", "r06")
    assert "folds: ['r00']" in params.read_text() and "sequences: ['00', '01', '02', '06']" in params.read_text()
    apply_profile(params, read_profile(profile_path("cpu", params)))
    back = load_params(params)
    assert back == load_params(ROOT / "params.yaml")


def test_profile_command(project):
    cmd = [sys.executable, "-m", "stages.cli", "profile", "paper", "--params", str(project / "params.yaml")]
    env = {**os.environ, "COLUMNS": "300"}  # rich wraps at 80 columns without a terminal
    dry = subprocess.run([*cmd, "--dry-run"], capture_output=True, text=True, check=True, env=env)
    assert "would change" in dry.stderr and "model.width: 0.125 -> 1.0" in dry.stderr
    assert load_params(project / "params.yaml").model.width == 0.125
    subprocess.run(cmd, capture_output=True, text=True, check=True, env=env)
    assert load_params(project / "params.yaml").model.width == 1.0
    again = subprocess.run(cmd, capture_output=True, text=True, check=True, env=env)
    assert "already on profile paper" in again.stderr


@pytest.mark.parametrize("name", sorted(p.stem for p in (ROOT / "profiles").glob("*.yaml")))
def test_every_profile_switches_back_with_cpu(project, name):
    """Whatever a profile changes, `wganvo profile cpu` restores: its keys are among cpu's, and the
    round trip gives the shipped params again."""
    profile = read_profile(profile_path(name, project / "params.yaml"))
    assert set(_keys(profile)) <= set(_keys(read_profile(ROOT / "profiles" / "cpu.yaml")))
    apply_profile(project / "params.yaml", profile)
    load_params(project / "params.yaml")  # valid after the switch
    apply_profile(project / "params.yaml", read_profile(profile_path("cpu", project / "params.yaml")))
    assert load_params(project / "params.yaml") == load_params(ROOT / "params.yaml")
