"""Pretrain and finetune runs on the tiny world: outputs, tracking, resume, folds, bad input."""

from __future__ import annotations

import dataclasses
import json
import os

import numpy as np
import pytest
import torch
from mlflow.tracking import MlflowClient

from tests.training.jobs import tiny_configs, tiny_job, with_steps
from wganvo.config import replace
from wganvo.device import native_bf16
from wganvo.errors import ConfigError, TrainingError
from wganvo.models import load_gan, load_pose_model
from wganvo.training.scaffold import train


def _pretrain(world, tmp_path, name="pre", **over):
    out = tmp_path / name
    return out, train(tiny_job(world, out, points=False, **over))


def _finetune(world, tmp_path, run, name, pretrained=None, notices=None, **over):
    out = tmp_path / name
    job = tiny_job(world, out, run, pretrained=pretrained, **over)
    return out, train(job, notice=None if notices is None else notices.append)


def test_pretrain_writes_the_gan_samples_and_a_tracked_run(world, tmp_path, store):
    out, result = _pretrain(world, tmp_path)
    critic, gen, cfg, meta = load_gan(out / "gan.pt")
    assert meta["fold"] == "03" and meta["step"] == 4
    # The fold leaves out the held-out sequence and its mirror.
    assert meta["train_tables"] == ["00", "00m", "01", "01m", "02", "02m"]
    import cv2

    grid = cv2.imread(str(out / "samples.png"), cv2.IMREAD_GRAYSCALE)
    assert grid is not None and grid.shape[1] > 4 * 2 * 128
    client = MlflowClient(store)
    run = client.get_run(result.run_id)
    assert run.info.status == "FINISHED"
    for tag, value in {"stage": "pretrain", "fold": "03", "variant": "wganvo", "method": "pretrain"}.items():
        assert run.data.tags[tag] == value
    assert {"git_commit", "params_hash", "loss", "dvc_stage"} <= set(run.data.tags)
    assert run.data.params["model.width"] == "0.125" and run.data.params["pretrain.n_critic"] == "5"
    for key in ("critic_loss", "generator_loss", "gradient_penalty", "wasserstein_estimate"):
        history = client.get_metric_history(result.run_id, key)
        assert [m.step for m in history] == [1, 2, 3, 4]
        assert all(np.isfinite(m.value) for m in history)
    artifacts = {a.path for a in client.list_artifacts(result.run_id, "samples")}
    assert {"samples/real.png", "samples/step_0000002.png", "samples/step_0000004.png"} <= artifacts
    assert {a.path for a in client.list_artifacts(result.run_id, "model")} == {"model/gan.pt"}


def test_only_vo_learns_the_pose(world, tmp_path, store):
    # The translation bias starts at the mean motion, so the loss can only fall by reading the images.
    ft = dataclasses.replace(with_steps(tiny_configs()["finetune"], only_vo_L_beta=150), log_every=15, lr=1e-3)
    out, result = _finetune(world, tmp_path, "only_vo_L_beta", "vo", finetune=ft)
    history = MlflowClient(store).get_metric_history(result.run_id, "pose_loss")
    losses = [m.value for m in sorted(history, key=lambda m: m.step)]
    assert len(losses) == 10
    assert losses[-1] < 0.8 * losses[0]
    info = json.loads((out / "mlflow_run.json").read_text())
    assert info == {
        "run_id": result.run_id,
        "experiment_id": info["experiment_id"],
        "tracking_uri": store,
        "model_uri": info["model_uri"],
    }
    # The pose model is an MLflow model: pairs in, poses out, through the project's own loader.
    import mlflow

    pairs = np.random.default_rng(0).integers(0, 256, (3, 2, 96, 128), dtype=np.uint8)
    poses = mlflow.pyfunc.load_model(info["model_uri"]).predict(pairs)
    assert poses.shape == (3, 7) and np.allclose(np.linalg.norm(poses[:, 3:], axis=1), 1, atol=1e-5)
    run = MlflowClient(store).get_run(result.run_id)
    assert run.info.run_name == "03/only_vo_L_beta/s0"
    assert {"system/cpu_utilization_percentage", "system/system_memory_usage_megabytes"} <= set(run.data.metrics)
    names = sorted(d.dataset.name for d in run.inputs.dataset_inputs)
    assert names == sorted(f"{t}{m} frames" for t in ("00", "01", "02") for m in ("", "m"))  # no 03, no 03m
    assert (out / "curves" / "pose_loss.csv").read_text().startswith("step,value\n15,")
    critic, meta = load_pose_model(out / "model.pt")
    assert meta["run"] == "only_vo_L_beta" and meta["variant"] == "only_vo" and meta["step"] == 150


