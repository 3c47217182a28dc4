"""The one place that talks to MLflow.

Store. `tracking_uri()` is `MLFLOW_TRACKING_URI` when set, else the `tracking.uri` param when set,
else `sqlite:///<project root>/mlflow.db` with an absolute path. The project root is DVC's:
`DVC_ROOT`, which DVC sets for every stage command and, for `dvc exp run --queue` / `--temp`
workers running in `<project>/.dvc/tmp/exps/tmpXXXX/`, points at the original project; without it
the nearest folder holding `.dvc/` above the working directory (a copy inside `.dvc/tmp/exps/` maps
back to its project). So every worker writes to one store. The URI is always passed explicitly:
MLflow's own default would switch to the deprecated file store whenever a stray ./mlruns exists.

Artifacts of a SQLite store go to `<store folder>/mlartifacts/` (absolute), never to ./mlruns.

Concurrency. `init_store` creates the database (MLflow runs its schema migrations on first use)
and the experiment under a file lock beside the database, so parallel `dvc repro -s` processes
never race the first migration; afterwards SQLite serialises the writers (writes are retried a
few times when the database is busy). The database is built aside and renamed into place, so a
kill during the migrations (seconds) never leaves a half-built `mlflow.db`; a half-built one from
elsewhere is rebuilt when it holds no runs and upgraded when it does (never deleted).

Runs. `start_run` creates a run (or reopens one by id, to resume), `TrackedRun` logs params,
buffered metrics, images and files, and `write_run_info` leaves `mlflow_run.json` beside a model
so later stages (evaluate) find the run (`read_run_info`).
"""

from __future__ import annotations

import contextlib
import json
import logging
import os
import re
import subprocess
import tempfile
import time
import urllib.parse
import warnings
from collections.abc import Iterator, Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from wganvo.errors import ConfigError, DataError
from wganvo.fsutil import write_json, write_png

DB_NAME = "mlflow.db"
# MLflow 3 opens an experiment on its GenAI overview unless its kind says otherwise: ours holds
# model-training runs, so the UI opens on the runs table.
EXPERIMENT_KIND_TAG, EXPERIMENT_KIND = "mlflow.experimentKind", "custom_model_development"
PARENT_TAG = "mlflow.parentRunId"
ARTIFACTS_DIR = "mlartifacts"
EXPS_TMP = (".dvc", "tmp", "exps")  # where DVC puts the working copies of queued experiments
RUN_INFO_KEYS = ("run_id", "experiment_id", "tracking_uri")


# --------------------------------------------------------------------------------------------
# Where the store lives


def project_root(start: Path | None = None) -> Path:
    """The DVC project root (see the module docstring); `start` defaults to the working directory."""
    env = os.environ.get("DVC_ROOT")
    if env and start is None:
        return Path(env).resolve()
    here = (start or Path.cwd()).resolve()
    for folder in (here, *here.parents):
        if (folder / ".dvc").is_dir():
            parts = folder.parts
            for k in range(len(parts) - len(EXPS_TMP)):
                if parts[k : k + len(EXPS_TMP)] == EXPS_TMP:
                    return Path(*parts[:k])  # an experiment worker's copy: its project
            return folder
    return here


def tracking_uri(project_root_dir: Path | None = None, configured: str = "") -> str:
    """`MLFLOW_TRACKING_URI`, else `configured` (the tracking.uri param), else the project's SQLite store."""
    env = os.environ.get("MLFLOW_TRACKING_URI", "").strip()
    if env:
        return env
    if configured.strip():
        return configured.strip()
    root = (project_root_dir or project_root()).resolve()
    return f"sqlite:///{root / DB_NAME}"


def sqlite_path(uri: str) -> Path | None:
    """The database file of a `sqlite:///...` URI (None for other stores)."""
    if not uri.startswith("sqlite:///"):
        return None
    return Path(uri[len("sqlite:///") :])


def _client(uri: str):
    from mlflow.tracking import MlflowClient

    return MlflowClient(tracking_uri=uri)


