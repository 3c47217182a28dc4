"""NaN and infinity never pass as a number: every number the pipeline reads is finite or refused
in one line naming its key, option or file.

The cases are generated: every numeric key of the params schema (walked from the dataclasses,
tuple elements and `finetune.iterations` entries included) with `.nan`, `.inf` and `-.inf`; every
numeric field of every section handed to the library entry points that take one; every number
option of every command; every number of each text reader (pose files, calib.txt, times.txt) and
each table's numbers (frames: K, T_w_c, sizes; points: coordinates).
"""

from __future__ import annotations

import dataclasses
import json
import math
import re
import types
import typing
from pathlib import Path

import numpy as np
import pyarrow as pa
import pytest
import typer
from typer.testing import CliRunner

from stages.cli import app
from wganvo.config import (
    PER_STAGE_KEYS,
    BaselinesConfig,
    EvaluateConfig,
    Params,
    PreprocessConfig,
    TriangulateConfig,
    load_params,
    to_dict,
)
from wganvo.data.frames import open_frames, write_frames
from wganvo.data.kitti import read_calib, read_pose_file, read_times
from wganvo.data.points import open_points, write_points
from wganvo.errors import ConfigError, DataError

NONFINITE = {".nan": math.nan, ".inf": math.inf, "-.inf": -math.inf}


def _numeric_keys(cls: type, prefix: str = "") -> list[tuple[tuple, str]]:
    """(path in to_dict(Params()), key as messages name it) of every number of the schema."""
    out = []
    hints = typing.get_type_hints(cls, include_extras=True)
    defaults = to_dict(cls())
    for f in dataclasses.fields(cls):
        name = f"{prefix}.{f.name}" if prefix else f.name
        tp = hints[f.name]
        base = typing.get_args(tp)[0] if typing.get_origin(tp) is typing.Annotated else tp
        value = defaults[f.name]
        if dataclasses.is_dataclass(base):
            out += [((f.name, *p), k) for p, k in _numeric_keys(base, name)]
        elif isinstance(value, bool):
            continue
        elif isinstance(value, int | float):
            out.append(((f.name,), name))
        elif isinstance(value, list):
            out += [((f.name, i), f"{name}[{i}]") for i, v in enumerate(value) if _number(v)]
        elif isinstance(value, dict):
            out += [((f.name, k), f"{name}.{k}") for k, v in value.items() if _number(v)]
    return out


def _number(v) -> bool:
    return isinstance(v, int | float) and not isinstance(v, bool)


def _file_dict() -> dict:
    """The default params as a params file may hold them: without the keys set per stage (train.seed)."""
    data = to_dict(Params())
    for section, key in PER_STAGE_KEYS:
        data[section].pop(key, None)
    return data


NUMERIC_KEYS = [(p, k) for p, k in _numeric_keys(Params) if tuple(p[:2]) not in PER_STAGE_KEYS]


def test_the_walk_finds_the_schema_numbers():
    keys = {k for _, k in NUMERIC_KEYS}
    # one of each kind: a float, an int, a tuple element, a run's iterations, a nested section's key
    assert {
        "finetune.lr",
        "train.batch",
        "pretrain.betas[1]",
        "finetune.iterations.wganvo_L_p",
        "data.synthetic.gain",
        "preprocess.crop[0]",
        "pretrain.snapshot_every",
        "gan_quality.pairs",
    } <= keys
    assert len(keys) > 60


def _params_text(path: tuple, token: str) -> str:
    """The default params as YAML (JSON flow style, which YAML 1.2 reads) with one value replaced by `token`."""
    data = _file_dict()
    node = data
    for p in path[:-1]:
        node = node[p]
    node[path[-1]] = "@@VALUE@@"
    return json.dumps(data).replace('"@@VALUE@@"', token)


@pytest.mark.parametrize("token", sorted(NONFINITE))
@pytest.mark.parametrize(("path", "key"), NUMERIC_KEYS, ids=[k for _, k in NUMERIC_KEYS])
def test_every_numeric_param_refuses_nonfinite(tmp_path, path, key, token):
    params = tmp_path / "params.yaml"
    params.write_text(_params_text(path, token))
    with pytest.raises(ConfigError) as e:
        load_params(params)
    message = str(e.value)
    assert f"{params}: {key}:" in message and "\n" not in message


def test_the_unchanged_defaults_load(tmp_path):
    params = tmp_path / "params.yaml"
    params.write_text(_params_text(("report", "title"), '"t"'))
    assert load_params(params).report.title == "t"


# --------------------------------------------------------------------------------------------
# Library entry points validate a section built in code as the loader validates a file.