def test_every_variant_runs(world, tmp_path, store, pretrained):
    for run in ("wganvo_L_beta", "wganvo_L_p", "simultaneous_L_beta"):
        out, result = _finetune(world, tmp_path, run, run, pretrained=pretrained)
        _, meta = load_pose_model(out / "model.pt")
        assert meta["run"] == run
        tags = MlflowClient(store).get_run(result.run_id).data.tags
        assert (tags["variant"], tags["loss"], tags["method"], tags["stage"]) == (
            *run.rsplit("_L_", 1)[:1],
            "L_" + run.rsplit("_L_", 1)[1],
            run,
            "finetune",
        )
    client = MlflowClient(store)
    assert client.get_metric_history(result.run_id, "generator_loss")  # adversarial in the same run
    assert client.get_metric_history(result.run_id, "pose_loss")
    assert {a.path for a in client.list_artifacts(result.run_id, "samples")}


def test_photometric_augmentation_trains_other_weights_and_repeats(world, tmp_path, store):
    """finetune.photometric reaches the pose steps (other weights than without it) and, drawn from the
    run's seeded generator, repeats bit for bit."""
    ft = tiny_configs()["finetune"]
    weights = {}
    for name, strength in (("off", 0.0), ("on", 0.5), ("again", 0.5)):
        out, _ = _finetune(world, tmp_path, "only_vo_L_beta", name, finetune=replace(ft, photometric=strength))
        weights[name] = load_pose_model(out / "model.pt")[0].state_dict()
    assert all(torch.equal(a, b) for a, b in zip(weights["on"].values(), weights["again"].values(), strict=True))
    assert not all(torch.equal(a, b) for a, b in zip(weights["on"].values(), weights["off"].values(), strict=True))


def test_wganvo_starts_from_the_pretrained_critic(world, tmp_path, store, pretrained):
    ft = dataclasses.replace(with_steps(tiny_configs()["finetune"], wganvo_L_beta=1), lr=1e-12)
    out, _ = _finetune(world, tmp_path, "wganvo_L_beta", "w", pretrained=pretrained, finetune=ft)
    gan_critic = load_gan(pretrained)[0]
    tuned, _ = load_pose_model(out / "model.pt")
    a, b = gan_critic.trunk[0].weight, tuned.trunk[0].weight
    assert torch.allclose(a, b, atol=1e-6)


class _Stop(Exception):
    pass


def _stop_after(n: int):
    done = [0]

    def progress(k: int) -> None:
        done[0] += k
        if done[0] >= n:
            raise _Stop  # an interruption right after step n (and its checkpoint)

    return progress


def test_interrupted_finetune_resumes_to_the_same_weights(world, tmp_path, store):
    full, _ = _finetune(world, tmp_path, "simultaneous_L_beta", "full")
    job = tiny_job(world, tmp_path / "split", "simultaneous_L_beta")
    with pytest.raises(_Stop):
        train(job, progress=_stop_after(4))  # checkpoint_every = 4
    notices = []
    second = train(job, notice=notices.append)
    assert second.resumed_from == 4 and any("resuming from" in n for n in notices)
    a, _ = load_pose_model(full / "model.pt")
    b, _ = load_pose_model(tmp_path / "split" / "model.pt")
    for (name, x), y in zip(a.state_dict().items(), b.state_dict().values(), strict=True):
        assert torch.equal(x, y), name


