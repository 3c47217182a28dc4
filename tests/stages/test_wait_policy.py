"""Every command that loads torch sets the process up first (wganvo.runtime.prepare): OpenMP's idle
threads sleep (OMP_WAIT_POLICY=PASSIVE), and with train.portable the MKL / oneDNN pins are set, at
the moment torch starts loading.

Each command runs as `wganvo <cmd> ...` in a process of its own, with a spy on the import system:
when torch's module is about to execute, the spy writes the environment to a file and ends the
process, so each command runs up to the point where torch loads (its inputs are only as real as
that needs; the commands' own tests run them through).
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

from wganvo import runtime

ROOT = Path(__file__).resolve().parents[2]
KEYS = (*runtime.POLICY_KEYS, *runtime.PORTABLE_ENV)

SPY = """
import importlib.machinery, json, os, sys

class TorchSpy:
    def find_spec(self, name, path=None, target=None):
        if name != "torch":
            return None
        spec = importlib.machinery.PathFinder.find_spec(name, path)
        def record(module):
            with open(os.environ["SPY_OUT"], "w") as f:
                json.dump({k: os.environ.get(k) for k in KEYS}, f)
            os._exit(0)
        spec.loader.exec_module = record
        return spec

sys.meta_path.insert(0, TorchSpy())
"""

PARAMS = """\
folds: ['03']
data:
  sequences: ['00', '03']
runs: [wganvo_L_beta]
train:
  device: cpu
  portable: {portable}
"""


def environment_at_torch_import(cwd: Path, body: str, *args: str) -> dict[str, str | None]:
    """Run `body` under the spy with argv `args`, in a clean environment; the environment torch loaded in."""
    env = {k: v for k, v in os.environ.items() if k not in KEYS and k not in ("DVC_ROOT", "MLFLOW_TRACKING_URI")}
    env["PYTHONPATH"] = os.pathsep.join(filter(None, [str(ROOT), env.get("PYTHONPATH")]))
    env["MLFLOW_TRACKING_URI"] = f"sqlite:///{cwd / 'mlflow.db'}"
    env["SPY_OUT"] = str(cwd / "spy.json")
    code = f"KEYS = {KEYS!r}\n{SPY}\n{body}"
    proc = subprocess.run(
        [sys.executable, "-c", code, *args], cwd=cwd, env=env, capture_output=True, text=True, timeout=120
    )
    assert (cwd / "spy.json").is_file(), f"torch never loaded (exit {proc.returncode}): {proc.stderr[-2000:]}"
    return json.loads((cwd / "spy.json").read_text())


WGANVO = 'sys.argv = ["wganvo", *sys.argv[1:]]\nfrom stages.cli import main\nmain()'


def report_inputs(root: Path) -> None:
    """The smallest eval/ and models/ that take `wganvo report` to the pretrained GAN's file (torch)."""
    from wganvo import layout
    from wganvo.evaluation.baselines.sequence import METHODS

    run = root / layout.evaluation_dir(layout.EVAL, "03", "wganvo_L_beta", 0)
    run.mkdir(parents=True)
    for name in ("metrics.json", "info.json"):
        (run / name).write_text("{}")
    (run / "trajectory.txt").write_text("1 0 0 0 0 1 0 0 0 0 1 0\n")
    baselines = root / "eval/03/baselines"
    (baselines / "trajectories").mkdir(parents=True)
    (baselines / "metrics.json").write_text(json.dumps({m: {} for m in METHODS}))
    (baselines / "info.json").write_text("{}")
    for m in METHODS:
        (baselines / "trajectories" / f"{m}.txt").write_text("1 0 0 0 0 1 0 0 0 0 1 0\n")
    gan = root / layout.gan(layout.MODELS, "03", 0)
    gan.parent.mkdir(parents=True)
    gan.write_bytes(b"")


COMMANDS = {
    "pretrain": ["pretrain", "--fold", "03", "--frames", "frames", "--model", "gan.pt", "--checkpoints", "ck"],
    "finetune": [
        "finetune",
        "--fold",
        "03",
        "--run",
        "wganvo_L_beta",
        "--frames",
        "frames",
        "--model",
        "model.pt",
        "--run-info",
        "run.json",
        "--checkpoints",
        "ck",
    ],
    "evaluate": [
        "evaluate",
        "--model",
        "model.pt",
        "--frames",
        "03.arrow",
        "--out",
        "eval",
        "--fold",
        "03",
        "--run",
        "wganvo_L_beta",
    ],
    "cross_evaluate": [
        "evaluate",
        "--model",
        "model.pt",
        "--frames",
        "05.arrow",
        "--out",
        "eval",
        "--fold",
        "03",
        "--run",
        "wganvo_L_beta",
        "--cross",
        "05",
    ],
    "gan_quality": [
        *("gan-quality", "--fold", "03", "--seed", "0", "--frames", "frames", "--snapshots", "snapshots"),
        *("--yardstick", "model.pt", "--out", "quality.json"),
    ],
    "infer": ["infer", "--model", "model.pt", "--out", "trajectory.txt", "--images", "."],
    "report": ["report", "--eval", "eval", "--gt", "poses", "--models", "models", "--out", "reports"],
}
READS_PARAMS = {"pretrain", "finetune", "gan_quality", "evaluate", "cross_evaluate", "report"}
# With train.portable, the pins too: pretrain (finetune shares its set-up, stages/_training.py) and
# evaluate (cross_evaluate is the same command); infer and report read no train section.
CASES = [(command, False) for command in COMMANDS] + [("pretrain", True), ("evaluate", True)]


@pytest.mark.parametrize(("command", "portable"), CASES)
def test_torch_loads_with_sleeping_threads(command, portable, tmp_path):
    text = PARAMS.format(portable=str(portable).lower())
    if command == "gan_quality":  # it measures on the Only-VO model: refused before torch without it in runs
        text = text.replace("runs: [wganvo_L_beta]", "runs: [only_vo_L_beta]")
    (tmp_path / "params.yaml").write_text(text)
    if command == "report":
        report_inputs(tmp_path)
    args = COMMANDS[command] + (["--params", "params.yaml"] if command in READS_PARAMS else [])
    env = environment_at_torch_import(tmp_path, WGANVO, *args)
    assert env["OMP_WAIT_POLICY"] == "PASSIVE" and env["GOMP_SPINCOUNT"] is None
    pins = {k: env[k] for k in runtime.PORTABLE_ENV}
    assert pins == (runtime.PORTABLE_ENV if portable else dict.fromkeys(runtime.PORTABLE_ENV))


def test_the_spy_sees_a_process_that_was_not_prepared(tmp_path):
    env = environment_at_torch_import(tmp_path, "import torch")
    assert env["OMP_WAIT_POLICY"] is None


def test_a_users_own_policy_is_kept(tmp_path):
    body = "os.environ['GOMP_SPINCOUNT'] = '1000'\nfrom wganvo import runtime\nruntime.prepare()\nimport torch"
    env = environment_at_torch_import(tmp_path, body)
    assert env["OMP_WAIT_POLICY"] is None and env["GOMP_SPINCOUNT"] == "1000"