def _entry_points():
    from wganvo.config import FeaturesConfig
    from wganvo.data.features import DetectOptions
    from wganvo.data.keypoints import detect_sequence
    from wganvo.data.preprocess import preprocess_sequence
    from wganvo.data.triangulate import triangulate_sequence
    from wganvo.evaluation.baselines.fold import run_fold_baselines
    from wganvo.evaluation.evaluate import evaluate_model

    missing = Path("/nonexistent")
    return {
        "preprocess": (PreprocessConfig, lambda cfg: preprocess_sequence(missing, "00", missing / "o.arrow", cfg)),
        "triangulate": (
            TriangulateConfig,
            lambda cfg: triangulate_sequence(missing, "00", missing, missing, missing / "a", missing / "b", cfg),
        ),
        "baselines": (
            BaselinesConfig,
            lambda cfg: run_fold_baselines(missing, missing, ["00", "01"], "00", cfg, DetectOptions(2000, True)),
        ),
        "features": (FeaturesConfig, lambda cfg: detect_sequence(missing, "00", missing / "f", cfg)),
        "evaluate": (
            EvaluateConfig,
            lambda cfg: evaluate_model(None, np.zeros((2, 96, 128)), np.zeros((2, 4, 4)), "00", "m", cfg, "cpu"),
        ),
    }


def _section_cases():
    cases = []
    for section, (cls, _) in _entry_points().items():
        for f in dataclasses.fields(cls):
            default = getattr(cls(), f.name)
            if _number(default):
                cases += [(section, f.name, None, v) for v in NONFINITE]
            elif isinstance(default, tuple) and all(_number(x) for x in default):
                cases += [(section, f.name, i, v) for i in range(len(default)) for v in NONFINITE]
    return cases


@pytest.mark.parametrize(("section", "name", "index", "token"), _section_cases())
def test_entry_points_refuse_nonfinite_sections(section, name, index, token):
    cls, call = _entry_points()[section]
    value = NONFINITE[token]
    if index is not None:
        old = list(getattr(cls(), name))
        old[index] = value
        value = tuple(old)
    cfg = dataclasses.replace(cls(), **{name: value})  # built in code: no loader has seen it
    with pytest.raises(ConfigError, match=rf"^{section}\.{name}(\[{index}\])?: "):
        call(cfg)


# --------------------------------------------------------------------------------------------
# The command line: every number option refuses NaN and infinity before any work.


def _arity(tp) -> int:
    """How many numbers an option annotated `tp` takes (0: not a number option)."""
    args = [a for a in typing.get_args(tp) if a is not type(None)]
    if typing.get_origin(tp) in (typing.Union, types.UnionType):
        return max((_arity(a) for a in args), default=0)
    if typing.get_origin(tp) in (list, tuple):
        return len(args) if all(_arity(a) for a in args) else 0
    return int(tp in (int, float))


def _number_options():
    group = typer.main.get_command(app)
    cases = []
    for name, cmd in sorted(group.commands.items()):
        for p in cmd.params:
            arity = _arity(p.type_descriptor.annotation) if p.param_type_name == "option" else 0
            if arity:
                cases += [(name, p.opts[0], arity, v) for v in ("nan", "inf", "-inf")]
    return cases


NUMBER_OPTIONS = _number_options()


def test_number_options_are_found():
    assert {("infer", "--batch"), ("download", "--frames"), ("finetune", "--iterations")} <= {
        (c, o) for c, o, _, _ in NUMBER_OPTIONS
    }


@pytest.mark.parametrize(("command", "option", "arity", "token"), NUMBER_OPTIONS)
def test_every_number_option_refuses_nonfinite(tmp_path, monkeypatch, command, option, arity, token):
    monkeypatch.chdir(tmp_path)
    result = CliRunner().invoke(app, [command, option, *[token] * arity])
    assert result.exit_code != 0
    assert option in result.output
    assert not list(tmp_path.iterdir())  # refused before anything was written


# --------------------------------------------------------------------------------------------
# Text readers: every number position of each file kind.

POSE_ROW = "1 0 0 0 0 1 0 0 0 0 1 0"
CALIB = "P0: 7 0 6 0 0 7 1 0 0 0 1 0\nP1: 7 0 6 -3 0 7 1 0 0 0 1 0\n"
TIMES = "0.0\n0.1\n0.2\n"
BAD_TOKENS = ("nan", "NaN", "inf", "-inf", "1e999")


def _replace_token(text: str, line: int, column: int, token: str) -> str:
    lines = text.splitlines()
    head, sep, rest = lines[line].partition(":") if ":" in lines[line] else ("", "", lines[line])
    tokens = rest.split()
    tokens[column] = token
    lines[line] = f"{head}{sep} {' '.join(tokens)}" if sep else " ".join(tokens)
    return "\n".join(lines) + "\n"


