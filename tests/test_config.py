"""params.yaml loading: unknown keys and wrong types are errors naming the key's path."""

import dataclasses
from pathlib import Path

import pytest

from wganvo.config import (
    FinetuneConfig,
    Params,
    config_hash,
    flatten,
    load_params,
    load_section,
    replace,
    to_dict,
)
from wganvo.errors import ConfigError

ROOT = Path(__file__).resolve().parents[1]


def write(tmp_path, text):
    p = tmp_path / "params.yaml"
    p.write_text(text)
    return p


def test_repository_params_load_and_sequence_ids_are_strings():
    params = load_params(ROOT / "params.yaml")
    assert isinstance(params, Params)
    assert all(isinstance(s, str) and len(s) == 2 for s in params.data.sequences)
    assert all(isinstance(s, str) for s in params.folds)


def test_the_dataclass_defaults_are_the_shipped_params():
    # params.yaml, profiles/cpu.yaml (test_profiles.py) and these defaults hold one CPU profile.
    assert to_dict(load_params(ROOT / "params.yaml")) == to_dict(Params())


def test_defaults_fill_missing_keys(tmp_path):
    params = load_params(write(tmp_path, "finetune:\n  lr: 0.001\n"))
    assert params.finetune.lr == 0.001
    assert params.finetune.beta == FinetuneConfig().beta


def test_wrong_type_names_the_key(tmp_path):
    with pytest.raises(ConfigError, match=r"finetune\.lr: expected float, got 'abc'"):
        load_params(write(tmp_path, "finetune:\n  lr: abc\n"))


def test_unknown_key_names_the_key(tmp_path):
    with pytest.raises(ConfigError, match=r"finetune\.lrr: unknown key"):
        load_params(write(tmp_path, "finetune:\n  lrr: 0.1\n"))
    with pytest.raises(ConfigError, match=r"fintune: unknown key \(did you mean 'finetune'\?"):
        load_params(write(tmp_path, "fintune:\n  lr: 0.1\n"))


def test_a_key_that_lives_elsewhere_says_where(tmp_path):
    with pytest.raises(
        ConfigError, match=r"data\.kitti_root: unknown key \(use data\.local\.root, with data\.source: local\)$"
    ):
        load_params(write(tmp_path, "data:\n  kitti_root: /data/kitti\n"))


def test_unquoted_sequence_id_is_rejected_with_advice(tmp_path):
    with pytest.raises(ConfigError, match=r"data\.sequences\[1\]: .*'08'.*number 8"):
        load_params(write(tmp_path, "data:\n  sequences: ['07', 08]\n"))
    with pytest.raises(ConfigError, match=r"folds\[0\]: expected a two-digit sequence id"):
        load_params(write(tmp_path, "folds: ['3']\n"))


def test_yaml_1_2_reads_exponents_as_floats(tmp_path):
    # DVC reads YAML 1.2, where 1e-4 is a float (PyYAML would read a string).
    assert load_params(write(tmp_path, "finetune:\n  lr: 1e-4\n")).finetune.lr == 1e-4


@pytest.mark.parametrize(
    "text, match",
    [
        ("pretrain:\n  iterations: 1.5\n", r"pretrain\.iterations: expected int, got 1\.5"),
        ("pretrain:\n  iterations: true\n", r"pretrain\.iterations: expected int, got True"),
        ("finetune:\n  iterations: 2000\n", r"finetune\.iterations: expected a mapping, got 2000"),
        ("finetune:\n  iterations: {wganvo_L_beta: 1.5}\n", r"finetune\.iterations\.wganvo_L_beta: expected int"),
        (
            "runs: [wganvo_L_beta]\nfinetune:\n  iterations: {only_vo_L_beta: 5}\n",
            r"finetune\.iterations: no entry for run 'wganvo_L_beta' of runs",
        ),
        ("runs: [wganvo_L_huber]\n", r"runs: unknown loss in run 'wganvo_L_huber'"),
        ("runs: [only_vo_L_beta, only_vo_L_beta]\n", r"runs: 'only_vo_L_beta' is listed twice"),
        ("runs: []\n", r"runs: empty"),
        ("folds: ['11']\n", r"folds: '11' is not one of data\.sequences"),
        ("train:\n  folds: ['03']\n", r"train\.folds: unknown key \(use the top-level folds\)"),
        ("mirror:\n  paper_translation: 1\n", r"mirror\.paper_translation: expected bool"),
        ("data:\n  source: kitty\n", r"data\.source: expected one of 'synthetic', 'kitti', 'local'"),
        ("preprocess:\n  crop: [500]\n", r"preprocess\.crop: expected a list of 2 values, got 1"),
        ("data:\n  synthetic: 3\n", r"data\.synthetic: expected a mapping"),
        ("- a\n- b\n", r"expected a mapping of sections"),
        ("a: [\n", r"params\.yaml:\d+: not valid YAML"),
    ],
)
def test_bad_values(tmp_path, text, match):
    with pytest.raises(ConfigError, match=match):
        load_params(write(tmp_path, text))


