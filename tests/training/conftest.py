"""Fixtures of the training tests: a tiny world on disk and a private MLflow store."""

from __future__ import annotations

from pathlib import Path

import pytest

from tests.training.tiny_world import make_world


@pytest.fixture(scope="session")
def world(tmp_path_factory) -> tuple[Path, Path]:
    """(frames dir, points dir) of sequences 00..03 and their mirrors, 40 frames each."""
    return make_world(tmp_path_factory.mktemp("world"))


@pytest.fixture(scope="session")
def _session_store(tmp_path_factory) -> str:
    from wganvo.tracking import init_store

    uri = f"sqlite:///{tmp_path_factory.mktemp('mlflow') / 'mlflow.db'}"
    init_store(uri, "wganvo")  # MLflow's schema migrations once per session, not per test
    return uri


@pytest.fixture
def store(_session_store, monkeypatch) -> str:
    """The session's SQLite MLflow store, selected through MLFLOW_TRACKING_URI for this test."""
    monkeypatch.setenv("MLFLOW_TRACKING_URI", _session_store)
    monkeypatch.delenv("DVC_ROOT", raising=False)
    return _session_store


@pytest.fixture(scope="session")
def pretrained(world, _session_store, tmp_path_factory) -> Path:
    """gan.pt of the tiny world's pretrain (fold 03, the tiny configs), trained once per session."""
    from tests.training.jobs import tiny_job
    from wganvo.training.scaffold import train

    out = tmp_path_factory.mktemp("pretrained")
    with pytest.MonkeyPatch.context() as mp:
        mp.setenv("MLFLOW_TRACKING_URI", _session_store)
        mp.delenv("DVC_ROOT", raising=False)
        train(tiny_job(world, out, points=False))
    return out / "gan.pt"
