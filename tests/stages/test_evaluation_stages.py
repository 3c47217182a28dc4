"""`wganvo evaluate`, `baselines`, `report` and `infer` on a tiny rendered world, with a real MLflow store."""

from __future__ import annotations

import json

import cv2
import numpy as np
import pytest
import torch
from typer.testing import CliRunner

from stages.cli import app
from tests.evaluation import _plane_world
from wganvo import tracking
from wganvo.config import FeaturesConfig, ModelConfig, PreprocessConfig
from wganvo.data.keypoints import detect_sequence
from wganvo.data.kitti import read_poses
from wganvo.data.mirror import mirror_table
from wganvo.data.preprocess import preprocess_sequence
from wganvo.models import Critic, save_pose_model

SIZE = (480, 160)
CROP = (400, 150)
PARAMS = f"""\
folds: ['03']
data:
  sequences: ['00', '03']
preprocess:
  crop: [{CROP[0]}, {CROP[1]}]
train:
  device: cpu
runs: [wganvo_L_beta]
finetune:
evaluate:
  batch: 8
  timing_frames: 4
  warmup: 1
  throughput_batch: 16
features:
  features: 800
"""


@pytest.fixture(scope="module")
def project(tmp_path_factory):
    """raw/ (two corridor sequences), frames/ (tables and mirrors), a pose model, its MLflow run."""
    root = tmp_path_factory.mktemp("project")
    (root / ".dvc").mkdir()
    (root / "params.yaml").write_text(PARAMS)
    for k, (seq, n) in enumerate((("00", 24), ("03", 40))):  # 03: 109 m, so it has 100 m segments
        poses = _plane_world.s_curve(n, 2.8, 0.012)
        _plane_world.write_sequence(root / "raw", seq, poses, size=SIZE, seed=k)
        table = root / "frames" / f"{seq}.arrow"
        preprocess_sequence(root / "raw", seq, table, PreprocessConfig(crop=CROP, workers=1))
        mirror_table(table, root / "frames" / f"{seq}m.arrow")
    detect_sequence(root / "raw", "03", root / "features/03", FeaturesConfig(features=800, workers=1))
    torch.manual_seed(0)
    model_dir = root / "models" / "finetune" / "03" / "wganvo_L_beta" / "s0"
    save_pose_model(
        model_dir / "model.pt",
        Critic(ModelConfig(width=0.125)),
        ModelConfig(width=0.125),
        {"fold": "03", "run": "wganvo_L_beta", **provenance(root / "frames", ["00", "00m"])},
    )
    uri = f"sqlite:///{root / 'mlflow.db'}"
    experiment = tracking.init_store(uri, "wganvo")
    tags = tracking.run_tags(
        stage="finetune", fold="03", variant="wganvo", loss="L_beta", method="wganvo_L_beta", params_hash="x", root=root
    )
    run = tracking.start_run(uri, experiment, "finetune wganvo_L_beta 03", tags)
    run.log_metrics({"pose_loss": 2.0}, 1)
    run.log_metrics({"pose_loss": 1.0}, 2)
    run.end()
    tracking.write_run_info(model_dir / "mlflow_run.json", run)
    return root, uri


def provenance(folder, names):
    """What finetune's export records of the tables a model trained on (training/scaffold.py `_meta`)."""
    from wganvo.data.frames import open_frames
    from wganvo.data.identity import frame_digests, pack_digests, short, table_identity

    tables = [open_frames(folder / f"{name}.arrow") for name in names]
    digests = np.unique(np.concatenate([frame_digests(t.images) for t in tables]))
    return {"tables": [short(table_identity(t)) for t in tables], "frame_digests": pack_digests(digests)}


def invoke(root, uri, *args):
    env = {"MLFLOW_TRACKING_URI": uri}
    return CliRunner().invoke(app, [*args, "--params", str(root / "params.yaml")], env=env)


def assert_one_line_error(result, *fragments):
    assert result.exit_code == 2, result.output
    errors = [line for line in result.stderr.splitlines() if line.startswith("error:")]
    assert len(errors) == 1, result.stderr
    for fragment in fragments:
        assert fragment in errors[0], errors[0]


