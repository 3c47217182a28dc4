"""A corrupted byte in each kind of file the pipeline reads: the stage that reads it says so in one
line naming the file, exits non-zero, and writes nothing under its output's name.

Binary files carry checksums (frames and points tables of their data, model files and checkpoints
of their tensors), so a flipped byte in the data is found, not trained or scored on; text files
(calib.txt, times.txt, poses, JSON) are parsed strictly, and PNGs decoded.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
import torch
from typer.testing import CliRunner

from stages.cli import app
from tests.data.kitti_fixture import write_sequence
from wganvo.config import ModelConfig, PreprocessConfig
from wganvo.data.mirror import mirror_table
from wganvo.data.preprocess import preprocess_sequence
from wganvo.models import Critic, Generator, save_gan, save_pose_model
from wganvo.training.checkpoint import Checkpoint, save_checkpoint

PARAMS = """\
folds: ['01']
data:
  sequences: ['00', '01']
preprocess:
  crop: [200, 100]
  workers: 1
features:
  features: 300
  workers: 1
triangulate:
  max_points: 16
  workers: 1
train:
  device: cpu
  batch: 2
model:
  width: 0.125
"""


@pytest.fixture(scope="module")
def project(tmp_path_factory):
    root = tmp_path_factory.mktemp("corrupt")
    (root / "params.yaml").write_text(PARAMS)
    for seq in ("00", "01"):
        write_sequence(root / "raw", seq, n=4, size=(240, 120), seed=int(seq))  # two sequences, two textures
        preprocess_sequence(root / "raw", seq, root / "frames" / f"{seq}.arrow", PreprocessConfig(crop=(200, 100)))
        mirror_table(root / "frames" / f"{seq}.arrow", root / "frames" / f"{seq}m.arrow")
    cfg = ModelConfig(width=0.125)
    torch.manual_seed(0)
    save_pose_model(
        root / "model.pt", Critic(cfg), cfg, {"fold": "01", "run": "only_vo_L_beta", "tables": [], "frame_digests": ""}
    )
    save_gan(root / "gan.pt", Critic(cfg), Generator(cfg), cfg, {"fold": "01"})
    state = {"critic": {k: v.clone() for k, v in Critic(cfg).state_dict().items()}}
    save_checkpoint(
        root / "ckpt", Checkpoint(step=1, models=state, optimizers={}, rng={}, sampler={}, config={}, identity={})
    )
    (root / "mlflow_run.json").write_text(json.dumps({"run_id": "x", "experiment_id": "1", "tracking_uri": "y"}))
    return root


def flip_byte(path: Path, where: float = 0.5) -> None:
    """Invert one byte of `path`, at the fraction `where` of its length."""
    data = bytearray(path.read_bytes())
    data[int(len(data) * where)] ^= 0xFF
    path.write_bytes(bytes(data))


def replace_text(path: Path, old: str, new: str) -> None:
    text = path.read_text()
    assert old in text, (path, old)
    path.write_text(text.replace(old, new, 1))


def run(root: Path, *args: str):
    return CliRunner().invoke(app, [*args, "--params", str(root / "params.yaml")], env={"MLFLOW_TRACKING_URI": ""})


def assert_refused(result, path: Path, out: Path | None = None) -> None:
    assert result.exit_code in (1, 2), result.output
    errors = [line for line in result.stderr.splitlines() if line.startswith("error:")]
    assert len(errors) == 1 and str(path) in errors[0], result.stderr
    assert "Traceback" not in result.output and "weights_only" not in result.output
    if out is not None:
        assert not out.exists()


@pytest.fixture
def copy(project, tmp_path):
    """A private copy of the project, for one corruption."""
    import shutil

    dst = tmp_path / "p"
    shutil.copytree(project, dst, symlinks=True)
    return dst


def _png_middle(path: Path) -> float:
    """The middle of a PNG's image data (its first IDAT chunk), as a fraction of the file."""
    data = path.read_bytes()
    start = data.index(b"IDAT") + 4
    length = int.from_bytes(data[start - 8 : start - 4], "big")
    return (start + length // 2) / len(data)


def test_a_png_frame(copy):
    png = copy / "raw/sequences/00/image_0/000002.png"
    flip_byte(png, _png_middle(png))
    out = copy / "out.arrow"
    assert_refused(run(copy, "preprocess", "--raw", str(copy / "raw"), "--sequence", "00", "--out", str(out)), png, out)


@pytest.mark.parametrize(
    ("name", "old", "new"), [("calib.txt", "P0: ", "P0: x"), ("times.txt", "1.000000e-01", "1.x00000e-01")]
)
def test_calib_and_times(copy, name, old, new):
    path = copy / "raw/sequences/00" / name
    replace_text(path, old, new)
    out = copy / "out.arrow"
    args = ["preprocess", "--raw", str(copy / "raw"), "--sequence", "00", "--out", str(out)]
    if name == "times.txt":  # read by the local source's validation
        out = copy / "linked"
        args = ["download", "--source", "local", "--root", str(copy / "raw"), "--out", str(out)]
    assert_refused(run(copy, *args), path, out)


def test_a_poses_file(copy):
    path = copy / "raw/poses/00.txt"
    text = path.read_text().splitlines()
    text[2] = text[2].replace("0", "o", 1)
    path.write_text("\n".join(text) + "\n")
    out = copy / "out.arrow"
    result = run(copy, "preprocess", "--raw", str(copy / "raw"), "--sequence", "00", "--out", str(out))
    assert_refused(result, path, out)
    assert f"{path}:3:" in result.stderr  # and the line


@pytest.mark.parametrize("table", ["00.arrow", "00m.arrow"])
def test_a_frames_table(copy, table):
    path = copy / "frames" / table
    flip_byte(path, 0.5)  # in the images
    out = copy / "mirrored.arrow"
    assert_refused(run(copy, "mirror", "--frames", str(path), "--out", str(out)), path, out)


def test_a_points_table(copy):
    from wganvo.data.points import open_points, write_points
    from wganvo.errors import DataError

    path = copy / "points.arrow"
    write_points(path, sequence="00", points=[np.random.default_rng(0).normal(size=(50, 3))] * 4)
    flip_byte(path, 0.5)
    with pytest.raises(DataError, match=r"points\.arrow: its content does not match its checksum"):
        open_points(path)


def test_a_pose_model(copy):
    path = copy / "model.pt"
    flip_byte(path, 0.6)  # inside the weights
    out = copy / "eval"
    result = run(
        copy,
        "evaluate",
        "--model",
        str(path),
        "--frames",
        str(copy / "frames/01.arrow"),
        "--fold",
        "01",
        "--run",
        "only_vo_L_beta",
        "--out",
        str(out),
    )
    assert_refused(result, path, out)


def test_a_pretrained_gan(copy):
    path = copy / "gan.pt"
    flip_byte(path, 0.6)
    out = copy / "m" / "model.pt"
    result = run(
        copy,
        "finetune",
        "--fold",
        "01",
        "--run",
        "wganvo_L_beta",
        "--frames",
        str(copy / "frames"),
        "--pretrained",
        str(path),
        "--model",
        str(out),
        "--run-info",
        str(copy / "m/run.json"),
        "--checkpoints",
        str(copy / "m/ck"),
    )
    assert_refused(result, path, out)


def test_a_checkpoint(copy):
    (path,) = (copy / "ckpt").glob("step_*.pt")
    flip_byte(path, 0.6)
    out = copy / "m" / "model.pt"
    result = run(
        copy,
        "finetune",
        "--fold",
        "01",
        "--run",
        "only_vo_L_beta",
        "--frames",
        str(copy / "frames"),
        "--resume",
        str(path),
        "--model",
        str(out),
        "--run-info",
        str(copy / "m/run.json"),
        "--checkpoints",
        str(copy / "m/ck"),
    )
    assert_refused(result, path, out)


def test_a_run_record(copy):
    path = copy / "mlflow_run.json"
    replace_text(path, '"run_id"', '"run_id')
    out = copy / "eval"
    frames = str(copy / "frames/01.arrow")
    result = run(
        copy,
        "evaluate",
        "--model",
        str(copy / "model.pt"),
        "--mlflow-run",
        str(path),
        "--frames",
        frames,
        "--fold",
        "01",
        "--run",
        "only_vo_L_beta",
        "--out",
        str(out),
    )
    assert_refused(result, path, out)


def test_an_evaluation_read_by_the_report(copy):
    run_dir = copy / "eval/01/only_vo_L_beta/s0"
    result = run(
        copy,
        "evaluate",
        "--model",
        str(copy / "model.pt"),
        "--frames",
        str(copy / "frames/01.arrow"),
        "--fold",
        "01",
        "--run",
        "only_vo_L_beta",
        "--out",
        str(run_dir),
    )
    assert result.exit_code == 0, result.output
    result = run(
        copy,
        "baselines",
        "--raw",
        str(copy / "raw"),
        "--frames",
        str(copy / "frames"),
        "--fold",
        "01",
        "--out",
        str(copy / "eval/01/baselines"),
        "--no-track",
    )
    assert result.exit_code == 0, result.output
    (copy / "runs.yaml").write_text(PARAMS + "runs: [only_vo_L_beta]\n")
    report = [
        "report",
        "--eval",
        str(copy / "eval"),
        "--gt",
        str(copy / "raw/poses"),
        "--params",
        str(copy / "runs.yaml"),
        "--no-track",
    ]
    for name in ("metrics.json", "trajectory.txt"):
        path = run_dir / name
        before = path.read_text()
        replace_text(path, "1", "l") if name == "trajectory.txt" else path.write_text(before[:-3])
        out = copy / "reports"
        assert_refused(CliRunner().invoke(app, [*report, "--out", str(out)]), path, out)
        path.write_text(before)