def init_store(uri: str, experiment: str) -> str:
    """Create the store (and its schema) and the experiment if needed; return the experiment id.

    Safe under concurrent first use: for a SQLite store the work happens under a file lock
    (`mlflow.db-lock` beside the database), so only one process runs MLflow's migrations.
    """
    if not experiment.strip() or len(experiment) > 500 or _printable(experiment) != experiment:
        raise ConfigError(
            f"tracking.experiment: {mlflow_value(experiment, 80)!r} is not a name MLflow stores "
            "(1 to 500 characters of UTF-8 text, no NUL)"
        )
    db = sqlite_path(uri)
    if db is None:
        return _get_or_create_experiment(uri, experiment, None)
    db = db if db.is_absolute() else Path.cwd() / db  # a relative sqlite path is the working directory's
    if not db.parent.is_dir():
        raise ConfigError(f"tracking store {uri}: folder {db.parent} does not exist")
    from filelock import FileLock

    artifacts = (db.parent / ARTIFACTS_DIR).as_uri()
    with FileLock(str(db) + "-lock", timeout=600):
        _ensure_sqlite_store(db, uri, artifacts)
        return _get_or_create_experiment(uri, experiment, artifacts)


def _schema_state(db: Path) -> tuple[str | None, int]:
    """(alembic revision or None, number of runs) of an SQLite store, read with sqlite3 (no migration)."""
    import sqlite3

    # Read-write: a writer killed mid-transaction left a hot journal, which SQLite rolls back on open.
    con = sqlite3.connect(db)
    try:
        tables = {r[0] for r in con.execute("SELECT name FROM sqlite_master WHERE type='table'")}
        revision = None
        if "alembic_version" in tables:
            row = con.execute("SELECT version_num FROM alembic_version").fetchone()
            revision = row[0] if row else None
        runs = con.execute("SELECT COUNT(*) FROM runs").fetchone()[0] if "runs" in tables else 0
        return revision, int(runs)
    except sqlite3.DatabaseError as e:
        raise ConfigError(f"tracking store {db}: not an SQLite database ({e}); move it away") from None
    finally:
        con.close()


def _build_store(path: Path, artifacts: str) -> None:
    """A fresh store with MLflow's full schema at `path` (the migrations run here, seconds)."""
    from mlflow.store.tracking.sqlalchemy_store import SqlAlchemyStore

    store = SqlAlchemyStore(f"sqlite:///{path}", artifacts)
    store.engine.dispose()  # closes the file before it is renamed


def _ensure_sqlite_store(db: Path, uri: str, artifacts: str) -> None:
    """Make `db` a complete store. Built aside and renamed into place, so a kill during MLflow's
    schema migrations leaves no half-built store under the real name; one left by an older
    version (or another tool) is rebuilt when it holds no runs, upgraded in place when it does
    (a store with runs is never deleted). Called under the store's lock."""
    from mlflow.store.db.utils import _get_latest_schema_revision

    from wganvo.fsutil import remove_stale_temporaries

    logging.getLogger("mlflow.store.db.utils").setLevel(logging.WARNING)
    logging.getLogger("alembic").setLevel(logging.WARNING)
    remove_stale_temporaries(db)  # a build killed earlier (we hold the lock: nobody else builds)
    if db.exists() and db.stat().st_size > 0:
        revision, runs = _schema_state(db)
        if revision == _get_latest_schema_revision():
            return
        if runs:
            _upgrade_store(db, uri, revision, runs)
            return
        # Half-built (a kill during its first migration) and empty: rebuilt below, replacing it.
    tmp = db.parent / f".{db.name}.{os.getpid()}.tmp"
    try:
        _build_store(tmp, artifacts)
        os.replace(tmp, db)
    except BaseException:
        tmp.unlink(missing_ok=True)
        raise


def _upgrade_store(db: Path, uri: str, revision: str | None, runs: int) -> None:
    """`mlflow db upgrade` on a store that holds runs but an older (or half-migrated) schema."""
    import sqlalchemy
    from mlflow.store.db.utils import _upgrade_db

    engine = sqlalchemy.create_engine(f"sqlite:///{db}")
    try:
        _upgrade_db(engine)
    except Exception as e:
        raise ConfigError(
            f"tracking store {uri}: holds {runs} run(s) but its schema (revision {revision}) cannot be upgraded "
            f"({type(e).__name__}); back it up and run `mlflow db upgrade {uri}`"
        ) from None
    finally:
        engine.dispose()