def _no_sift(*args, **kwargs):
    raise AssertionError("SIFT created inside the baselines stage (it reads the features tables)")


def test_evaluate_baselines_report_and_mlflow(project, monkeypatch):
    from mlflow.tracking import MlflowClient

    root, uri = project
    model_dir = root / "models/finetune/03/wganvo_L_beta/s0"
    res = invoke(
        root,
        uri,
        "evaluate",
        "--model",
        str(model_dir / "model.pt"),
        "--mlflow-run",
        str(model_dir / "mlflow_run.json"),
        "--frames",
        str(root / "frames/03.arrow"),
        "--fold",
        "03",
        "--run",
        "wganvo_L_beta",
        "--seed",
        "0",
        "--out",
        str(root / "eval/03/wganvo_L_beta/s0"),
    )
    assert res.exit_code == 0, res.output
    out = root / "eval/03/wganvo_L_beta/s0"
    assert read_poses(out / "trajectory.txt").shape == (40, 4, 4)
    metrics = json.loads((out / "metrics.json").read_text())
    info = json.loads((out / "info.json").read_text())
    assert info["fold"] == "03" and info["run"] == "wganvo_L_beta" and metrics["frames"] == 40
    assert _numbers_only(metrics)  # a DVC metric: identifiers went to info.json
    assert (out / "plots/trajectory.png").is_file() and (out / "plots/errors.png").is_file()
    trajectory = np.loadtxt(out / "series/trajectory.csv", delimiter=",", skiprows=1)
    np.testing.assert_allclose(trajectory[:, 1:], read_poses(out / "trajectory.txt")[:, :3, 3])
    assert (out / "series/t_rel_by_length.csv").read_text().startswith("length,t_rel\n100.0,")

    with monkeypatch.context() as patch:  # the baselines stage detects nothing: SIFT cannot even be created
        patch.setattr(cv2, "SIFT_create", _no_sift)
        patch.setattr(cv2.SIFT, "create", _no_sift)
        res = invoke(
            root,
            uri,
            "baselines",
            "--raw",
            str(root / "raw"),
            "--frames",
            str(root / "frames"),
            "--features",
            str(root / "features/03"),
            "--fold",
            "03",
            "--out",
            str(root / "eval/03/baselines"),
        )
        # the patch bites: without the tables the stage detects, and fails here
        detecting = invoke(
            root,
            uri,
            "baselines",
            "--raw",
            str(root / "raw"),
            "--frames",
            str(root / "frames"),
            "--fold",
            "03",
            "--out",
            str(root / "eval/03/detecting"),
            "--no-track",
        )
        assert isinstance(detecting.exception, AssertionError) and "SIFT created" in str(detecting.exception)
    assert res.exit_code == 0, res.output
    bl = json.loads((root / "eval/03/baselines/metrics.json").read_text())
    bl_info = json.loads((root / "eval/03/baselines/info.json").read_text())
    assert _numbers_only(bl)
    assert bl_info["constant_motion"]["training_tables"] == ["00", "00m"]
    assert bl["classical_stereo"]["t_rel"] < 2.0  # metric scale, unaligned
    assert bl_info["classical_mono"]["reported"] == "sim3"
    assert {p.name for p in (root / "eval/03/baselines/series").iterdir()} == {
        "ground_truth.csv",
        "constant_motion.csv",
        "classical_mono.csv",
        "classical_stereo.csv",
    }

    res = invoke(
        root,
        uri,
        "report",
        "--eval",
        str(root / "eval"),
        "--gt",
        str(root / "raw/poses"),
        "--models",
        str(root / "models"),
        "--out",
        str(root / "reports"),
    )
    assert res.exit_code == 0, res.output
    summary = json.loads((root / "reports/summary.json").read_text())
    assert set(summary["folds"]["03"]) == {"wganvo_L_beta", "constant_motion", "classical_mono", "classical_stereo"}
    assert (root / "reports/figures/curves_03.png").is_file()  # from the run's pose_loss history

    client = MlflowClient(tracking_uri=uri)
    training_id = json.loads((model_dir / "mlflow_run.json").read_text())["run_id"]
    finetune = client.get_run(training_id)
    assert "t_rel" not in finetune.data.metrics  # the training run is not written by the evaluation
    experiment = finetune.info.experiment_id
    (evaluation,) = client.search_runs([experiment], "tags.stage = 'evaluate'")
    assert evaluation.info.run_name == "03/wganvo_L_beta/s0/evaluate" and evaluation.data.tags["seed"] == "0"
    assert evaluation.data.tags["training_run_id"] == training_id  # linked, not nested
    assert training_id in evaluation.data.tags["mlflow.note.content"]
    assert (evaluation.data.tags["fold"], evaluation.data.tags["method"]) == ("03", "wganvo_L_beta")
    assert {"t_rel", "r_rel", "sim3.t_rel", "unaligned.ate", "timing.ms_mean"} <= set(evaluation.data.metrics)
    assert evaluation.data.metrics["t_rel"] == pytest.approx(metrics["t_rel"])
    assert "frames" not in evaluation.data.metrics and evaluation.data.params["frames"] == "40"  # an input size
    assert evaluation.info.status == "FINISHED" and evaluation.info.end_time > evaluation.info.start_time
    (dataset,) = evaluation.inputs.dataset_inputs  # the held-out frames table, by content
    assert dataset.dataset.name == "03 frames" and len(dataset.dataset.digest) == 16
    artifacts = {a.path for a in client.list_artifacts(evaluation.info.run_id, "evaluation")}
    assert "evaluation/trajectory.txt" in artifacts and "evaluation/metrics.json" in artifacts
    scored = client.search_runs([experiment], "tags.scored = 'true' and tags.fold = '03'")
    assert sorted(r.info.run_name for r in scored) == [
        "03/classical_mono",
        "03/classical_stereo",
        "03/constant_motion",
        "03/wganvo_L_beta/s0/evaluate",
    ]
    for r in scored:
        assert "t_rel" in r.data.metrics and r.info.status == "FINISHED" and "mlflow.parentRunId" not in r.data.tags
        assert r.info.end_time - r.info.start_time > 100  # ms: opened when the stage started
    (summary_run,) = client.search_runs([experiment], "tags.stage = 'report'")
    names = {a.path for a in client.list_artifacts(summary_run.info.run_id, "report")}
    assert {"report/report.html", "report/report.md", "report/summary.json"} <= names


