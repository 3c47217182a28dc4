"""The rest of issue 20's class 8: ids validated as ids before they become paths; bad command-line
values refused before torch loads; values MLflow would reject made storable; crafted well-formed
model and checkpoint files with wrong inner types refused in one line."""

from __future__ import annotations

import os
import subprocess
import sys
import textwrap
from pathlib import Path

import pytest
import torch
from mlflow.tracking import MlflowClient
from typer.testing import CliRunner

from stages.cli import app
from tests.faults._project import errors_of
from wganvo import tracking
from wganvo.errors import DataError, TrainingError

ROOT = Path(__file__).resolve().parents[2]
BAD_IDS = ["../gt/00", "00/../01", "/etc/passwd", "0", "000", "ab", "0a", "", " 00", "00\n", "\u0660\u0660"]


@pytest.mark.parametrize("bad", BAD_IDS)
def test_kitti_eval_validates_every_seq_as_an_id(tmp_path, bad):
    (tmp_path / "gt").mkdir()
    (tmp_path / "est").mkdir()
    (tmp_path / "gt" / "00.txt").write_text("1 0 0 0 0 1 0 0 0 0 1 0\n" * 3)
    (tmp_path / "est" / "00.txt").write_text("1 0 0 0 0 1 0 0 0 0 1 0\n" * 3)
    res = CliRunner().invoke(
        app, ["kitti-eval", "--gt", str(tmp_path / "gt"), "--est", str(tmp_path / "est"), "--seq", "00", "--seq", bad]
    )
    errors = errors_of(res.stderr)
    assert res.exit_code == 2 and len(errors) == 1 and "--seq" in errors[0], res.stderr


# ---- bad values, refused before torch is imported (a subprocess notes whether it was)
_PROBE = """
import atexit, sys
atexit.register(lambda: print("TORCH_LOADED" if "torch" in sys.modules else "TORCH_NOT_LOADED", file=sys.stderr))
sys.argv = ["wganvo", *sys.argv[1:]]
from stages.cli import main
main()
"""
PRE_IMPORT = {
    "pretrain --iterations 0": [
        "pretrain",
        "--fold",
        "03",
        "--frames",
        "f",
        "--model",
        "m.pt",
        "--checkpoints",
        "c",
        "--iterations",
        "0",
    ],
    "pretrain --iterations -5": [
        "pretrain",
        "--fold",
        "03",
        "--frames",
        "f",
        "--model",
        "m.pt",
        "--checkpoints",
        "c",
        "--iterations",
        "-5",
    ],
    "pretrain --device tpu": [
        "pretrain",
        "--fold",
        "03",
        "--frames",
        "f",
        "--model",
        "m.pt",
        "--checkpoints",
        "c",
        "--device",
        "tpu",
    ],
    "pretrain --fold ../x": ["pretrain", "--fold", "../x", "--frames", "f", "--model", "m.pt", "--checkpoints", "c"],
    "finetune --iterations 0": [
        "finetune",
        "--fold",
        "03",
        "--run",
        "only_vo_L_beta",
        "--frames",
        "f",
        "--model",
        "m.pt",
        "--run-info",
        "r.json",
        "--checkpoints",
        "c",
        "--iterations",
        "0",
    ],
    "finetune --device gpu": [
        "finetune",
        "--fold",
        "03",
        "--run",
        "only_vo_L_beta",
        "--frames",
        "f",
        "--model",
        "m.pt",
        "--run-info",
        "r.json",
        "--checkpoints",
        "c",
        "--device",
        "gpu",
    ],
    "finetune --run ../x": [
        "finetune",
        "--fold",
        "03",
        "--run",
        "../x",
        "--frames",
        "f",
        "--model",
        "m.pt",
        "--run-info",
        "r.json",
        "--checkpoints",
        "c",
    ],
    "evaluate --device gpu": [
        "evaluate",
        "--model",
        "m.pt",
        "--frames",
        "f.arrow",
        "--fold",
        "03",
        "--run",
        "wganvo_L_beta",
        "--out",
        "o",
        "--device",
        "gpu",
    ],
    "evaluate --cross ../x": [
        "evaluate",
        "--model",
        "m.pt",
        "--frames",
        "f.arrow",
        "--fold",
        "03",
        "--run",
        "wganvo_L_beta",
        "--out",
        "o",
        "--cross",
        "../x",
    ],
    "infer --batch 0": ["infer", "--model", "m.pt", "--images", ".", "--out", "t.txt", "--batch", "0"],
    "infer --batch -1": ["infer", "--model", "m.pt", "--images", ".", "--out", "t.txt", "--batch", "-1"],
    "infer --crop 0 10": ["infer", "--model", "m.pt", "--images", ".", "--out", "t.txt", "--crop", "0", "10"],
    "infer --crop-tolerance -1": [
        "infer",
        "--model",
        "m.pt",
        "--images",
        ".",
        "--out",
        "t.txt",
        "--crop-tolerance",
        "-1",
    ],
    "infer --device npu": ["infer", "--model", "m.pt", "--images", ".", "--out", "t.txt", "--device", "npu"],
    "kitti-eval --seq ../gt/00": ["kitti-eval", "--gt", ".", "--est", ".", "--seq", "../gt/00"],
    "gan-quality --fold ../x": [
        *("gan-quality", "--fold", "../x", "--seed", "0", "--frames", "f", "--snapshots", "s"),
        *("--yardstick", "m.pt", "--out", "q.json"),
    ],
    "gan-quality --device gpu": [
        *("gan-quality", "--fold", "03", "--seed", "0", "--frames", "f", "--snapshots", "s"),
        *("--yardstick", "m.pt", "--out", "q.json", "--device", "gpu"),
    ],
    "gan-quality without only_vo_L_beta in runs": [
        *("gan-quality", "--fold", "03", "--seed", "0", "--frames", "f", "--snapshots", "s"),
        *("--yardstick", "m.pt", "--out", "q.json", "--params", "runs.yaml"),
    ],
}


