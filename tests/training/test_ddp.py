"""DDP on the CPU: torchrun with 2 gloo processes trains like one, and its checkpoint resumes alone."""

from __future__ import annotations

import dataclasses
import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import torch
from mlflow.tracking import MlflowClient

from tests.training.jobs import tiny_configs, tiny_job, with_steps
from wganvo.training.scaffold import train

WORKER = Path(__file__).with_name("ddp_worker.py")


@pytest.mark.slow
def test_two_gloo_ranks_agree_learn_and_resume_in_one_process(world, tmp_path, store):
    frames, points = world
    out = tmp_path / "ddp"
    env = {**os.environ, "OMP_NUM_THREADS": "1", "MLFLOW_TRACKING_URI": store}
    cmd = [
        sys.executable,
        "-m",
        "torch.distributed.run",
        "--standalone",
        "--nproc-per-node",
        "2",
        str(WORKER),
        str(frames),
        str(points),
        str(out),
    ]
    proc = subprocess.run(cmd, env=env, capture_output=True, text=True, timeout=600)
    assert proc.returncode == 0, proc.stderr[-3000:]

    # 1. After training, both ranks hold the very same weights (DDP averaged the gradients).
    for name in ("pretrain", "only_vo_L_beta", "simultaneous_L_beta"):
        r0 = torch.load(out / name / "rank0.pt", weights_only=True)
        r1 = torch.load(out / name / "rank1.pt", weights_only=True)
        for module in r0:
            for key, tensor in r0[module].items():
                assert torch.equal(tensor, r1[module][key]), f"{name} {module}.{key} differs between ranks"

    # 2. The pose loss falls (rank 0 logs the mean over both ranks).
    run_id = json.loads((out / "only_vo_L_beta" / "run_id.json").read_text())["run_id"]
    history = sorted(MlflowClient(store).get_metric_history(run_id, "pose_loss"), key=lambda m: m.step)
    losses = [m.value for m in history]
    assert len(losses) == 6 and all(np.isfinite(losses))
    assert np.mean(losses[-2:]) < np.mean(losses[:2])

    # 3. The checkpoint rank 0 wrote (of a run stopped after step 20) resumes in a single process.
    cfg = tiny_configs()
    ft = dataclasses.replace(with_steps(cfg["finetune"], only_vo_L_beta=40), log_every=10, checkpoint_every=20, lr=1e-3)
    assert not (out / "interrupted" / "model.pt").exists()
    info = json.loads((out / "only_vo_L_beta" / "mlflow_run.json").read_text())
    result = train(tiny_job(world, out / "interrupted", "only_vo_L_beta", finetune=ft))
    assert result.resumed_from == 20 and result.step == 40
    assert info["run_id"] == run_id and (out / "interrupted" / "model.pt").exists()