def test_a_longer_pretrain_continues_a_shorter_one_exactly(world, tmp_path, store):
    pre = tiny_configs()["pretrain"]
    straight, _ = _pretrain(world, tmp_path, "straight")
    _, short = _pretrain(world, tmp_path, "extended", pretrain=dataclasses.replace(pre, iterations=2))
    _, longer = _pretrain(world, tmp_path, "extended")
    assert longer.resumed_from == 2 and longer.step == 4
    # The finished short run stays as it was; the continuation is a new MLflow run linked to it.
    assert longer.run_id != short.run_id
    client = MlflowClient(store)
    assert client.get_run(longer.run_id).data.tags["continues_run_id"] == short.run_id
    assert [m.step for m in client.get_metric_history(short.run_id, "critic_loss")] == [1, 2]
    a, b = load_gan(straight / "gan.pt"), load_gan(tmp_path / "extended" / "gan.pt")
    for module in (0, 1):
        for (name, x), y in zip(a[module].state_dict().items(), b[module].state_dict().values(), strict=True):
            assert torch.equal(x, y), name


def test_a_finetune_of_another_length_starts_afresh(world, tmp_path, store):
    ft = tiny_configs()["finetune"]
    _finetune(world, tmp_path, "only_vo_L_beta", "vo", finetune=with_steps(ft, only_vo_L_beta=4))
    notices = []
    _, result = _finetune(world, tmp_path, "only_vo_L_beta", "vo", notices=notices)
    assert result.resumed_from == 0  # its lr schedule depends on the length: no resuming
    assert any("schedule.iterations (4 -> 12)" in n for n in notices)


def test_checkpoints_of_another_config_are_replaced_or_refused(world, tmp_path, store):
    out, _ = _finetune(world, tmp_path, "only_vo_L_beta", "vo")
    notices = []
    other = tiny_configs()["finetune"]
    other = dataclasses.replace(other, beta=50.0)
    _finetune(world, tmp_path, "only_vo_L_beta", "vo", finetune=other, notices=notices)
    assert any("of another config replaced (finetune.beta (100.0 -> 50.0))" in n for n in notices)
    with pytest.raises(TrainingError, match=r"checkpoint from a different config: finetune.beta \(50.0 -> 100.0\)"):
        train(tiny_job(world, tmp_path / "x", "only_vo_L_beta", resume=sorted((out / "checkpoints").iterdir())[-1]))


@pytest.mark.parametrize(
    ("run", "over", "pretrained", "message"),
    [
        ("wganvo_L_huber", {}, None, "unknown loss in run 'wganvo_L_huber'"),
        ("gan_L_beta", {}, None, "unknown variant 'gan' in run 'gan_L_beta'"),
        ("wganvo_L_beta", {}, None, "starts from the pretrained GAN: pass --pretrained"),
        ("only_vo_L_beta", {"batch": 1000}, None, r"train.batch = 1000 is larger than .* \(234 pairs\)"),
    ],
)
def test_bad_runs_are_one_line_errors(world, tmp_path, store, run, over, pretrained, message):
    cfg = tiny_configs()
    cfg["train"] = replace(cfg["train"], **over)
    with pytest.raises(ConfigError, match=message):
        _finetune(world, tmp_path, run, "bad", train=cfg["train"])


def test_l_p_without_points_is_refused(world, tmp_path, store):
    with pytest.raises(ConfigError, match="uses L_p, which needs triangulated points"):
        train(tiny_job(world, tmp_path / "lp", "wganvo_L_p", points=False, pretrained=tmp_path / "gan.pt"))