def test_error_message_names_the_file(tmp_path):
    p = write(tmp_path, "finetune:\n  lr: abc\n")
    with pytest.raises(ConfigError, match=rf"^{p}: finetune\.lr"):
        load_params(p)


def test_load_section_validates_the_whole_file(tmp_path):
    # A stage refuses a params file that any stage would refuse, not only its own section.
    p = write(tmp_path, "finetune:\n  lr: 0.5\npretrain:\n  lr: abc\n")
    with pytest.raises(ConfigError, match=r"pretrain\.lr"):
        load_section("finetune", p)
    assert load_section("finetune", write(tmp_path, "finetune:\n  lr: 0.5\n")).lr == 0.5
    assert load_section("folds", write(tmp_path, "folds: ['01']\n")) == ("01",)


def test_frozen_and_replace_validates():
    cfg = FinetuneConfig()
    with pytest.raises(dataclasses.FrozenInstanceError):
        cfg.lr = 1.0  # type: ignore[misc]
    assert replace(cfg, lr=0.5, beta=None).lr == 0.5
    with pytest.raises(ConfigError, match="lr: expected float"):
        replace(cfg, lr="fast")


def test_dict_flatten_and_hash():
    p = Params()
    d = to_dict(p)
    assert d["data"]["sequences"][0] == "00"
    assert flatten(p)["finetune.lr"] == p.finetune.lr
    assert config_hash(p) == config_hash(Params())
    assert config_hash(p) != config_hash(dataclasses.replace(p, finetune=replace(p.finetune, lr=0.5)))


@pytest.mark.parametrize(
    ("text", "message"),
    [
        ("train:\n  batch: 0\n", "train.batch: 0 is out of range (allowed: >= 1)"),
        ("pretrain:\n  n_critic: -1\n", "pretrain.n_critic: -1 is out of range (allowed: >= 1)"),
        ("pretrain:\n  lr: 0\n", "pretrain.lr: 0 is out of range (allowed: (0, 1])"),
        ("pretrain:\n  betas: [0.5, 1.0]\n", "pretrain.betas[1]: 1.0 is out of range (allowed: [0, 1))"),
        ("finetune:\n  reverse_pairs: 1.5\n", "finetune.reverse_pairs: 1.5 is out of range (allowed: [0, 1])"),
        ("finetune:\n  iterations: {wganvo_L_beta: 0}\n", "finetune.iterations.wganvo_L_beta: 0 is out of range"),
        ("model:\n  width: 0\n", "model.width: 0 is out of range (allowed: (0, 4])"),
        ("model:\n  dropout: 1.0\n", "model.dropout: 1.0 is out of range (allowed: [0, 1))"),
        ("train:\n  keep_checkpoints: 0\n", "train.keep_checkpoints: 0 is out of range (allowed: >= 1)"),
        ("triangulate:\n  ratio: 0\n", "triangulate.ratio: 0 is out of range (allowed: (0, 1])"),
        ("triangulate:\n  min_depth: 50\n  max_depth: 40\n", "triangulate.max_depth: 40 is not above"),
        ("pairs:\n  strides: []\n", "pairs.strides: empty (list at least one value)"),
        ("pairs:\n  strides: [0]\n", "pairs.strides[0]: 0 is out of range (allowed: >= 1)"),
        ("data:\n  sequences: []\n", "data.sequences: empty"),
        ("data:\n  cameras: [image_0, image_0]\n", "data.cameras: 'image_0' is listed twice"),
        ("data:\n  cameras: [image_9]\n", "data.cameras: unknown camera 'image_9'"),
        ("data:\n  source: local\n", "data.local.root: empty"),
        ("evaluate:\n  throughput_batch: 0\n", "evaluate.throughput_batch: 0 is out of range (allowed: >= 1)"),
        ("preprocess:\n  size: [128, 0]\n", "preprocess.size[1]: 0 is out of range (allowed: >= 1)"),
    ],
)
def test_every_number_has_a_range_named_in_one_line(tmp_path, text, message):
    with pytest.raises(ConfigError) as e:
        load_params(write(tmp_path, text))
    assert message in str(e.value) and "\n" not in str(e.value)


