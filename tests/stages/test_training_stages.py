"""The pretrain and finetune commands as DVC runs them: outputs, one-line errors, SIGKILL and resume."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest
import torch

from tests.training.tiny_world import make_world
from wganvo.config import load_params
from wganvo.models import load_gan, load_pose_model

PARAMS = """\
folds: ['03']
data:
  sequences: ['00', '01', '02', '03']
model:
  width: 0.125
  dropout: 0.0
train:
  batch: 8
  device: cpu
pretrain:
  iterations: 4
  checkpoint_every: 2
  log_every: 2
  sample_every: 2
  samples: 4
finetune:
  iterations:
    wganvo_L_beta: 10
    only_vo_L_beta: 10
    simultaneous_L_beta: 60
    wganvo_L_p: 10
  checkpoint_every: 5
  log_every: 5
  sample_every: 20
"""


@pytest.fixture(scope="module")
def project(tmp_path_factory) -> Path:
    root = tmp_path_factory.mktemp("project")
    make_world(root / "data")
    (root / "params.yaml").write_text(PARAMS)
    return root


@pytest.fixture
def env(project, tmp_path) -> dict[str, str]:
    out = {k: v for k, v in os.environ.items() if k not in ("DVC_ROOT", "MLFLOW_TRACKING_URI")}
    out["MLFLOW_TRACKING_URI"] = f"sqlite:///{project / 'mlflow.db'}"
    out["OMP_NUM_THREADS"] = "1"  # the same thread count in every run: bitwise comparable
    out["COLUMNS"] = "300"  # rich wraps at 80 columns without a terminal
    return out


def assert_same_bits(first: dict[str, torch.Tensor], again: dict[str, torch.Tensor]) -> None:
    """Two state dicts of runs of the same seed: the same tensors, bit for bit."""
    assert first.keys() == again.keys()
    for key, tensor in first.items():
        assert torch.equal(tensor, again[key]), f"{key} differs between two runs of the same seed"


def wganvo(*args: str, cwd: Path, env: dict[str, str], check: bool = True) -> subprocess.CompletedProcess:
    proc = subprocess.run(
        [sys.executable, "-m", "stages.cli", *args], cwd=cwd, env=env, capture_output=True, text=True, timeout=300
    )
    if check:
        assert proc.returncode == 0, proc.stderr[-3000:]
    return proc


def finetune_args(run: str, out: Path, *extra: str) -> list[str]:
    return [
        "finetune",
        "--fold",
        "03",
        "--run",
        run,
        "--frames",
        "data/frames",
        "--points",
        "data/points",
        "--model",
        str(out / "model.pt"),
        "--run-info",
        str(out / "mlflow_run.json"),
        "--checkpoints",
        str(out / "checkpoints"),
        *extra,
    ]


def test_pretrain_then_finetune(project, env):
    out = project / "models" / "pretrain" / "03"
    proc = wganvo(
        "pretrain",
        "--fold",
        "03",
        "--frames",
        "data/frames",
        "--model",
        str(out / "gan.pt"),
        "--checkpoints",
        str(out / "checkpoints"),
        "--samples",
        str(out / "samples.png"),
        cwd=project,
        env=env,
    )
    assert "pretrain 03: 4 iterations" in proc.stderr
    assert load_gan(out / "gan.pt")[3]["step"] == 4 and (out / "samples.png").stat().st_size > 0
    ft = project / "models" / "finetune" / "03" / "wganvo_L_p"
    wganvo(*finetune_args("wganvo_L_p", ft, "--pretrained", str(out / "gan.pt")), cwd=project, env=env)
    _, meta = load_pose_model(ft / "model.pt")
    assert meta["run"] == "wganvo_L_p" and meta["fold"] == "03"
    assert (ft / "mlflow_run.json").read_text().count("run_id") == 1
    assert not (project / "mlruns").exists()  # never MLflow's file store


@pytest.mark.slow
def test_sigkill_then_restart_reaches_the_same_weights(project, env, tmp_path):
    run = "simultaneous_L_beta"  # every kind of randomness: noise, interpolation, dropout, batches
    straight = tmp_path / "straight"
    wganvo(*finetune_args(run, straight), cwd=project, env=env)

    killed = tmp_path / "killed"
    proc = subprocess.Popen(
        [sys.executable, "-m", "stages.cli", *finetune_args(run, killed)],
        cwd=project,
        env=env,
        stdout=subprocess.DEVNULL,
        stderr=subprocess.PIPE,
    )
    deadline = time.monotonic() + 240
    while not (killed / "checkpoints" / "step_0000010.pt").exists():
        assert proc.poll() is None, "the run ended before it could be killed"
        assert time.monotonic() < deadline
        time.sleep(0.02)
    proc.send_signal(signal.SIGKILL)
    proc.wait()
    assert proc.returncode == -signal.SIGKILL
    assert not (killed / "model.pt").exists(), "the run finished before the kill: make it longer"

    again = wganvo(*finetune_args(run, killed), cwd=project, env=env)
    assert "resuming from" in again.stderr
    a, _ = load_pose_model(straight / "model.pt")
    b, meta = load_pose_model(killed / "model.pt")
    assert meta["step"] == 60
    for (name, x), y in zip(a.state_dict().items(), b.state_dict().values(), strict=True):
        assert torch.equal(x, y), f"{name} differs after resuming"


@pytest.mark.parametrize(
    ("args", "message"),
    [
        (["--run", "wganvo_L_huber"], "error: --run: unknown loss in run 'wganvo_L_huber'"),
        (["--run", "gan_L_beta"], "error: --run: unknown variant 'gan'"),
        (["--run", "wganvo_L_p", "--no-points"], "uses L_p, which needs triangulated points"),
        (["--run", "only_vo_L_beta", "--params", "big.yaml"], "train.batch = 500 is larger than the training set"),
    ],
)
def test_bad_input_is_one_line_and_exit_2(project, env, tmp_path, args, message):
    (project / "big.yaml").write_text(PARAMS.replace("batch: 8", "batch: 500"))
    run = args[args.index("--run") + 1]
    full = finetune_args(run, tmp_path / "out", "--pretrained", str(tmp_path / "none.pt"))
    if "--no-points" in args:
        i = full.index("--points")
        del full[i : i + 2]
    if "--params" in args:
        full += ["--params", "big.yaml"]
    proc = wganvo(*full, cwd=project, env=env, check=False)
    assert proc.returncode == 2
    lines = [line for line in proc.stderr.splitlines() if line.strip()]
    assert len(lines) == 1 and message in lines[0], proc.stderr
    assert not (tmp_path / "out" / "model.pt").exists()


def test_nan_loss_stops_naming_the_step_and_keeps_the_last_good_checkpoint(project, env, tmp_path):
    # An absurd rotation weight (beyond float32) makes the pose loss infinite.
    text = PARAMS.replace("    only_vo_L_beta: 10", "    only_vo_L_beta: 40")
    text = text.replace("    wganvo_L_p: 10", "    wganvo_L_p: 10\n  beta: 1.0e+39")
    (project / "nan.yaml").write_text(text.replace("checkpoint_every: 5", "checkpoint_every: 1"))
    out = tmp_path / "nan"
    proc = wganvo(*finetune_args("only_vo_L_beta", out, "--params", "nan.yaml"), cwd=project, env=env, check=False)
    assert proc.returncode == 1, proc.stderr
    line = proc.stderr.strip().splitlines()[-1]
    assert line.startswith("error: finetune only_vo_L_beta: ") and " at step " in line, line
    step = int(line.split(" at step ")[1].split(";")[0])
    assert "the last good checkpoint is" in line or step == 1
    kept = sorted(p.name for p in (out / "checkpoints").glob("step_*.pt"))
    assert all(int(name[5:12]) < step for name in kept)
    assert not (out / "model.pt").exists()


@pytest.mark.slow
def test_train_processes_relaunch_under_torchrun_and_repeat_bit_for_bit(project, env, tmp_path):
    """train.processes: 2 runs the stage as two gloo ranks of one thread each; the same seed, the same bits."""
    params = tmp_path / "params.yaml"
    params.write_text(PARAMS.replace("\ntrain:\n", "\ntrain:\n  processes: 2\n"))
    weights = []
    for name in ("first", "again"):
        out = tmp_path / name
        proc = wganvo(
            *finetune_args("simultaneous_L_beta", out, "--iterations", "10", "--params", str(params)),
            cwd=project,
            env=env,
        )
        assert "2 processes of 1 thread" in proc.stderr and "simultaneous_L_beta: 10 iterations" in proc.stderr
        model, meta = load_pose_model(out / "model.pt")
        assert meta["step"] == 10
        weights.append(model.state_dict())
    assert_same_bits(*weights)


@pytest.mark.slow
@pytest.mark.parametrize("threads", ["1", "2"])
def test_the_shipped_speed_switches_repeat_bit_for_bit(project, env, tmp_path, threads):
    """params.yaml ships NHWC convolutions and fused Adam on (docs/performance.md, Both cores in
    training): the same seed and thread count still give the same bits, generator and critic both."""
    shipped = load_params(Path(__file__).resolve().parents[2] / "params.yaml").train
    assert shipped.channels_last and shipped.fused_adam, "the default this test pins has changed"
    params = tmp_path / "params.yaml"
    params.write_text(PARAMS.replace("\ntrain:\n", "\ntrain:\n  channels_last: true\n  fused_adam: true\n"))
    weights = []
    for name in ("first", "again"):
        out = tmp_path / name
        args = finetune_args("simultaneous_L_beta", out, "--iterations", "10", "--params", str(params))
        wganvo(*args, cwd=project, env={**env, "OMP_NUM_THREADS": threads})
        weights.append(load_pose_model(out / "model.pt")[0].state_dict())
    assert_same_bits(*weights)
