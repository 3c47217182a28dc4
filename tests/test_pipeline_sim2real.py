"""A tiny `dvc repro` of the sim2real profile: `wganvo profile sim2real`, then the synthetic world and the
real slice (../shared/kitti) in one pool, real 00 held out as fold r00, cut to a few frames.

The profile's real.root (../shared/kitti, beside the checkout) is pointed at the slice's absolute path,
since the copy of the repository lies elsewhere; 02 stays labelled (mono: no points), 06 turns
unlabelled (so the GAN's extra frames are seen too). Every data.max_frames-cut sequence is 60 frames.
"""

from __future__ import annotations

import json
import shutil

import pytest

from tests.shared_data import SHARED_KITTI
from tests.test_pipeline import BIN, OVERRIDES, RUNS, commit, copy_repo, dvc, ran_stages, set_params, sh

pytestmark = pytest.mark.slow

FRAMES = 60

SIM2REAL = {
    **{k: v for k, v in OVERRIDES.items() if k != "folds"},
    "data.sequences": ["00", "03"],
    "data.synthetic.frames": FRAMES,
    "data.max_frames": FRAMES,
    "real.root": str(SHARED_KITTI),
    "real.sequences": ["00", "01", "02"],
    "real.unlabelled": ["06"],
}


@pytest.fixture(scope="module")
def project(tmp_path_factory):
    if not SHARED_KITTI.is_dir():
        pytest.skip("../shared/kitti is not present")
    if shutil.which("git") is None:
        pytest.skip("git is needed for DVC")
    project = copy_repo(tmp_path_factory.mktemp("pipeline_sim2real"))
    sh(project, str(BIN / "wganvo"), "profile", "sim2real")
    set_params(project / "params.yaml", SIM2REAL)
    commit(project, "tiny sim2real pipeline")
    repro = dvc(project, "repro", timeout=1800)
    return project, repro.stdout + repro.stderr


def test_the_real_stages_and_the_real_fold_run(project):
    project, out = project
    ran = set(ran_stages(out))
    real = {
        f"{s}@{q}"
        for s in ("real_preprocess", "real_mirror", "real_features", "real_triangulate")
        for q in ("00", "01", "02")
    }
    assert real | {"unlabelled_preprocess@06", "unlabelled_mirror@06", "pretrain@r00-0", "baselines@r00"} <= ran
    assert {f"evaluate@r00-{r}-0" for r in RUNS} <= ran and "report" in ran
    assert not any(s.startswith(("pretrain@0", "pretrain@03")) for s in ran)
    summary = json.loads((project / "reports/summary.json").read_text())
    assert set(summary["folds"]) == {"r00"}
    assert set(summary["folds"]["r00"]) == set(RUNS) | {"constant_motion", "classical_mono", "classical_stereo"}
    info = json.loads((project / "eval/r00/wganvo_L_beta/s0/info.json").read_text())
    assert info["sequence"] == "r00"
    metrics = json.loads((project / "eval/r00/wganvo_L_beta/s0/metrics.json").read_text())
    assert metrics["frames"] == FRAMES
    assert "didn't change" in dvc(project, "repro").stdout  # a second repro trains nothing


def test_the_models_trained_on_both_domains_without_real_00(project):
    import torch

    project, _ = project
    gan = torch.load(project / "models/pretrain/r00/s0/gan.pt", map_location="cpu", weights_only=False)["meta"]
    names = {t["name"].split()[0] for t in gan["tables"]}
    assert names == {"00", "00m", "03", "03m", "r01", "r01m", "r02", "r02m", "r06", "r06m"}
    pose = torch.load(
        project / "models/finetune/r00/only_vo_L_beta/s0/model.pt", map_location="cpu", weights_only=False
    )
    assert {t["name"].split()[0] for t in pose["meta"]["tables"]} == names - {"r06", "r06m"}