@pytest.mark.slow
@pytest.mark.parametrize("case", sorted(PRE_IMPORT))
def test_a_bad_command_line_value_is_refused_before_torch_loads(tmp_path, case):
    (tmp_path / "params.yaml").write_text("{}\n")
    (tmp_path / "runs.yaml").write_text("runs: [wganvo_L_beta]\n")
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    res = subprocess.run(
        [sys.executable, "-c", textwrap.dedent(_PROBE), *PRE_IMPORT[case]],
        cwd=tmp_path,
        env=env,
        capture_output=True,
        text=True,
        timeout=120,
    )
    errors = errors_of(res.stderr)
    assert res.returncode == 2 and len(errors) == 1, res.stderr
    assert "TORCH_NOT_LOADED" in res.stderr, f"refused only after torch loaded: {errors[0]}"


# ---- values MLflow would reject
HOSTILE_VALUES = {
    "long": "x" * 20000,
    "nul": "a\x00b",
    "non_utf8_path": os.fsdecode(b"/data/\xff\xfe/raw"),
    "newlines": "a\nb\r\nc",
    "list": ["x" * 3000] * 4,
}
HOSTILE_KEYS = {
    "bad chars": "finetune.iterations.wganvo L_beta!?",
    "dots": "a/../b",
    "long": "k" * 400,
    "non_utf8": os.fsdecode(b"key\xff"),
    "empty": "",
}


@pytest.fixture(scope="module")
def store(tmp_path_factory):
    uri = f"sqlite:///{tmp_path_factory.mktemp('store') / 'mlflow.db'}"
    return uri, tracking.init_store(uri, "wganvo")


@pytest.mark.parametrize("what", ["param", "tag"])
@pytest.mark.parametrize("case", sorted(HOSTILE_VALUES))
def test_hostile_values_are_stored(store, what, case):
    uri, eid = store
    run = tracking.start_run(uri, eid, f"values {case}", {"root": HOSTILE_VALUES[case]})
    (run.log_params if what == "param" else run.set_tags)({"value": HOSTILE_VALUES[case]})
    run.end()
    data = MlflowClient(uri).get_run(run.run_id).data
    stored = (data.params if what == "param" else data.tags)["value"]
    assert stored and len(stored) <= (tracking.MAX_PARAM if what == "param" else tracking.MAX_TAG)


