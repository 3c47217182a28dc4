"""SIGKILL at seeded random points of every stage, then the stage again: its outputs equal those of a
run that was never interrupted (byte for byte; trained weights with torch.equal), nothing of the
interrupted runs is left behind (no temporaries, no MLflow run left RUNNING).

Every stage runs on a tiny project: two synthetic sequences of 10 frames, a few training steps.
"""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
import torch

ROOT = Path(__file__).resolve().parents[2]
KILLS = 2  # random points per stage
PARAMS = """\
folds: ['01']
runs: [only_vo_L_beta, wganvo_L_p]
data:
  sequences: ['00', '01']
  synthetic: {frames: 10, workers: 1}
preprocess: {workers: 1}
features: {features: 300, workers: 1}
triangulate: {max_points: 16, workers: 1}
model: {width: 0.125}
train: {device: cpu, batch: 4, threads: 1}
pretrain: {iterations: 3, checkpoint_every: 1, log_every: 1, sample_every: 0, samples: 2}
finetune:
  iterations: {only_vo_L_beta: 8, wganvo_L_p: 8}
  checkpoint_every: 2
  log_every: 2
  warmup: 2
evaluate: {timing_frames: 2, warmup: 1, throughput_batch: 4}
"""
MODEL = "models/finetune/01/{run}/s0/model.pt"


def stages() -> list[tuple[str, list[str], list[str]]]:
    """(name, command, outputs compared) in pipeline order; the paths are dvc.yaml's."""
    out = [("download", ["download", "--out", "data/raw"], ["data/raw"])]
    for s in ("00", "01"):
        out += [
            (
                f"preprocess@{s}",
                ["preprocess", "--raw", "data/raw", "--sequence", s, "--out", f"data/frames/{s}.arrow"],
                [f"data/frames/{s}.arrow"],
            ),
            (
                f"mirror@{s}",
                ["mirror", "--frames", f"data/frames/{s}.arrow", "--out", f"data/frames/{s}m.arrow"],
                [f"data/frames/{s}m.arrow"],
            ),
            # the features tables hold detection times: compared through triangulate's points
            (f"features@{s}", ["features", "--raw", "data/raw", "--sequence", s, "--out", f"data/features/{s}"], []),
            (
                f"triangulate@{s}",
                [
                    "triangulate",
                    "--raw",
                    "data/raw",
                    "--sequence",
                    s,
                    "--frames",
                    f"data/frames/{s}.arrow",
                    "--features",
                    f"data/features/{s}",
                    "--out",
                    f"data/points/{s}.arrow",
                    "--out-mirrored",
                    f"data/points/{s}m.arrow",
                ],
                [f"data/points/{s}.arrow", f"data/points/{s}m.arrow"],
            ),
        ]
    out.append(
        (
            "pretrain",
            [
                "pretrain",
                "--fold",
                "01",
                "--frames",
                "data/frames",
                "--model",
                "models/pretrain/01/s0/gan.pt",
                "--checkpoints",
                "models/pretrain/01/s0/checkpoints",
            ],
            ["models/pretrain/01/s0/gan.pt"],
        )
    )
    for run in ("only_vo_L_beta", "wganvo_L_p"):
        d = f"models/finetune/01/{run}/s0"
        out.append(
            (
                f"finetune@{run}",
                [
                    "finetune",
                    "--fold",
                    "01",
                    "--run",
                    run,
                    "--frames",
                    "data/frames",
                    "--points",
                    "data/points",
                    "--pretrained",
                    "models/pretrain/01/s0/gan.pt",
                    "--model",
                    f"{d}/model.pt",
                    "--run-info",
                    f"{d}/mlflow_run.json",
                    "--checkpoints",
                    f"{d}/checkpoints",
                    "--curves",
                    f"{d}/curves",
                ],
                [f"{d}/model.pt", f"{d}/curves"],
            )
        )
        out.append(
            (
                f"evaluate@{run}",
                [
                    "evaluate",
                    "--model",
                    f"{d}/model.pt",
                    "--mlflow-run",
                    f"{d}/mlflow_run.json",
                    "--frames",
                    "data/frames/01.arrow",
                    "--fold",
                    "01",
                    "--run",
                    run,
                    "--out",
                    f"eval/01/{run}/s0",
                ],
                [f"eval/01/{run}/s0/{f}" for f in ("trajectory.txt", "info.json", "series")],
            )
        )
    out.append(
        (
            "baselines",
            [
                "baselines",
                "--raw",
                "data/raw",
                "--frames",
                "data/frames",
                "--features",
                "data/features/01",
                "--fold",
                "01",
                "--out",
                "eval/01/baselines",
            ],
            ["eval/01/baselines/trajectories", "eval/01/baselines/series"],
        )
    )
    out.append(
        (
            "report",
            ["report", "--eval", "eval", "--gt", "data/raw/poses", "--models", "models", "--out", "reports"],
            ["reports/summary.json"],
        )
    )
    return out