def test_evaluate_refuses_another_folds_frames(project):
    root, uri = project
    model_dir = root / "models/finetune/03/wganvo_L_beta/s0"
    res = invoke(
        root,
        uri,
        "evaluate",
        "--model",
        str(model_dir / "model.pt"),
        "--frames",
        str(root / "frames/00.arrow"),
        "--fold",
        "03",
        "--run",
        "wganvo_L_beta",
        "--out",
        str(root / "eval/bad"),
    )
    assert_one_line_error(res, "frames/00.arrow", "sequence 00", "--fold is 03")
    assert not (root / "eval/bad").exists()


@pytest.mark.parametrize("how", ["mislabelled", "same bytes"])
def test_evaluate_refuses_a_model_that_saw_the_held_out_sequence(project, tmp_path, how):
    """A fold-03 model whose training tables (as its file records them) held sequence 03, under
    another name or as a copy of the very bytes scored: its score would measure training data."""
    from wganvo.data.frames import open_frames
    from wganvo.data.identity import short, table_identity

    root, uri = project
    identity = short(table_identity(open_frames(root / "frames/03.arrow")))
    if how == "mislabelled":
        identity = {**identity, "name": "01 frames", "sha256": "0" * 64}  # named 01, metadata says 03
    else:
        identity = {**identity, "name": "01 frames", "sequence": "01"}  # relabelled, same bytes
    save_pose_model(
        tmp_path / "leaky.pt",
        Critic(ModelConfig(width=0.125)),
        ModelConfig(width=0.125),
        {"fold": "03", "run": "wganvo_L_beta", "tables": [identity], "frame_digests": ""},
    )
    frames = str(root / "frames/03.arrow")
    res = invoke(
        root,
        uri,
        "evaluate",
        "--model",
        str(tmp_path / "leaky.pt"),
        "--frames",
        frames,
        "--fold",
        "03",
        "--run",
        "wganvo_L_beta",
        "--out",
        str(tmp_path / "eval"),
    )
    assert_one_line_error(res, "leaky.pt: trained on 01 frames", "would measure training data")
    assert not (tmp_path / "eval").exists()


