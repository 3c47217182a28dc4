"""MLflow tracking: where the store is (also from DVC experiment workers), concurrent first use, runs."""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
import textwrap
from pathlib import Path

import numpy as np
import pytest
from mlflow.tracking import MlflowClient

from wganvo import tracking
from wganvo.errors import DataError


@pytest.fixture
def clean_env(monkeypatch):
    monkeypatch.delenv("MLFLOW_TRACKING_URI", raising=False)
    monkeypatch.delenv("DVC_ROOT", raising=False)
    monkeypatch.delenv("DVC_STAGE", raising=False)
    monkeypatch.delenv("DVC_EXP_NAME", raising=False)


def test_uri_precedence(tmp_path, monkeypatch, clean_env):
    (tmp_path / ".dvc").mkdir()
    (tmp_path / "sub" / "deeper").mkdir(parents=True)
    monkeypatch.chdir(tmp_path / "sub" / "deeper")
    assert tracking.tracking_uri() == f"sqlite:///{tmp_path.resolve()}/mlflow.db"  # absolute, at the root
    assert tracking.tracking_uri(configured="http://mlflow:5000") == "http://mlflow:5000"
    monkeypatch.setenv("MLFLOW_TRACKING_URI", "sqlite:////elsewhere/x.db")
    assert tracking.tracking_uri(configured="http://mlflow:5000") == "sqlite:////elsewhere/x.db"


def test_project_root_of_dvc_experiment_copies(tmp_path, monkeypatch, clean_env):
    (tmp_path / ".dvc").mkdir()
    worker = tmp_path / ".dvc" / "tmp" / "exps" / "tmpab12cd"  # dvc exp run --queue / --temp
    (worker / ".dvc").mkdir(parents=True)
    (worker / "stages").mkdir()
    assert tracking.project_root(worker / "stages") == tmp_path.resolve()
    assert tracking.project_root(tmp_path) == tmp_path.resolve()
    monkeypatch.setenv("DVC_ROOT", str(tmp_path))  # what DVC sets for every stage command
    monkeypatch.chdir(worker)
    assert tracking.project_root() == tmp_path.resolve()


@pytest.mark.slow
def test_queued_experiment_worker_writes_to_the_projects_store(tmp_path, clean_env):
    """A real `dvc exp run --temp` (the executor queued experiments use): the stage runs in
    .dvc/tmp/exps/tmpXXXX, and the store it resolves is still the project's."""
    if shutil.which("git") is None:
        pytest.skip("git is needed for DVC experiments")
    repo = tmp_path / "repo"
    repo.mkdir()
    seen = tmp_path / "seen.json"
    probe = textwrap.dedent(f"""
        import json, os
        from wganvo.tracking import tracking_uri
        json.dump({{"uri": tracking_uri(), "cwd": os.getcwd()}}, open({str(seen)!r}, "w"))
        open("out.txt", "w").write("ok")
    """)
    (repo / "probe.py").write_text(probe)
    (repo / "dvc.yaml").write_text(
        f"stages:\n  probe:\n    cmd: {sys.executable} probe.py\n    deps: [probe.py]\n    outs: [out.txt]\n"
    )
    env = {k: v for k, v in os.environ.items() if not k.startswith(("DVC_", "MLFLOW_"))}
    env.update(
        GIT_AUTHOR_NAME="t",
        GIT_AUTHOR_EMAIL="t@t",
        GIT_COMMITTER_NAME="t",
        GIT_COMMITTER_EMAIL="t@t",
        DVC_NO_ANALYTICS="1",
    )
    dvc = str(Path(sys.executable).with_name("dvc"))

    def run(*cmd):
        subprocess.run(cmd, cwd=repo, env=env, check=True, capture_output=True, text=True, timeout=300)

    run("git", "init", "-q")
    run(dvc, "init", "-q")
    run("git", "add", "-A")
    run("git", "commit", "-qm", "init")
    run(dvc, "exp", "run", "--temp")
    got = json.loads(seen.read_text())
    assert "/.dvc/tmp/exps/" in got["cwd"]  # it really ran in a worker's copy
    assert got["uri"] == f"sqlite:///{repo.resolve()}/mlflow.db"