def _get_or_create_experiment(uri: str, name: str, artifact_location: str | None) -> str:
    # MLflow announces its migrations at INFO on every fresh store: keep the stage output clean.
    logging.getLogger("mlflow.store.db.utils").setLevel(logging.WARNING)
    logging.getLogger("alembic").setLevel(logging.WARNING)
    client = _client(uri)
    found = client.get_experiment_by_name(name)
    if found is not None:
        if found.lifecycle_stage == "deleted":
            raise ConfigError(
                f"tracking store {uri}: experiment {name!r} is deleted; restore it "
                f"(mlflow experiments restore) or set tracking.experiment to another name"
            )
        if found.tags.get(EXPERIMENT_KIND_TAG) != EXPERIMENT_KIND:  # a store made by an older version
            client.set_experiment_tag(found.experiment_id, EXPERIMENT_KIND_TAG, EXPERIMENT_KIND)
        return found.experiment_id
    return client.create_experiment(
        name, artifact_location=artifact_location, tags={EXPERIMENT_KIND_TAG: EXPERIMENT_KIND}
    )


# --------------------------------------------------------------------------------------------
# Tags


def git_commit(root: Path | None = None) -> str:
    """HEAD's commit in `root` (with '-dirty' when tracked files changed), or 'unknown'."""
    cwd = str(root or Path.cwd())
    try:
        head = subprocess.run(
            ["git", "rev-parse", "HEAD"], cwd=cwd, capture_output=True, text=True, timeout=10, check=True
        ).stdout.strip()
        dirty = subprocess.run(
            ["git", "status", "--porcelain", "--untracked-files=no"],
            cwd=cwd,
            capture_output=True,
            text=True,
            timeout=30,
            check=True,
        ).stdout.strip()
    except (OSError, subprocess.SubprocessError):
        return "unknown"
    return f"{head}-dirty" if dirty else head


def run_name(fold: str, method: str, part: str | None = None, seed: int | None = None) -> str:
    """The one naming scheme of every run: '03/wganvo_L_beta/s0', '03/wganvo_L_beta/s0/evaluate',
    '03/pretrain/s0' (a training seed's runs), '03/classical_mono' (the baselines train nothing)."""
    return f"{fold}/{method}" + (f"/s{int(seed)}" if seed is not None else "") + (f"/{part}" if part else "")


def run_tags(
    *,
    stage: str,
    fold: str,
    variant: str,
    loss: str,
    method: str,
    params_hash: str,
    root: Path | None = None,
    seed: int | None = None,
) -> dict[str, str]:
    """The tags every run carries, for the UI's filters and Group by: stage (pretrain, finetune,
    evaluate, baselines, report), fold, variant, loss and method (the run's name within its fold;
    `variant` is the runs.py variant, the one a pretraining feeds (wganvo), or for the runs without
    one the kind of run: 'baseline', 'report');
    seed, the training seed of a pretrain, finetune or evaluate run (the runs table groups by fold
    and method, and aggregates t_rel over the seeds);
    the git commit and the DVC experiment that produced it ('workspace' for a plain `dvc repro`),
    DVC's stage address, and MLflow's own source tags (the runs table's Source column)."""
    commit = git_commit(root)
    dvc_stage = os.environ.get("DVC_STAGE", stage)
    tags = {
        "stage": stage,
        "fold": fold,
        "variant": variant,
        "loss": loss,
        "method": method,
        **({"seed": str(int(seed))} if seed is not None else {}),
        "git_commit": commit,
        "params_hash": params_hash,
        "dvc_stage": dvc_stage,
        "dvc_exp": os.environ.get("DVC_EXP_NAME") or "workspace",
        "mlflow.source.type": "LOCAL",
        "mlflow.source.name": f"dvc.yaml:{dvc_stage}",
    }
    if commit != "unknown":
        tags["mlflow.source.git.commit"] = commit.removesuffix("-dirty")
    return tags


# --------------------------------------------------------------------------------------------
# Runs


def _retry(fn, *args, attempts: int = 6, **kwargs):
    """Call `fn`, retrying when SQLite says the database is busy (another stage is writing)."""
    for k in range(attempts):
        try:
            return fn(*args, **kwargs)
        except Exception as e:  # MLflow wraps sqlite3.OperationalError in its own exceptions
            if "locked" not in str(e).lower() or k == attempts - 1:
                raise
            time.sleep(0.2 * 2**k)
    return None


