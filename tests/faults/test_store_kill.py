"""A SIGKILL while the tracking store is being created (MLflow's schema migrations take seconds)
leaves a store the next stage opens: the database is built aside and renamed into place, and a
half-built one (made the old way, by migrating under the real name) is rebuilt when it holds no
runs, upgraded when it does, never deleted. Real processes, real SIGKILLs, real MLflow."""

from __future__ import annotations

import os
import signal
import sqlite3
import subprocess
import sys
import textwrap
import time
from pathlib import Path

import pytest
from mlflow.tracking import MlflowClient

from wganvo import tracking

ROOT = Path(__file__).resolve().parents[2]

# The child imports MLflow first, says "ready", then creates the store: the kill lands in the
# creation, at `delay` seconds into it.
_NEW = """
import sys
from wganvo import tracking
import mlflow.store.tracking.sqlalchemy_store
print("ready", flush=True)
tracking.init_store(sys.argv[1], "wganvo")
print("done", flush=True)
"""
# What a store looked like when it was migrated under its real name (the behaviour this replaces).
_OLD = """
import sys
from mlflow.store.tracking.sqlalchemy_store import SqlAlchemyStore
print("ready", flush=True)
SqlAlchemyStore(sys.argv[1], "file:///tmp/unused")
print("done", flush=True)
"""


def _kill_during(script: str, uri: str, delay: float) -> bool:
    """Run `script`, SIGKILL it `delay` s after it is ready; True when the kill landed before it was done."""
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    proc = subprocess.Popen(
        [sys.executable, "-c", textwrap.dedent(script), uri], stdout=subprocess.PIPE, env=env, text=True
    )
    assert proc.stdout.readline().strip() == "ready"
    time.sleep(delay)
    proc.send_signal(signal.SIGKILL)
    out = proc.communicate()[0]
    return "done" not in out


def _assert_usable(uri: str) -> None:
    eid = tracking.init_store(uri, "wganvo")
    run = tracking.start_run(uri, eid, "probe", {"fold": "00"})
    run.log_metrics({"x": 1.0}, 0)
    run.end()
    assert MlflowClient(uri).get_run(run.run_id).info.status == "FINISHED"


def _revision(db: Path) -> str | None:
    con = sqlite3.connect(db)
    try:
        return con.execute("SELECT version_num FROM alembic_version").fetchone()[0]
    except sqlite3.OperationalError:
        return None
    finally:
        con.close()


DELAYS = [0.2, 0.8, 1.6, 3.0]


@pytest.mark.slow
@pytest.mark.parametrize("delay", DELAYS)
def test_a_kill_while_the_store_is_created_leaves_no_half_built_store(tmp_path, delay):
    db = tmp_path / "mlflow.db"
    uri = f"sqlite:///{db}"
    killed = _kill_during(_NEW, uri, delay)
    # Either no store under the real name, or a complete one: never a half-migrated mlflow.db.
    if db.exists():
        from mlflow.store.db.utils import _get_latest_schema_revision

        assert _revision(db) == _get_latest_schema_revision(), f"killed={killed}: a half-built store"
    _assert_usable(uri)
    assert not [p.name for p in tmp_path.iterdir() if ".tmp" in p.name], "the killed build's temporary stayed"


@pytest.mark.slow
@pytest.mark.parametrize("delay", DELAYS[:3])
def test_a_store_half_built_the_old_way_is_rebuilt(tmp_path, delay):
    db = tmp_path / "mlflow.db"
    uri = f"sqlite:///{db}"
    _kill_during(_OLD, uri, delay)
    _assert_usable(uri)


@pytest.mark.slow
def test_a_store_with_runs_and_an_old_schema_is_upgraded_not_deleted(tmp_path):
    db = tmp_path / "mlflow.db"
    uri = f"sqlite:///{db}"
    eid = tracking.init_store(uri, "wganvo")
    run = tracking.start_run(uri, eid, "kept", {"fold": "03"})
    run.end()
    from mlflow.store.db.utils import _get_latest_schema_revision

    head = _get_latest_schema_revision()
    con = sqlite3.connect(db)
    con.execute("UPDATE alembic_version SET version_num = ?", ("a1b2c3d4e5f6",))  # unknown to alembic
    con.commit()
    con.close()
    # An unknown revision cannot be upgraded: one line, and the store (with its run) is still there.
    from wganvo.errors import ConfigError

    with pytest.raises(ConfigError, match="holds 1 run"):
        tracking.init_store(uri, "wganvo")
    assert db.exists()
    con = sqlite3.connect(db)
    con.execute("UPDATE alembic_version SET version_num = ?", (head,))
    con.commit()
    con.close()
    assert MlflowClient(uri).get_run(run.run_id).info.run_name == "kept"


def test_a_file_that_is_not_a_database_is_refused_not_replaced(tmp_path):
    db = tmp_path / "mlflow.db"
    db.write_bytes(b"my notes, not a database\n" * 10)
    from wganvo.errors import ConfigError

    with pytest.raises(ConfigError, match="not an SQLite database"):
        tracking.init_store(f"sqlite:///{db}", "wganvo")
    assert db.read_bytes().startswith(b"my notes")
