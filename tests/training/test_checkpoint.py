"""Checkpoints: plain-data files (weights_only), atomic and pruned, refused when the config differs."""

from __future__ import annotations

import pytest
import torch

from wganvo.config import ModelConfig
from wganvo.errors import TrainingError
from wganvo.models import Critic
from wganvo.training.checkpoint import (
    Checkpoint,
    capture_rng,
    check_compatible,
    config_differences,
    latest_checkpoint,
    list_checkpoints,
    load_checkpoint,
    restore_rng,
    save_checkpoint,
)


def _ckpt(step: int, critic: torch.nn.Module, identity=None) -> Checkpoint:
    opt = torch.optim.Adam(critic.parameters(), lr=1e-3)
    critic(torch.zeros(1, 2, 96, 128))[0].sum().backward()
    opt.step()
    return Checkpoint(
        step=step,
        models={"critic": critic.state_dict()},
        optimizers={"pose": opt.state_dict()},
        rng={"ranks": [capture_rng()]},
        sampler={"n": 10, "batch_size": 2, "seed": 0, "position": 3},
        config={"model": {"width": 0.125}},
        identity=identity or {"model.width": 0.125, "train.seed": 0},
        extra={"mlflow_run_id": "abc"},
    )


def test_round_trip_weights_only_and_pruning(tmp_path):
    critic = Critic(ModelConfig(width=0.125))
    for step in (2, 4, 6):
        save_checkpoint(tmp_path, _ckpt(step, critic), keep=2)
    assert [s for s, _ in list_checkpoints(tmp_path)] == [4, 6]
    assert latest_checkpoint(tmp_path).name == "step_0000006.pt"
    assert not [p for p in tmp_path.iterdir() if p.name.startswith(".")]  # no temp files left
    torch.load(latest_checkpoint(tmp_path), weights_only=True)  # plain data: loads safely
    ck = load_checkpoint(latest_checkpoint(tmp_path))
    assert ck.step == 6 and ck.sampler["position"] == 3 and ck.extra == {"mlflow_run_id": "abc"}
    fresh = Critic(ModelConfig(width=0.125))
    fresh.load_state_dict(ck.models["critic"])
    for a, b in zip(fresh.state_dict().values(), critic.state_dict().values(), strict=True):
        assert torch.equal(a, b)
    opt = torch.optim.Adam(fresh.parameters(), lr=1e-3)
    opt.load_state_dict(ck.optimizers["pose"])
    assert opt.state_dict()["state"][0]["step"].item() == 1


def test_rng_state_round_trip():
    state = capture_rng()
    a = torch.rand(5)
    restore_rng(state)
    assert torch.equal(torch.rand(5), a)


def test_different_config_names_the_keys(tmp_path):
    critic = Critic(ModelConfig(width=0.125))
    path = save_checkpoint(tmp_path, _ckpt(2, critic))
    ck = load_checkpoint(path)
    check_compatible(path, ck, {"model.width": 0.125, "train.seed": 0})
    with pytest.raises(TrainingError) as e:
        check_compatible(path, ck, {"model.width": 0.25, "train.seed": 0, "train.batch": 8})
    message = str(e.value)
    assert "checkpoint from a different config" in message
    assert "model.width (0.125 -> 0.25)" in message and "train.batch ('<absent>' -> 8)" in message
    assert "train.seed" not in message and "\n" not in message


def test_config_differences_treat_tuples_as_lists():
    assert config_differences({"a": [1, 2]}, {"a": (1, 2)}) == []
    assert config_differences({"a": [1, 2]}, {"a": (1, 3)}) == ["a ([1, 2] -> (1, 3))"]


def test_unreadable_files(tmp_path):
    with pytest.raises(TrainingError, match="no such checkpoint"):
        load_checkpoint(tmp_path / "step_0000001.pt")
    (tmp_path / "junk.pt").write_bytes(b"\x00garbage")
    with pytest.raises(TrainingError, match="not a checkpoint of this project"):
        load_checkpoint(tmp_path / "junk.pt")
    torch.save({"something": 1}, tmp_path / "other.pt")
    with pytest.raises(TrainingError, match="not a wganvo training checkpoint"):
        load_checkpoint(tmp_path / "other.pt")


class _Anything:  # a class in a pickle: what a foreign checkpoint may hold
    pass


def test_a_foreign_pickle_is_refused_in_one_line_without_torchs_advice(tmp_path):
    torch.save({"model": _Anything()}, tmp_path / "foreign.pt")
    with pytest.raises(TrainingError) as e:
        load_checkpoint(tmp_path / "foreign.pt")
    message = str(e.value)
    assert message.startswith(f"{tmp_path / 'foreign.pt'}: not a checkpoint of this project")
    assert "not written by wganvo" in message and "weights_only" not in message and "\n" not in message