def _reader_cases():
    cases = []
    for t in BAD_TOKENS:
        cases += [("poses", read_pose_file, POSE_ROW + "\n" + POSE_ROW + "\n", 1, c, t) for c in range(12)]
        cases += [("calib", read_calib, CALIB, line, c, t) for line in (0, 1) for c in range(12)]
        cases += [("times", read_times, TIMES, line, 0, t) for line in range(3)]
    return cases


@pytest.mark.parametrize(("kind", "reader", "text", "line", "column", "token"), _reader_cases())
def test_text_readers_refuse_nonfinite(tmp_path, kind, reader, text, line, column, token):
    path = tmp_path / f"{kind}.txt"
    reader_ok = tmp_path / "ok.txt"
    reader_ok.write_text(text)
    reader(reader_ok)  # the file as it is reads
    path.write_text(_replace_token(text, line, column, token))
    with pytest.raises(DataError, match=rf"^{re.escape(str(path))}:{line + 1}: "):
        reader(path)


# --------------------------------------------------------------------------------------------
# Tables: every number a frames or points table carries.

K = np.array([[50.0, 0, 63.5], [0, 50.0, 47.5], [0, 0, 1]])


def _frames(path: Path, K=K, poses=None, extra_meta=None) -> Path:
    poses = np.tile(np.eye(4), (3, 1, 1)) if poses is None else poses
    write_frames(
        path,
        sequence="00",
        images=np.zeros((3, 96, 128), np.uint8),
        K=K,
        native_size=(200, 100),
        crop_box=(0, 0, 200, 100),
        poses=poses,
    )
    if extra_meta:
        batch = pa.ipc.open_file(pa.BufferReader(path.read_bytes())).get_batch(0)  # a copy: the file is rewritten
        meta = {k.decode(): v for k, v in batch.schema.metadata.items()}
        meta.update({k: json.dumps(v) for k, v in extra_meta.items()})
        batch = batch.replace_schema_metadata(meta)
        with pa.OSFile(str(path), "wb") as sink, pa.ipc.new_file(sink, batch.schema) as writer:
            writer.write_batch(batch)
    return path


def _table_cases():
    cases = []
    for v in NONFINITE.values():
        for i in range(3):
            for j in range(3):
                bad = K.copy()
                bad[i, j] = v
                cases.append(("K", {"K": bad}, "metadata K"))
        for frame in range(3):
            for i in range(3):
                for j in range(4):
                    poses = np.tile(np.eye(4), (3, 1, 1))
                    poses[frame, i, j] = v
                    cases.append((f"T_w_c[{frame}]", {"poses": poses}, "column 'T_w_c'"))
        for key, n in (("image_size", 2), ("native_size", 2), ("crop_box", 4)):
            for i in range(n):
                good = {"image_size": [128, 96], "native_size": [200, 100], "crop_box": [0, 0, 200, 100]}[key]
                cases.append(
                    (
                        f"{key}[{i}]",
                        {"extra_meta": {key: [v if k == i else x for k, x in enumerate(good)]}},
                        f"metadata {key}",
                    )
                )
    return cases


TABLE_CASES = _table_cases()
TABLE_IDS = [f"{c[0]}-{i}" for i, c in enumerate(TABLE_CASES)]


@pytest.mark.parametrize(("what", "kwargs", "named"), TABLE_CASES, ids=TABLE_IDS)
def test_frames_tables_refuse_nonfinite(tmp_path, what, kwargs, named):
    path = _frames(tmp_path / "00.arrow", **kwargs)
    with pytest.raises(DataError, match=rf"^{re.escape(str(path))}: {re.escape(named)}"):
        open_frames(path)


def test_a_finite_frames_table_opens(tmp_path):
    assert open_frames(_frames(tmp_path / "00.arrow")).K.tolist() == K.tolist()


@pytest.mark.parametrize("value", sorted(NONFINITE.values(), key=str))
@pytest.mark.parametrize("coordinate", range(6))
def test_points_tables_refuse_nonfinite(tmp_path, value, coordinate):
    pts = [np.ones((1, 3), np.float32), np.ones((1, 3), np.float32)]
    pts[coordinate // 3][0, coordinate % 3] = value
    path = tmp_path / "00.arrow"
    write_points(path, sequence="00", points=pts)
    with pytest.raises(DataError, match=rf"^{re.escape(str(path))}: column .points.: point {coordinate // 3} "):
        open_points(path)