class TrackedRun:
    """A handle on one MLflow run; the logger the training loops are given (see training/loop.py).

    Metrics are buffered and written in batches (`flush`, at most every `flush_every` values), so
    logging costs the loop next to nothing.
    """

    def __init__(self, uri: str, run_id: str, experiment_id: str, flush_every: int = 500):
        self.uri = uri
        self.run_id = run_id
        self.experiment_id = experiment_id
        self._client = _client(uri)
        self._metrics: list[Any] = []
        self._flush_every = flush_every

    @property
    def info(self) -> dict[str, str]:
        """What `mlflow_run.json` holds."""
        return {"run_id": self.run_id, "experiment_id": self.experiment_id, "tracking_uri": self.uri}

    def log_params(self, params: Mapping[str, Any]) -> None:
        """Log params (values as text); keys already logged with the same value are skipped (resume)."""
        from mlflow.entities import Param

        existing = self._client.get_run(self.run_id).data.params
        items = [(mlflow_key(k), _param_text(v)) for k, v in params.items()]
        new = [Param(k, v) for k, v in items if k not in existing]
        for k in range(0, len(new), 100):  # MLflow's batch limit for params
            _retry(self._client.log_batch, self.run_id, params=new[k : k + 100])

    def set_tags(self, tags: Mapping[str, Any]) -> None:
        from mlflow.entities import RunTag

        items = [RunTag(mlflow_key(k), mlflow_value(v, MAX_TAG)) for k, v in tags.items()]
        for k in range(0, len(items), 100):
            _retry(self._client.log_batch, self.run_id, tags=items[k : k + 100])

    def log_metrics(self, metrics: Mapping[str, float], step: int) -> None:
        from mlflow.entities import Metric

        now = int(time.time() * 1000)
        self._metrics.extend(Metric(mlflow_key(k), float(v), now, int(step)) for k, v in metrics.items())
        if len(self._metrics) >= self._flush_every:
            self.flush()

    def flush(self) -> None:
        while self._metrics:
            chunk, self._metrics = self._metrics[:1000], self._metrics[1000:]
            _retry(self._client.log_batch, self.run_id, metrics=chunk)

    def log_artifact(self, path: str | os.PathLike[str], artifact_path: str | None = None) -> None:
        _retry(self._client.log_artifact, self.run_id, str(path), artifact_path)

    def log_image(self, image: np.ndarray, artifact_file: str) -> None:
        """An (H, W) or (H, W, 3) uint8 image as a PNG artifact at `artifact_file` ('samples/x.png')."""
        folder, name = os.path.split(artifact_file)
        with tempfile.TemporaryDirectory() as tmp:
            path = Path(tmp) / name
            write_png(path, image)
            self.log_artifact(path, folder or None)

    def log_datasets(self, tables: Sequence[Mapping[str, Any]], context: str) -> None:
        """The tables the run read, as MLflow dataset inputs (the runs table's Dataset column).

        Each table is a `data.identity.table_identity` mapping: its name ('03m frames'), the
        SHA-256 of its bytes (the digest; two runs on different data show different digests), the
        DVC hash (the MD5 DVC records in dvc.lock) and what it holds, as the dataset's profile.
        """
        from mlflow.entities import Dataset, DatasetInput, InputTag

        inputs = []
        for t in tables:
            profile = {k: v for k, v in t.items() if k not in ("name", "path", "sha256")}
            dataset = Dataset(
                name=t["name"],
                digest=t["sha256"][:16],
                source_type="local",
                source=json.dumps({"uri": str(t["path"])}),
                profile=json.dumps(profile),
            )
            inputs.append(DatasetInput(dataset, [InputTag("mlflow.data.context", context)]))
        for k in range(0, len(inputs), 50):
            _retry(self._client.log_inputs, self.run_id, datasets=inputs[k : k + 50])

    @contextlib.contextmanager
    def system_metrics(self, interval: float = 5.0) -> Iterator[None]:
        """Sample CPU, memory (and GPU) use into the run's `system/*` metrics while the block runs."""
        from mlflow.system_metrics.system_metrics_monitor import SystemMetricsMonitor

        logging.getLogger("mlflow.system_metrics").setLevel(logging.WARNING)  # no start/stop chatter
        monitor = SystemMetricsMonitor(self.run_id, sampling_interval=interval, tracking_uri=self.uri)
        monitor.start()
        try:
            yield
        finally:
            monitor.finish()
            # The monitor drops the sample it was collecting when stopped: a run shorter than one
            # interval would have none. One last sample, so every training run has its figures.
            with contextlib.suppress(Exception):
                monitor.collect_metrics()
                monitor.publish_metrics(monitor.aggregate_metrics())
                monitor.mlflow_logger.flush()

    def log_pyfunc_model(
        self, name: str, loader_module: str, data_path: str | os.PathLike[str], signature, requirements: list[str]
    ) -> str:
        """Log `data_path` as an MLflow pyfunc model loaded by `loader_module`; returns its URI.

        Nothing is pickled (the loader module rebuilds the model from the file) and the
        requirements are given, not inferred (inference would import and trace the model in a
        subprocess): about a second.
        """
        import mlflow

        _set_fluent_uri(self.uri)
        with mlflow.start_run(run_id=self.run_id), warnings.catch_warnings():  # the fluent API logs into the active run
            warnings.filterwarnings("ignore", message=".*An input example was not provided")  # the signature says it
            info = mlflow.pyfunc.log_model(
                name=name,
                loader_module=loader_module,
                data_path=str(data_path),
                signature=signature,
                pip_requirements=requirements,
            )
        _retry(self._client.update_run, self.run_id, status="RUNNING")  # the block ended it; end() decides
        return info.model_uri

    def log_model_input(self, model_uri: str) -> None:
        """Link a logged model (`models:/<model id>`) as an input of this run (an evaluation of it)."""
        from mlflow.entities import LoggedModelInput

        if model_uri.startswith("models:/m-"):
            _retry(self._client.log_inputs, self.run_id, models=[LoggedModelInput(model_uri.removeprefix("models:/"))])

    def end(self, status: str = "FINISHED") -> None:
        """Flush and mark the run FINISHED (or FAILED / KILLED)."""
        self.flush()
        _retry(self._client.set_terminated, self.run_id, status)