def test_command_line_ids_are_checked_before_they_become_paths(tmp_path):
    from typer.testing import CliRunner

    from stages.cli import app

    for args, option in [
        (
            ["preprocess", "--raw", str(tmp_path), "--sequence", "../etc", "--out", str(tmp_path / "x.arrow")],
            "--sequence",
        ),
        (
            [
                "evaluate",
                "--model",
                "m.pt",
                "--frames",
                "f.arrow",
                "--fold",
                "3",
                "--run",
                "wganvo_L_beta",
                "--out",
                str(tmp_path / "e"),
            ],
            "--fold",
        ),
        (
            [
                "evaluate",
                "--model",
                "m.pt",
                "--frames",
                "f.arrow",
                "--fold",
                "03",
                "--run",
                "../x_L_beta",
                "--out",
                str(tmp_path / "e"),
            ],
            "--run",
        ),
    ]:
        result = CliRunner().invoke(app, args)
        assert result.exit_code == 2, result.output
        assert result.stderr.strip().startswith(f"error: {option}: ") and "\n" not in result.stderr.strip()
    assert not list(tmp_path.iterdir())


RUN_NAMES = [f"{v}_{loss}" for v in ("wganvo", "only_vo", "simultaneous") for loss in ("L_beta", "L_p")]


@pytest.mark.parametrize("run", RUN_NAMES)
@pytest.mark.parametrize("typo", ["drop", "swap", "case"])
def test_an_unknown_run_in_finetune_iterations_names_the_nearest(tmp_path, run, typo):
    wrong = {"drop": run[:-1], "swap": run[1] + run[0] + run[2:], "case": run.upper()}[typo]
    p = write(tmp_path, f"finetune:\n  iterations:\n    {run}: 10\n    {wrong}: 10\n")
    with pytest.raises(ConfigError) as e:
        load_params(p)
    assert f"finetune.iterations.{wrong}: unknown run (did you mean {run!r}?" in str(e.value)
    with pytest.raises(ConfigError, match=f"finetune.iterations.{wrong}: unknown run"):
        replace(FinetuneConfig(), iterations={wrong: 10})


@pytest.mark.parametrize("strides", [[1, 1], [1, 2, 1], [3, 2, 3], [2, 2, 2]])
def test_duplicate_strides_are_refused(tmp_path, strides):
    p = write(tmp_path, f"pairs:\n  strides: {strides}\n")
    with pytest.raises(ConfigError, match=r"pairs.strides: \d is listed twice"):
        load_params(p)


def test_seeds_are_distinct_non_negative_integers_and_train_seed_is_per_stage(tmp_path):
    assert load_params(ROOT / "params.yaml").seeds == (0,)
    assert load_params(write(tmp_path, "seeds: [0, 1, 4]\n")).seeds == (0, 1, 4)
    for text, fragment in (
        ("seeds: []\n", "seeds"),
        ("seeds: [1, 1]\n", "seeds"),
        ("seeds: [-1]\n", "seeds"),
        ("seeds: ['a']\n", "seeds"),
    ):
        with pytest.raises(ConfigError, match=fragment):
            load_params(write(tmp_path, text))
    with pytest.raises(ConfigError, match=r"train\.seed: set per stage from the top-level seeds"):
        load_params(write(tmp_path, "train:\n  seed: 3\n"))