def test_concurrent_first_use_creates_one_store(tmp_path):
    uri = f"sqlite:///{tmp_path / 'mlflow.db'}"
    code = "import sys; from wganvo.tracking import init_store; print(init_store(sys.argv[1], 'wganvo'))"
    procs = [
        subprocess.Popen([sys.executable, "-c", code, uri], stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
        for _ in range(4)
    ]
    outs = [p.communicate(timeout=300) for p in procs]
    assert all(p.returncode == 0 for p in procs), [e for _, e in outs]
    ids = {o.strip().splitlines()[-1] for o, _ in outs}
    assert len(ids) == 1
    client = MlflowClient(uri)
    assert [e.name for e in client.search_experiments()].count("wganvo") == 1
    exp = client.get_experiment_by_name("wganvo")
    assert exp.artifact_location == (tmp_path / "mlartifacts").as_uri()


def test_a_run_logs_params_metrics_images_and_can_be_reopened(tmp_path, monkeypatch, clean_env):
    monkeypatch.chdir(tmp_path)
    uri = f"sqlite:///{tmp_path / 'mlflow.db'}"
    exp = tracking.init_store(uri, "wganvo")
    tags = tracking.run_tags(
        stage="finetune",
        fold="03",
        variant="wganvo",
        loss="L_beta",
        method="wganvo_L_beta",
        params_hash="abc",
        root=tmp_path,
    )
    run = tracking.start_run(uri, exp, "wganvo_L_beta-03", tags)
    run.log_params({"model.width": 0.125, "data.train_tables": ["00", "00m"]})
    run.log_params({"model.width": 0.125, "train.batch": 8})  # already-logged keys are skipped
    for step in range(1, 4):
        run.log_metrics({"pose_loss": 1.0 / step}, step)
    image = (np.arange(20 * 30) % 256).astype(np.uint8).reshape(20, 30)
    run.log_image(image, "samples/step_0000003.png")
    run.end()
    client = MlflowClient(uri)
    got = client.get_run(run.run_id)
    assert got.info.status == "FINISHED"
    assert got.data.params == {"model.width": "0.125", "data.train_tables": '["00", "00m"]', "train.batch": "8"}
    assert got.data.tags["method"] == "wganvo_L_beta" and got.data.tags["fold"] == "03"
    assert got.data.tags["git_commit"] == "unknown"  # tmp_path is no git repository
    assert [m.value for m in client.get_metric_history(run.run_id, "pose_loss")] == [1.0, 0.5, 1.0 / 3]
    local = client.download_artifacts(run.run_id, "samples/step_0000003.png", str(tmp_path / "dl"))
    import cv2

    assert np.array_equal(cv2.imread(local, cv2.IMREAD_GRAYSCALE), image)

    tracking.write_run_info(tmp_path / "m" / "mlflow_run.json", run)
    info = tracking.read_run_info(tmp_path / "m" / "mlflow_run.json")
    assert info == {"run_id": run.run_id, "experiment_id": exp, "tracking_uri": uri}
    again = tracking.TrackedRun(info["tracking_uri"], info["run_id"], info["experiment_id"])
    again.log_metrics({"t_rel": 4.2}, 0)
    again.end()
    assert client.get_run(run.run_id).data.metrics["t_rel"] == 4.2
    # A finished run is never reopened: continuing it is a new run that names it.
    resumed = tracking.start_run(uri, exp, "x", {"stage": "finetune"}, resume_run_id=run.run_id)
    assert resumed.run_id != run.run_id and client.get_run(run.run_id).info.status == "FINISHED"
    assert client.get_run(resumed.run_id).data.tags["continues_run_id"] == run.run_id
    # A run left RUNNING (its process was killed) is reopened by the run that resumes its checkpoint.
    again = tracking.start_run(uri, exp, "x", {"stage": "finetune"}, resume_run_id=resumed.run_id)
    assert again.run_id == resumed.run_id
    fresh = tracking.start_run(uri, exp, "y", {}, resume_run_id="0" * 32)  # unknown id: a new run
    assert fresh.run_id != run.run_id
    assert not (tmp_path / "mlruns").exists()  # never the file store


def test_run_info_errors(tmp_path):
    with pytest.raises(DataError, match="no such file"):
        tracking.read_run_info(tmp_path / "missing.json")
    (tmp_path / "bad.json").write_text('{"run_id": 1}')
    with pytest.raises(DataError, match="missing run_id, experiment_id, tracking_uri"):
        tracking.read_run_info(tmp_path / "bad.json")
    (tmp_path / "junk.json").write_text("{\n oops")
    with pytest.raises(DataError, match="junk.json:2: not valid JSON"):
        tracking.read_run_info(tmp_path / "junk.json")


def test_a_relative_sqlite_uri_is_the_working_directorys(tmp_path, monkeypatch, clean_env):
    monkeypatch.chdir(tmp_path)
    exp = tracking.init_store("sqlite:///rel.db", "wganvo")
    assert (tmp_path / "rel.db").exists()
    location = MlflowClient("sqlite:///rel.db").get_experiment(exp).artifact_location
    assert location == (tmp_path / "mlartifacts").as_uri()


def test_logging_a_model_leaves_the_environment_as_it_was(tmp_path, monkeypatch):
    """mlflow.set_tracking_uri sets MLFLOW_TRACKING_URI; tracking_uri reads that variable as the user's
    choice, so without the restore a second run in one process would land in the first run's store."""
    import os

    from wganvo.tracking import _set_fluent_uri, tracking_uri

    monkeypatch.delenv("MLFLOW_TRACKING_URI", raising=False)
    _set_fluent_uri(f"sqlite:///{tmp_path / 'first.db'}")
    assert "MLFLOW_TRACKING_URI" not in os.environ
    assert tracking_uri(tmp_path / "second") == f"sqlite:///{tmp_path / 'second' / 'mlflow.db'}"
    monkeypatch.setenv("MLFLOW_TRACKING_URI", "sqlite:////users/own.db")
    _set_fluent_uri(f"sqlite:///{tmp_path / 'first.db'}")
    assert os.environ["MLFLOW_TRACKING_URI"] == "sqlite:////users/own.db"
