"""A tiny `dvc repro` on the real KITTI slice (../shared/kitti) through the `local` source.

The slice has one usable real sequence: 00, 300 left frames of which 0-99 are stereo (about 216 m).
It is the held-out fold; the training sequence is a tiny synthetic render ('03'), whose world uses
KITTI 00-02's calibration and image size, so the two mix in one KITTI folder: `sequences/00` links to
the real 00, `sequences/03` is the render. Every stage runs; the KITTI metric of fold 00 is defined
(300 frames cover segments of 100 and 200 m), and the stereo baseline covers the 100 stereo frames.
The helpers (a copy of the repository in a fresh git repository, params edits, DVC calls) are those
of the synthetic pipeline test.
"""

from __future__ import annotations

import json
import os
import shutil
from pathlib import Path

import pytest

from tests.shared_data import SHARED_KITTI
from tests.test_pipeline import BIN, OVERRIDES, RUNS, commit, copy_repo, dvc, ran_stages, set_params, sh

pytestmark = pytest.mark.slow

SYNTHETIC_FRAMES = 40

REAL = {
    **{k: v for k, v in OVERRIDES.items() if not k.startswith("data.")},
    "data.source": "local",
    "data.sequences": ["00", "03"],
    "folds": ["00"],
    # Cross evaluation on the real slice itself (as a user scores synthetic-trained models on real
    # KITTI): its first 150 frames (110 m, so 100 m segments exist), beside the held-out fold.
    "cross.sequences": ["00"],
    "cross.max_frames": 150,
}


def kitti_folder(root: Path, project: Path) -> Path:
    """A KITTI folder whose 00 links to the real 00 and whose 03 is a synthetic render."""
    synthetic = root / "synthetic"
    sh(
        project,
        str(BIN / "wganvo"),
        "download",
        "--params",
        "params.yaml",
        "--source",
        "synthetic",
        "--sequence",
        "03",
        "--frames",
        str(SYNTHETIC_FRAMES),
        "--out",
        str(synthetic),
    )
    kitti = root / "kitti"
    (kitti / "sequences").mkdir(parents=True)
    (kitti / "poses").mkdir()
    os.symlink(SHARED_KITTI / "sequences/00", kitti / "sequences/00")
    os.symlink(SHARED_KITTI / "poses/00.txt", kitti / "poses/00.txt")
    shutil.move(synthetic / "sequences/03", kitti / "sequences/03")
    shutil.move(synthetic / "poses/03.txt", kitti / "poses/03.txt")
    return kitti


@pytest.fixture(scope="module")
def project(tmp_path_factory):
    if not SHARED_KITTI.is_dir():
        pytest.skip("../shared/kitti is not present")
    if shutil.which("git") is None:
        pytest.skip("git is needed for DVC")
    project = copy_repo(tmp_path_factory.mktemp("pipeline_real"))
    set_params(project / "params.yaml", {"data.synthetic.workers": 2})
    kitti = kitti_folder(tmp_path_factory.mktemp("data"), project)
    set_params(project / "params.yaml", {**REAL, "data.local.root": str(kitti), "cross.root": str(SHARED_KITTI)})
    commit(project, "tiny pipeline on the real KITTI slice")
    repro = dvc(project, "repro", timeout=1500)
    return project, repro.stdout + repro.stderr


def test_every_stage_runs_and_the_report_exists(project):
    project, out = project
    ran = ran_stages(out)
    for stage in (
        "download",
        "preprocess@00",
        "mirror@00",
        "triangulate@00",
        "pretrain@00-0",
        "baselines@00",
        "report",
    ):
        assert stage in ran, (stage, ran)
    assert {f"evaluate@00-{r}-0" for r in RUNS} <= set(ran)
    assert "sequence 00: 300 frames (image_0); image_1 100 frames; cut to the frames present" in " ".join(out.split())
    assert (project / "reports/report.html").is_file() and (project / "reports/report.md").is_file()
    summary = json.loads((project / "reports/summary.json").read_text())
    assert set(summary["folds"]["00"]) == set(RUNS) | {"constant_motion", "classical_mono", "classical_stereo"}


def test_the_kitti_metric_is_defined_on_the_real_fold(project):
    from wganvo.data.kitti import read_poses
    from wganvo.evaluation.kitti_metric import trajectory_distances

    project, _ = project
    gt = read_poses(project / "data/raw/poses/00.txt")
    assert len(gt) == 300 and 200.0 < trajectory_distances(gt)[-1] < 300.0  # segments of 100 and 200 m
    summary = json.loads((project / "reports/summary.json").read_text())["folds"]["00"]
    for name in (*RUNS, "constant_motion", "classical_mono"):
        assert summary[name]["t_rel"] is not None and summary[name]["r_rel"] is not None, (name, summary[name])
    metrics = json.loads((project / "eval/00/wganvo_L_beta/s0/metrics.json").read_text())
    assert metrics["frames"] == 300 and metrics["unaligned"]["segments"] > 10
    # the stereo baseline covers the stereo frames only: 0-99, about 84 m, too short for a 100 m segment
    stereo = json.loads((project / "eval/00/baselines/metrics.json").read_text())["classical_stereo"]
    assert stereo["counts"]["frames"] == stereo["frames"] == 100 and stereo["t_rel"] is None
    points = project / "data/points/00.arrow"
    from wganvo.data.points import open_points

    counts = open_points(points).counts
    assert len(counts) == 300 and (counts[:100] > 0).all() and (counts[100:] == 0).all()


def test_cross_evaluation_scores_every_model_on_the_other_folder(project):
    """`cross.sequences` scores every fold's every model (and the baselines) on another KITTI-layout
    folder, exactly as evaluate does: here the first 150 frames of the real slice."""
    from mlflow.tracking import MlflowClient

    project, out = project
    ran = set(ran_stages(out))
    assert {"cross_data@00", "cross_baselines@00-00"} | {f"cross_evaluate@00-{r}-0-00" for r in RUNS} <= ran
    summary = json.loads((project / "reports/summary.json").read_text())
    cross = summary["cross"]["00"]["00"]  # fold 00's models on cross sequence 00
    assert set(cross) == set(RUNS) | {"constant_motion", "classical_mono", "classical_stereo"}
    assert all(cross[m]["t_rel"] is not None for m in (*RUNS, "constant_motion", "classical_mono"))
    info = json.loads((project / "eval/00/wganvo_L_beta/s0/cross/00/info.json").read_text())
    assert info["cross"] == "00" and info["sequence"] == "00"
    assert len((project / "eval/00/wganvo_L_beta/s0/cross/00/trajectory.txt").read_text().splitlines()) == 150
    report = (project / "reports/report.md").read_text()
    assert "### Cross-domain" in report and "| 00 -> 00 |" in report
    client = MlflowClient(f"sqlite:///{project / 'mlflow.db'}")
    (experiment,) = [e.experiment_id for e in client.search_experiments() if e.name == "wganvo"]
    names = {r.info.run_name for r in client.search_runs([experiment], "tags.scored = 'cross'")}
    assert names == {f"00/{r}/s0/cross-00" for r in RUNS} | {
        f"00/{m}/cross-00" for m in ("constant_motion", "classical_mono", "classical_stereo")
    }