# MLflow's limits (mlflow.utils.validation): longer or other values make it refuse the whole batch.
MAX_KEY, MAX_PARAM, MAX_TAG = 250, 6000, 8000
_BAD_KEY_CHARS = re.compile(r"[^/\w.\- :]")


def mlflow_key(key: str) -> str:
    """A param, tag or metric key MLflow accepts: its characters (slashes, alphanumerics, _ . - : and
    spaces), no empty or `..` path parts, at most 250 characters; others become '_'."""
    text = _BAD_KEY_CHARS.sub("_", _printable(str(key)))
    parts = [part if part not in ("", ".", "..") else "_" for part in text.split("/")]
    return "/".join(parts)[:MAX_KEY] or "_"


def mlflow_value(value: Any, limit: int) -> str:
    """A param or tag value MLflow stores: valid UTF-8 (a non-UTF-8 path's bytes escaped), no NUL,
    cut to `limit` characters with a note of how much was cut (a path or list that long)."""
    text = _printable(str(value))
    if len(text) > limit:
        note = f"... [{len(text) - limit + 40} more characters]"
        text = text[: limit - len(note)] + note
    return text


def _printable(text: str) -> str:
    return text.encode("utf-8", "backslashreplace").decode("utf-8").replace("\x00", "\\0")


def _param_text(value: Any) -> str:
    if isinstance(value, list | tuple):
        return mlflow_value(json.dumps(list(value)), MAX_PARAM)
    return mlflow_value(value, MAX_PARAM)


def _set_fluent_uri(uri: str) -> None:
    """Point MLflow's fluent API at `uri` without touching the environment: `mlflow.set_tracking_uri`
    also sets MLFLOW_TRACKING_URI, which `tracking_uri` reads as the user's choice, so a second run in
    the same process (or a child it starts) would land in the first one's store."""
    import mlflow

    before = os.environ.get("MLFLOW_TRACKING_URI")
    mlflow.set_tracking_uri(uri)
    if before is None:
        os.environ.pop("MLFLOW_TRACKING_URI", None)
    else:
        os.environ["MLFLOW_TRACKING_URI"] = before