def test_pretrained_gan_of_another_model_is_refused(world, tmp_path, store, pretrained):
    cfg = tiny_configs()
    with pytest.raises(ConfigError, match=r"pretrained with a different model config: model.width \(0.125 -> 0.25\)"):
        _finetune(world, tmp_path, "wganvo_L_beta", "w", pretrained=pretrained, model=replace(cfg["model"], width=0.25))


def test_speed_switches_train_the_same_network(world, tmp_path, store):
    """channels_last, fused Adam (both on by default) and a prefetching thread change nothing but
    the last bits; bf16 autocast trains where the CPU has bf16 instructions (torch.compile works the
    same way but takes ~15 s to compile on the CPU, so it is not run here)."""
    base = tiny_configs()["train"]
    assert base.channels_last and base.fused_adam
    _, plain = _finetune(
        world, tmp_path, "simultaneous_L_beta", "plain", train=replace(base, channels_last=False, fused_adam=False)
    )
    _, fast = _finetune(world, tmp_path, "simultaneous_L_beta", "fast", train=replace(base, prefetch=2))
    assert fast.metrics["pose_loss"] == pytest.approx(plain.metrics["pose_loss"], rel=1e-4)
    if native_bf16(torch.device("cpu")):
        _, half = _finetune(world, tmp_path, "simultaneous_L_beta", "bf16", train=replace(base, bf16=True))
        assert np.isfinite(half.metrics["pose_loss"])


def test_bf16_is_refused_on_a_cpu_without_bf16_instructions(world, tmp_path, store, monkeypatch):
    monkeypatch.setenv("ONEDNN_MAX_CPU_ISA", "AVX512_CORE")  # the kernels oneDNN may use: no bf16
    assert not native_bf16(torch.device("cpu"))
    with pytest.raises(ConfigError, match=r"train.bf16: this CPU has no bf16 instructions"):
        _finetune(world, tmp_path, "only_vo_L_beta", "bf16", train=replace(tiny_configs()["train"], bf16=True))


def test_checkpoints_of_other_data_are_not_resumed(world, tmp_path, store):
    """Same config, re-rendered data (same names, same sizes): the run starts afresh."""
    from tests.training.tiny_world import make_world

    other = make_world(tmp_path / "other", seed=1)
    ft = with_steps(tiny_configs()["finetune"], only_vo_L_beta=4)
    _finetune(world, tmp_path, "only_vo_L_beta", "vo", finetune=ft)
    notices = []
    result = train(tiny_job(other, tmp_path / "vo", "only_vo_L_beta", finetune=ft), notice=notices.append)
    assert result.resumed_from == 0
    assert any("data.fingerprint" in n for n in notices)


def test_deterministic_algorithms_follow_the_switch(world, tmp_path, store, monkeypatch):
    """`train.deterministic` turns on PyTorch's deterministic algorithms (and cuBLAS's fixed workspace)
    for the run, and the same seed still gives the same weights; off, the run leaves them as they were."""
    monkeypatch.delenv("CUBLAS_WORKSPACE_CONFIG", raising=False)
    before = torch.are_deterministic_algorithms_enabled()
    try:
        torch.use_deterministic_algorithms(False)
        base = tiny_configs()["train"]
        _, off = _finetune(world, tmp_path, "only_vo_L_beta", "off", train=replace(base, deterministic=False))
        assert not torch.are_deterministic_algorithms_enabled()
        _, on = _finetune(world, tmp_path, "only_vo_L_beta", "on", train=replace(base, deterministic=True))
        assert torch.are_deterministic_algorithms_enabled() and torch.is_deterministic_algorithms_warn_only_enabled()
        assert os.environ["CUBLAS_WORKSPACE_CONFIG"] == ":4096:8"
        for a, b in zip(
            off.modules["critic"].state_dict().values(), on.modules["critic"].state_dict().values(), strict=True
        ):
            assert torch.equal(a, b)  # the CPU's ops were deterministic already
    finally:
        torch.use_deterministic_algorithms(before, warn_only=True)