@pytest.mark.parametrize("case", sorted(HOSTILE_KEYS))
def test_hostile_keys_are_stored(store, case):
    uri, eid = store
    run = tracking.start_run(uri, eid, f"keys {case}", {})
    run.log_params({HOSTILE_KEYS[case]: 1})
    run.set_tags({HOSTILE_KEYS[case]: 1})
    run.log_metrics({HOSTILE_KEYS[case]: 1.0}, 0)
    run.end()
    data = MlflowClient(uri).get_run(run.run_id).data
    assert len(data.params) == 1 and len(data.metrics) == 1


@pytest.mark.parametrize("name", ["", " ", "x" * 501, "a\x00b", os.fsdecode(b"exp\xff")])
def test_an_experiment_name_mlflow_cannot_store_is_one_line(tmp_path, name):
    from wganvo.errors import ConfigError

    with pytest.raises(ConfigError, match="tracking.experiment"):
        tracking.init_store(f"sqlite:///{tmp_path / 'mlflow.db'}", name)
    assert not (tmp_path / "mlflow.db").exists()


# ---- crafted, well-formed files with wrong inner types
WRONG = {"none": None, "int": 3, "text": "x", "list": [1, 2], "tensor": torch.zeros(2), "nested": {"a": {"b": 1}}}


def _model_files(tmp: Path) -> dict[str, tuple[Path, object]]:
    from wganvo.config import ModelConfig
    from wganvo.models import Critic, save_pose_model
    from wganvo.models.export import load_gan, load_pose_model, save_gan
    from wganvo.models.generator import Generator
    from wganvo.training.checkpoint import Checkpoint, load_checkpoint, save_checkpoint

    cfg = ModelConfig(width=0.125)
    save_pose_model(tmp / "model.pt", Critic(cfg), cfg, {"fold": "03"})
    save_gan(tmp / "gan.pt", Critic(cfg), Generator(cfg), cfg, {"fold": "03"})
    state = {"critic": {k: v.clone() for k, v in Critic(cfg).state_dict().items()}}
    ckpt = save_checkpoint(
        tmp / "ckpt",
        Checkpoint(step=1, models=state, optimizers={}, rng={"ranks": []}, sampler={}, config={}, identity={}),
    )
    return {
        "pose model": (tmp / "model.pt", load_pose_model),
        "gan": (tmp / "gan.pt", load_gan),
        "checkpoint": (ckpt, load_checkpoint),
    }


FILE_KEYS = {
    "pose model": ["model", "state_dict", "meta", "checksum"],
    "gan": ["model", "critic", "generator", "meta", "checksum"],
    "checkpoint": ["step", "models", "optimizers", "rng", "sampler", "config", "identity", "checksum"],
}
CRAFTED = [(f, k, w) for f, keys in FILE_KEYS.items() for k in keys for w in sorted(WRONG)]


@pytest.fixture(scope="module")
def model_files(tmp_path_factory):
    return _model_files(tmp_path_factory.mktemp("models"))


def _fits(key: str, wrong: str) -> bool:
    """Whether this wrong value happens to be of the right kind for the key (then it is no case)."""
    return (
        (key in ("meta", "config", "identity", "sampler", "rng", "optimizers", "model") and wrong == "nested")
        or (key == "step" and wrong == "int")
        or (key == "checksum" and wrong == "text")
    )


@pytest.mark.parametrize(("kind", "key", "wrong"), CRAFTED)
def test_a_crafted_file_with_a_wrong_inner_type_is_one_line(model_files, tmp_path, kind, key, wrong):
    from wganvo.models.export import tensor_digest

    if _fits(key, wrong):
        pytest.skip("this value is of the key's kind")
    src, load = model_files[kind]
    blob = torch.load(src, weights_only=True)
    blob[key] = WRONG[wrong]
    if key != "checksum":  # a careful forger recomputes the checksum
        tree = {
            "checkpoint": lambda b: {"models": b["models"], "optimizers": b["optimizers"]},
            "gan": lambda b: {"critic": b["critic"], "generator": b["generator"]},
            "pose model": lambda b: b["state_dict"],
        }[kind]
        blob["checksum"] = tensor_digest(tree(blob))
    path = tmp_path / src.name
    torch.save(blob, path)
    with pytest.raises((DataError, TrainingError)) as e:
        load(path)
    assert "\n" not in str(e.value) and str(path) in str(e.value)