def start_run(
    uri: str,
    experiment_id: str,
    run_name: str,
    tags: Mapping[str, str],
    resume_run_id: str | None = None,
    parent_run_id: str | None = None,
    start_time: int | None = None,
) -> TrackedRun:
    """A new run named `run_name` with `tags` (a child of `parent_run_id` when given), or the run
    `resume_run_id` reopened when it still exists unfinished: a training that was killed continues
    its own run. A finished run is never reopened (a later experiment must not change what an
    earlier one recorded): continuing it starts a new run tagged `continues_run_id`."""
    client = _client(uri)
    tags = {mlflow_key(k): mlflow_value(v, MAX_TAG) for k, v in tags.items()}
    run_name = mlflow_value(run_name, MAX_KEY)
    if resume_run_id:
        try:
            existing = client.get_run(resume_run_id)
        except Exception:  # deleted, or another store: start afresh
            existing = None
        if existing is not None and existing.info.experiment_id == experiment_id:
            if existing.info.status != "FINISHED":
                _retry(client.update_run, resume_run_id, status="RUNNING")
                run = TrackedRun(uri, resume_run_id, experiment_id)
                run.set_tags(tags)
                return run
            tags["continues_run_id"] = resume_run_id
    if parent_run_id:
        tags[PARENT_TAG] = parent_run_id
    created = _retry(client.create_run, experiment_id, tags=tags, run_name=run_name, start_time=start_time)
    return TrackedRun(uri, created.info.run_id, experiment_id)


def ui_url(experiment_id: str, search: str = "", base: str = "http://127.0.0.1:5000") -> str:
    """The MLflow UI's runs table of the experiment (its "Model training" view, not the GenAI
    overview that MLflow 3.18 opens by default), optionally filtered by a search expression."""
    url = f"{base}/#/experiments/{experiment_id}/runs?workflowType=machine_learning"
    return url + (f"&searchFilter={urllib.parse.quote(search)}" if search else "")


def run_exists(uri: str, run_id: str) -> bool:
    """Whether the store holds the run (a model pulled from a DVC remote may name a run of another store)."""
    try:
        _client(uri).get_run(run_id)
    except Exception:
        return False
    return True


def finish_stale_runs(uri: str, experiment_id: str, tags: Mapping[str, str], keep: str | None = None) -> list[str]:
    """Mark FAILED the RUNNING runs with these tags (a stage whose process died left them so), but `keep`."""
    client = _client(uri)
    query = " and ".join(f"tags.{k} = '{v}'" for k, v in tags.items()) + " and attributes.status = 'RUNNING'"
    stale = [r.info.run_id for r in client.search_runs([experiment_id], query) if r.info.run_id != keep]
    for run_id in stale:
        _retry(client.set_terminated, run_id, "FAILED")
    return stale


def metric_curves(uri: str, run_id: str) -> dict[str, tuple[np.ndarray, np.ndarray]]:
    """{metric: (steps, values)} of every metric of the run logged at two or more steps, by step."""
    client = _client(uri)
    out = {}
    for key in sorted(client.get_run(run_id).data.metrics):
        history = client.get_metric_history(run_id, key)
        if len(history) < 2:
            continue
        history = sorted(history, key=lambda m: (m.step, m.timestamp))
        out[key] = (np.array([m.step for m in history], np.int64), np.array([m.value for m in history], np.float64))
    return out


def write_run_info(path: str | os.PathLike[str], run: TrackedRun, model_uri: str | None = None) -> None:
    """`mlflow_run.json`: {"run_id", "experiment_id", "tracking_uri"} and the logged model's "model_uri"."""
    write_json(path, {**run.info, **({"model_uri": model_uri} if model_uri else {})})


def read_run_info(path: str | os.PathLike[str]) -> dict[str, str]:
    """The contents of an `mlflow_run.json`, checked."""
    path = Path(path)
    try:
        info = json.loads(path.read_text())
    except FileNotFoundError:
        raise DataError(f"{path}: no such file (written by the finetune stage)") from None
    except json.JSONDecodeError as e:
        raise DataError(f"{path}:{e.lineno}: not valid JSON ({e.msg})") from None
    missing = [k for k in RUN_INFO_KEYS if not isinstance(info, dict) or not isinstance(info.get(k), str)]
    if missing:
        raise DataError(f"{path}: expected string keys {', '.join(RUN_INFO_KEYS)}; missing {', '.join(missing)}")
    return info
