"""`wganvo gan-quality` on a tiny trained pretrain (with snapshots) and Only-VO model of its fold and seed."""

from __future__ import annotations

import json
from pathlib import Path

import pytest
from mlflow.tracking import MlflowClient

from tests.stages.test_training_stages import PARAMS, finetune_args, wganvo
from tests.training.tiny_world import make_world
from wganvo.models.snapshots import list_snapshots

QUALITY_PARAMS = (
    PARAMS.replace("  samples: 4\n", "  samples: 4\n  snapshot_every: 3\n").replace("iterations: 4", "iterations: 7")
    + "gan_quality:\n  pairs: 24\n  subsets: 3\n  subset_size: 12\n"
)


@pytest.fixture(scope="module")
def trained(tmp_path_factory):
    """(project, env) with models/pretrain/03/s0 (snapshots at 3, 6 and the last step, 7) and the Only-VO
    model of fold 03 seed 0, trained by the stages themselves."""
    root = tmp_path_factory.mktemp("quality")
    make_world(root / "data")
    (root / "params.yaml").write_text(QUALITY_PARAMS)
    import os

    env = {k: v for k, v in os.environ.items() if k not in ("DVC_ROOT", "MLFLOW_TRACKING_URI")}
    env |= {"MLFLOW_TRACKING_URI": f"sqlite:///{root / 'mlflow.db'}", "OMP_NUM_THREADS": "1", "COLUMNS": "300"}
    pre = root / "models/pretrain/03/s0"
    wganvo(
        *("pretrain", "--fold", "03", "--seed", "0", "--frames", "data/frames", "--model", str(pre / "gan.pt")),
        *("--checkpoints", str(pre / "checkpoints"), "--samples", str(pre / "samples.png")),
        *("--snapshots", str(pre / "snapshots"), "--run-info", str(pre / "mlflow_run.json")),
        cwd=root,
        env=env,
    )
    vo = root / "models/finetune/03/only_vo_L_beta/s0"
    wganvo(*finetune_args("only_vo_L_beta", vo, "--seed", "0"), cwd=root, env=env)
    return root, env


def quality_args(root: Path, out: Path, *extra: str, snapshots: Path | None = None) -> list[str]:
    pre = root / "models/pretrain/03/s0"
    return [
        *("gan-quality", "--fold", "03", "--seed", "0", "--frames", "data/frames"),
        *("--snapshots", str(snapshots or pre / "snapshots")),
        *("--yardstick", str(root / "models/finetune/03/only_vo_L_beta/s0/model.pt")),
        *("--out", str(out / "quality.json"), "--curves", str(out / "quality"), "--figure", str(out / "quality.png")),
        *extra,
    ]


def test_quality_of_every_snapshot_into_json_curves_figure_and_the_pretrains_mlflow_run(trained, tmp_path):
    root, env = trained
    pre = root / "models/pretrain/03/s0"
    assert [s for s, _ in list_snapshots(pre / "snapshots")] == [3, 6, 7]
    run_id = json.loads((pre / "mlflow_run.json").read_text())["run_id"]
    args = quality_args(root, tmp_path, "--mlflow-run", str(pre / "mlflow_run.json"))
    proc = wganvo(*args, cwd=root, env=env)
    assert "gan-quality 03 s0: 3 snapshots; step 7: KID" in proc.stderr, proc.stderr
    doc = json.loads((tmp_path / "quality.json").read_text())
    assert sorted(doc["snapshots"], key=int) == ["3", "6", "7"] and doc["last"]["step"] == 7
    assert doc["last"]["kid"] == doc["snapshots"]["7"]["kid"] and doc["last"]["kid_std"] >= 0
    assert doc["sizes"] == {"generated": 24, "real": 24, "features": 768}
    assert doc["last"]["kid"] > 0.1  # 7 generator steps: the samples are not yet the world's
    assert 0 <= doc["last"]["gen_forward_fraction"] <= 1 and doc["labels"]["forward_fraction"] > 0.9
    kid_csv = (tmp_path / "quality/kid.csv").read_text().splitlines()
    assert kid_csv[0] == "step,value" and [r.split(",")[0] for r in kid_csv[1:]] == ["3", "6", "7"]
    import cv2

    png = cv2.imread(str(tmp_path / "quality.png"))
    assert png is not None and png.shape[1] > 400
    client = MlflowClient(env["MLFLOW_TRACKING_URI"])
    run = client.get_run(run_id)
    assert run.info.status == "FINISHED"  # the training's record keeps its status
    history = client.get_metric_history(run_id, "quality/kid")
    assert sorted(m.step for m in history) == [3, 6, 7]
    assert {m.step: m.value for m in history}[7] == pytest.approx(doc["last"]["kid"])
    vo = json.loads((root / "models/finetune/03/only_vo_L_beta/s0/mlflow_run.json").read_text())["run_id"]
    assert run.data.tags["quality.yardstick_run_id"] == vo
    assert run.data.tags["quality.yardstick_run"] == "only_vo_L_beta"
    assert "quality/quality.png" in {a.path for a in client.list_artifacts(run_id, "quality")}
    # the same measurement again (seeded): identical numbers, and no second entry per snapshot
    again = tmp_path / "again"
    wganvo(*quality_args(root, again, "--mlflow-run", str(pre / "mlflow_run.json")), cwd=root, env=env)
    assert json.loads((again / "quality.json").read_text()) == doc
    assert sorted(m.step for m in client.get_metric_history(run_id, "quality/kid")) == [3, 6, 7]


def _one_line(proc, message: str) -> None:
    assert proc.returncode == 2, proc.stderr
    lines = [line for line in proc.stderr.splitlines() if line.strip()]
    assert len(lines) == 1 and message in lines[0], proc.stderr


def test_without_only_vo_in_runs_it_refuses_naming_runs(trained, tmp_path):
    root, env = trained
    (tmp_path / "p.yaml").write_text(QUALITY_PARAMS + "runs: [wganvo_L_beta]\n")
    args = quality_args(root, tmp_path / "out", "--params", str(tmp_path / "p.yaml"))
    proc = wganvo(*args, cwd=root, env=env, check=False)
    _one_line(proc, "error: runs: gan-quality measures on the only_vo_L_beta model")
    assert not (tmp_path / "out").exists()


@pytest.mark.parametrize(
    ("make", "message"),
    [
        (lambda d: None, "no such folder"),
        (lambda d: d.mkdir(), "no generator snapshots"),
        (lambda d: (d.mkdir(), (d / "notes.txt").write_text("x")), "notes.txt is not a generator snapshot"),
        (lambda d: (d.mkdir(), (d / "generator_0000003.pt").write_bytes(b"junk")), "not a model file of this project"),
    ],
)
def test_a_bad_snapshots_folder_is_one_line_and_writes_nothing(trained, tmp_path, make, message):
    root, env = trained
    folder = tmp_path / "snapshots"
    make(folder)
    out = tmp_path / "out"
    proc = wganvo(*quality_args(root, out, snapshots=folder), cwd=root, env=env, check=False)
    _one_line(proc, message)
    assert not out.exists()
