"""evaluate: batched prediction of every pair, accumulation, scoring, timings and outputs."""

from __future__ import annotations

import json

import numpy as np
import pytest
import torch
from torch import nn

from tests.evaluation import _plane_world
from wganvo.config import EvaluateConfig, ModelConfig
from wganvo.data.kitti import read_poses
from wganvo.evaluation.evaluate import evaluate_model, predict_labels, predict_trajectory, write_outputs
from wganvo.geometry.quaternion import pose_to_label
from wganvo.geometry.se3 import accumulate, inverse, relative_poses
from wganvo.models import Critic


def _gt(n: int) -> np.ndarray:
    """A gently turning path at 1.5 m per frame (long enough for 100 m segments when n > 70)."""
    return _plane_world.trajectory(n, speed=1.5, yaw_rate=0.01)


class Oracle(nn.Module):
    """Reads the frame index that `_indexed_images` paints into pixel (0, 0) and returns the true
    relative motion of that pair (or its inverse, the flipped convention)."""

    def __init__(self, gt: np.ndarray, flipped: bool = False):
        super().__init__()
        rel = relative_poses(gt)
        labels = pose_to_label(inverse(rel) if flipped else rel)
        self.register_buffer("labels", torch.from_numpy(labels).float())
        self.calls: list[int] = []

    def forward(self, x, heads="all"):
        assert heads == "pose"
        B, C, H, W = x.shape
        assert C == 2
        i = torch.round((x[:, 0, 0, 0] + 1) * 127.5).long()
        j = torch.round((x[:, 1, 0, 0] + 1) * 127.5).long()
        assert torch.equal(j, i + 1), "frame i must come first"
        self.calls.append(B)
        out = self.labels[i]
        return None, out[:, :3], out[:, 3:]


def _indexed_images(n: int) -> np.ndarray:
    images = np.random.default_rng(0).integers(0, 255, (n, 96, 128), dtype=np.uint8)
    images[:, 0, 0] = np.arange(n)
    return images


def test_every_pair_is_predicted_in_batches_none_dropped():
    n, batch = 37, 8
    gt = _gt(n)
    oracle = Oracle(gt)
    seen = []
    labels = predict_labels(oracle, _indexed_images(n), batch, torch.device("cpu"), progress=seen.append)
    assert labels.shape == (n - 1, 7)
    assert oracle.calls == [8, 8, 8, 8, 4]
    assert sum(seen) == n - 1
    traj = predict_trajectory(oracle, _indexed_images(n), batch, torch.device("cpu"))
    assert traj.shape == (n, 4, 4)
    np.testing.assert_allclose(traj[0], np.eye(4))
    np.testing.assert_allclose(traj, gt, atol=1e-4)


def test_oracle_scores_zero_and_the_flipped_convention_does_not():
    n = 90  # 133 m: one 100 m segment per start frame up to ~20
    gt = _gt(n)
    cfg = EvaluateConfig(batch=16, timing_frames=5, warmup=1, throughput_batch=8)
    good = evaluate_model(Oracle(gt), _indexed_images(n), gt, "03", "oracle", cfg, torch.device("cpu"))
    assert good.score.unaligned.segments > 0
    assert good.score.unaligned.t_rel < 0.01
    assert good.score.unaligned.r_rel < 0.01
    bad = evaluate_model(Oracle(gt, flipped=True), _indexed_images(n), gt, "03", "oracle", cfg, torch.device("cpu"))
    assert bad.score.unaligned.t_rel > 10.0
    assert good.seconds.shape == (5,) and (good.seconds > 0).all()
    assert good.throughput > 0


def test_write_outputs_with_a_real_critic(tmp_path):
    n = 30
    gt = _gt(n)
    torch.manual_seed(0)
    critic = Critic(ModelConfig(width=0.125)).eval()
    cfg = EvaluateConfig(batch=7, timing_frames=3, warmup=1, throughput_batch=4)
    ev = evaluate_model(critic, _indexed_images(n), gt, "07", "wganvo_L_beta", cfg, torch.device("cpu"))
    paths = write_outputs(tmp_path / "eval", ev, extra={"run": "wganvo_L_beta"})
    poses = read_poses(paths["trajectory"])
    assert poses.shape == (n, 4, 4)
    np.testing.assert_allclose(poses[0], np.eye(4), atol=1e-12)
    metrics = json.loads(paths["metrics"].read_text())
    info = json.loads(paths["info"].read_text())
    assert info["sequence"] == "07" and metrics["frames"] == n and info["reported"] == "none"
    # a 43 m path has no 100 m segment: t_rel is undefined and written as null, never NaN
    assert metrics["t_rel"] is None and metrics["unaligned"]["segments"] == 0
    assert metrics["timing"]["ms_mean"] > 0 and metrics["timing"]["throughput_fps"] > 0
    assert info["run"] == "wganvo_L_beta" and info["timing"]["device"] == "cpu"
    timings = json.loads(paths["timings"].read_text())
    assert len(timings["ms_per_frame"]) == 3
    for key in ("trajectory_plot", "errors_plot"):
        assert paths[key].read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert not list(tmp_path.rglob("*.tmp*"))


def test_a_mismatched_ground_truth_is_an_error():
    from wganvo.errors import DataError

    cfg = EvaluateConfig(batch=4, timing_frames=1, warmup=0, throughput_batch=2)
    with pytest.raises(DataError, match="9 poses for 10 frames"):
        evaluate_model(Oracle(_gt(10)), _indexed_images(10), _gt(9), "03", "x", cfg, torch.device("cpu"))
    with pytest.raises(DataError, match="at least 2 frames"):
        predict_labels(Oracle(_gt(2)), _indexed_images(1), 4, torch.device("cpu"))
    assert accumulate(np.zeros((0, 4, 4))).shape == (1, 4, 4)