def _env(project: Path) -> dict[str, str]:
    env = {k: v for k, v in os.environ.items() if not k.startswith(("MLFLOW_", "DVC_"))}
    env.update(MLFLOW_TRACKING_URI=f"sqlite:///{project / 'mlflow.db'}", OMP_NUM_THREADS="1", PYTHONPATH=str(ROOT))
    return env


def _start(project: Path, args: list[str]) -> subprocess.Popen:
    return subprocess.Popen(
        [sys.executable, "-m", "stages.cli", *args, "--params", "params.yaml"],
        cwd=project,
        env=_env(project),
        stdout=subprocess.DEVNULL,
        stderr=subprocess.PIPE,
        text=True,
        start_new_session=True,
    )


def _run(project: Path, args: list[str]) -> float:
    t0 = time.monotonic()
    proc = _start(project, args)
    _, err = proc.communicate(timeout=600)
    assert proc.returncode == 0, f"{args[0]} failed:\n{err}"
    return time.monotonic() - t0


def _new_project(root: Path) -> Path:
    root.mkdir(parents=True)
    (root / ".dvc").mkdir()  # the project root, for the MLflow store's place
    (root / "params.yaml").write_text(PARAMS)
    from wganvo.tracking import init_store

    init_store(f"sqlite:///{root / 'mlflow.db'}", "wganvo")  # MLflow's migrations, once, before any kill
    return root


def _files(path: Path) -> dict[str, bytes]:
    if path.is_file():
        return {"": path.read_bytes()}
    return {str(p.relative_to(path)): p.read_bytes() for p in sorted(path.rglob("*")) if p.is_file()}


def _same(a: Path, b: Path, rel: str) -> None:
    if rel.endswith(".pt"):  # weights, exactly (the file also names its MLflow run, which differs)
        x, y = torch.load(a / rel, weights_only=True), torch.load(b / rel, weights_only=True)
        states = ("state_dict",) if "state_dict" in x else ("critic", "generator")
        for key in states:
            assert x[key].keys() == y[key].keys()
            for name in x[key]:
                assert torch.equal(x[key][name], y[key][name]), (rel, key, name)
        return
    fa, fb = _files(a / rel), _files(b / rel)
    assert fa.keys() == fb.keys(), rel
    for name in fa:
        if rel.startswith("reports") or name.endswith("info.json"):
            da, db = json.loads(fa[name]), json.loads(fb[name])
            if isinstance(da, dict):
                da.pop("timing", None), db.pop("timing", None)  # per-frame times are measured, not computed
            assert da == db, (rel, name)
        else:
            assert fa[name] == fb[name], (rel, name)


@pytest.mark.slow
def test_sigkill_anywhere_then_rerun_gives_the_uninterrupted_outputs(tmp_path):
    reference = _new_project(tmp_path / "reference")
    killed = _new_project(tmp_path / "killed")
    rng = np.random.default_rng(20261215)
    for name, args, outputs in stages():
        seconds = _run(reference, args)
        for _ in range(KILLS):
            proc = _start(killed, args)
            time.sleep(float(rng.uniform(0.3, 1.0)) * seconds)  # anywhere: start-up, work or the final writes
            if proc.poll() is None:
                os.killpg(proc.pid, signal.SIGKILL)
            proc.wait(timeout=60)
        _run(killed, args)
        for rel in outputs:
            _same(reference, killed, rel)
        leftovers = [
            str(p.relative_to(killed)) for p in killed.rglob(".*") if ".tmp" in p.name or p.name.endswith(".old")
        ]
        assert leftovers == [], (name, leftovers)
    from mlflow.tracking import MlflowClient

    client = MlflowClient(f"sqlite:///{killed / 'mlflow.db'}")
    experiment = client.get_experiment_by_name("wganvo").experiment_id
    running = client.search_runs([experiment], "attributes.status = 'RUNNING'")
    assert [r.info.run_name for r in running] == []  # every killed run was marked FAILED or resumed