def test_infer_on_a_folder_and_a_video(project, tmp_path):
    root, uri = project
    model = root / "models/finetune/03/wganvo_L_beta/s0/model.pt"
    crop = ["--crop", str(CROP[0]), str(CROP[1])]
    frames = str(root / "raw/sequences/03/image_0")
    plot = ["--plot", str(tmp_path / "a.png")]
    res = CliRunner().invoke(
        app, ["infer", "--model", str(model), "--images", frames, "--out", str(tmp_path / "a.txt"), *plot, *crop]
    )
    assert res.exit_code == 0, res.output
    assert "frames/s" in res.stdout
    folder_poses = read_poses(tmp_path / "a.txt")
    assert folder_poses.shape == (40, 4, 4)
    assert (tmp_path / "a.png").read_bytes()[:4] == b"\x89PNG"

    # The same frames as a lossless video give the same trajectory: preprocessing is shared.
    video = tmp_path / "clip.avi"
    writer = cv2.VideoWriter(str(video), cv2.VideoWriter_fourcc(*"FFV1"), 10, SIZE, isColor=True)
    assert writer.isOpened()
    for path in sorted((root / "raw/sequences/03/image_0").glob("*.png")):
        writer.write(cv2.cvtColor(cv2.imread(str(path), cv2.IMREAD_GRAYSCALE), cv2.COLOR_GRAY2BGR))
    writer.release()
    res = CliRunner().invoke(
        app, ["infer", "--model", str(model), "--video", str(video), "--out", str(tmp_path / "b.txt"), *crop]
    )
    assert res.exit_code == 0, res.output
    np.testing.assert_allclose(read_poses(tmp_path / "b.txt"), folder_poses, atol=1e-6)


def test_infer_bad_input(project, tmp_path):
    root, _ = project
    model = root / "models/finetune/03/wganvo_L_beta/s0/model.pt"
    both = CliRunner().invoke(
        app,
        [
            "infer",
            "--model",
            str(model),
            "--images",
            str(tmp_path),
            "--video",
            str(tmp_path / "x.mp4"),
            "--out",
            str(tmp_path / "t.txt"),
        ],
    )
    assert_one_line_error(both, "exactly one of --images")
    big = CliRunner().invoke(
        app,
        [
            "infer",
            "--model",
            str(model),
            "--images",
            str(root / "raw/sequences/03/image_0"),
            "--out",
            str(tmp_path / "t.txt"),
        ],
    )
    assert_one_line_error(big, "crop 500x375", "smaller --crop")
    not_a_model = tmp_path / "junk.pt"
    not_a_model.write_bytes(b"junk")
    junk = CliRunner().invoke(
        app, ["infer", "--model", str(not_a_model), "--images", str(tmp_path), "--out", str(tmp_path / "t.txt")]
    )
    assert_one_line_error(junk, "junk.pt")
    assert not (tmp_path / "t.txt").exists()


def test_infer_on_real_kitti_frames_with_the_default_crop(project, shared_kitti, tmp_path):
    root, _ = project
    model = root / "models/finetune/03/wganvo_L_beta/s0/model.pt"
    frames = tmp_path / "frames"  # the first 5 real frames of 00
    frames.mkdir()
    for src in sorted((shared_kitti / "sequences/00/image_0").glob("*.png"))[:5]:
        (frames / src.name).symlink_to(src)
    res = CliRunner().invoke(
        app, ["infer", "--model", str(model), "--images", str(frames), "--out", str(tmp_path / "k.txt")]
    )
    assert res.exit_code == 0, res.output
    assert read_poses(tmp_path / "k.txt").shape == (5, 4, 4)
    assert "1241x376, crop 500x375 at (370, 0)" in " ".join(res.stderr.split())


def _numbers_only(data) -> bool:
    """Every leaf of a metrics JSON is a number (or null, undefined)."""
    if isinstance(data, dict):
        return all(_numbers_only(v) for v in data.values())
    return data is None or (isinstance(data, int | float) and not isinstance(data, bool))
