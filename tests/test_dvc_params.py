"""dvc.yaml's `params` of each stage hold every key its code reads.

Every stage instance of dvc.yaml (tests/dvcfile.py expands them, cross evaluation included) runs
its own command, in order, on a tiny project, while every read of a params value is recorded: a
field read on a section that `load_params` / `load_section` returned (or `replace` made from
one), by any code but the loader itself (validation, `to_dict`, hashes, dataclass internals).
Each read must be declared: the key itself, a section holding it, or, for a mapping such as
`finetune.iterations`, an entry of it. A key declared for a source this run does not use (say
`data.kitti` under the synthetic source) is not required to be read; every declared key must
exist in the schema.
"""

from __future__ import annotations

import contextlib
import dataclasses
import json
import shlex
import sys
import typing
from collections.abc import Iterator

import pytest
from typer.testing import CliRunner

from stages.cli import app
from tests.dvcfile import expand
from tests.shared_data import SHARED_KITTI
from wganvo import config, schema
from wganvo.config import Params, to_dict

pytestmark = pytest.mark.slow

OVERRIDES = {
    "data": {"sequences": ["00", "03"], "synthetic": {"frames": 110, "workers": 1}},
    "folds": ["03"],
    "preprocess": {"workers": 1},
    "features": {"features": 200, "workers": 1},
    "triangulate": {"max_points": 32, "workers": 1},
    "train": {"batch": 8, "device": "cpu"},
    "pretrain": {"iterations": 2, "checkpoint_every": 2, "log_every": 1, "sample_every": 2},
    "finetune": {
        "iterations": {"wganvo_L_beta": 2, "only_vo_L_beta": 2, "simultaneous_L_beta": 2, "wganvo_L_p": 2},
        "warmup": 0,
        "checkpoint_every": 2,
        "log_every": 1,
        "sample_every": 2,
    },
    "evaluate": {"timing_frames": 2, "warmup": 1, "throughput_batch": 8},
    "gan_quality": {"pairs": 8, "subsets": 2, "subset_size": 4},
    "cross": {"root": "cross_raw", "sequences": ["00"], "max_frames": 30},
}
SKIP_FILES = ("schema.py", "dataclasses.py", "<string>")  # the loader and dataclass internals


def _merge(base: dict, changes: dict) -> dict:
    out = dict(base)
    for k, v in changes.items():
        out[k] = _merge(base[k], v) if isinstance(v, dict) and k != "iterations" else v
    return out


def _section_classes(cls: type = Params, prefix: str = "") -> dict[type, str]:
    out = {cls: prefix}
    hints = typing.get_type_hints(cls)
    for f in dataclasses.fields(cls):
        if dataclasses.is_dataclass(hints[f.name]):
            out |= _section_classes(hints[f.name], f"{prefix}.{f.name}" if prefix else f.name)
    return out


@contextlib.contextmanager
def recorded_reads() -> Iterator[set[str]]:
    """Record the params keys read while the block runs (see the module docstring)."""
    reads: set[str] = set()
    sections: dict[int, tuple[str, object]] = {}  # id -> (path, the instance, kept alive)

    def register(cfg, path):
        sections[id(cfg)] = (path, cfg)
        for f in dataclasses.fields(cfg):
            value = object.__getattribute__(cfg, f.name)
            if dataclasses.is_dataclass(value):
                register(value, f"{path}.{f.name}" if path else f.name)
        return cfg

    def load_params(*args, **kwargs):
        return register(original_load(*args, **kwargs), "")

    def replace(cfg, **changes):
        out = original_replace(cfg, **changes)
        if id(cfg) in sections:
            register(out, sections[id(cfg)][0])
        return out

    def getattribute(self, name):
        value = object.__getattribute__(self, name)
        entry = sections.get(id(self))
        if entry is not None and entry[1] is self and not dataclasses.is_dataclass(value):
            frame = sys._getframe(1)
            if name in {f.name for f in dataclasses.fields(type(self))} and not (
                frame.f_code.co_filename.endswith(SKIP_FILES) or frame.f_code.co_name == "__post_init__"
            ):
                reads.add(f"{entry[0]}.{name}" if entry[0] else name)
        return value

    original_load, original_replace = config.load_params, schema.replace
    patched = []
    for module in [m for name, m in sys.modules.items() if name.split(".")[0] in ("wganvo", "stages")]:
        for attr, new in (("load_params", load_params), ("replace", replace)):
            if getattr(module, attr, None) in (original_load, original_replace):
                patched.append((module, attr, getattr(module, attr)))
                setattr(module, attr, new)
    for cls in _section_classes():
        cls.__getattribute__ = getattribute
    try:
        yield reads
    finally:
        for cls in _section_classes():
            del cls.__getattribute__
        for module, attr, old in patched:
            setattr(module, attr, old)


def _covered(read: str, declared: list[str]) -> bool:
    return any(read == d or read.startswith(d + ".") or d.startswith(read + ".") for d in declared)


def _schema_key(key: str) -> bool:
    node: object = Params()
    for part in key.split("."):
        if dataclasses.is_dataclass(node) and part in {f.name for f in dataclasses.fields(node)}:
            node = getattr(node, part)
        elif isinstance(node, dict) and part in node:
            node = node[part]
        else:
            return False
    return True


@pytest.fixture(scope="module")
def project(tmp_path_factory):
    root = tmp_path_factory.mktemp("params_project")
    (root / ".dvc").mkdir()
    params = _merge(to_dict(Params()), OVERRIDES)
    for section, key in config.PER_STAGE_KEYS:  # set by the stage's command line (train.seed: --seed)
        params[section].pop(key)
    (root / "params.yaml").write_text(json.dumps(params))  # JSON is YAML 1.2
    return root, params


def test_every_stage_declares_the_params_it_reads(project, monkeypatch):
    root, params = project
    monkeypatch.chdir(root)
    monkeypatch.setenv("DVC_ROOT", str(root))
    monkeypatch.setenv("MLFLOW_TRACKING_URI", f"sqlite:///{root / 'mlflow.db'}")
    runner = CliRunner()
    # the cross folder: another synthetic world (its own seed), in the KITTI layout
    result = runner.invoke(app, ["download", "--out", "cross_raw", "--sequence", "00", "--seed", "7"])
    assert result.exit_code == 0, result.output
    undeclared, unknown, read = {}, {}, {}
    for inst in expand(params):
        declared = [str(p) for p in inst.spec.get("params") or []]
        unknown.update({f"{inst.name}: {k}": 1 for k in declared if not _schema_key(k)})
        with recorded_reads() as reads:
            result = runner.invoke(app, shlex.split(inst.spec["cmd"])[1:])
        assert result.exit_code == 0, f"{inst.name}: {inst.spec['cmd']}\n{result.output}"
        missing = sorted(r for r in reads if not _covered(r, declared))
        if missing:
            undeclared[inst.name] = missing
        read.setdefault(inst.stage, set()).update(reads)
    assert not undeclared, f"params read but not declared in dvc.yaml: {undeclared}"
    assert not unknown, f"declared params the schema does not have: {sorted(unknown)}"
    # every stage ran, and the reads once missing from dvc.yaml are seen
    assert set(read) == {i.stage for i in expand(params)}
    assert {"train.portable", "train.threads"} <= read["evaluate"] & read["cross_evaluate"]
    assert "cross.root" in read["report"] and "finetune.iterations" in read["finetune"]


REAL_OVERRIDES = {  # the real folder's stages and a real fold: the shared slice, 20 frames a sequence
    "data": {"sequences": ["00"], "max_frames": 20, "synthetic": {"frames": 20, "workers": 1}},
    "folds": ["r00"],
    "runs": ["wganvo_L_beta", "simultaneous_L_beta", "wganvo_L_p"],
    "real": {"root": str(SHARED_KITTI), "sequences": ["00", "01", "02"], "unlabelled": ["06"]},
}


@pytest.mark.skipif(not SHARED_KITTI.is_dir(), reason="../shared/kitti is not present")
def test_the_real_stages_declare_the_params_they_read(tmp_path, monkeypatch):
    params = _merge(_merge(to_dict(Params()), OVERRIDES), REAL_OVERRIDES)
    params["cross"] = to_dict(Params())["cross"]  # off: the cross stages are checked above
    for section, key in config.PER_STAGE_KEYS:
        params[section].pop(key)
    (tmp_path / "params.yaml").write_text(json.dumps(params))
    monkeypatch.chdir(tmp_path)
    monkeypatch.setenv("DVC_ROOT", str(tmp_path))
    monkeypatch.setenv("MLFLOW_TRACKING_URI", f"sqlite:///{tmp_path / 'mlflow.db'}")
    runner = CliRunner()
    undeclared, read = {}, {}
    for inst in expand(params):
        if inst.stage in ("report", "gan_quality"):
            continue  # read the same keys with or without real sequences (the test above; no only_vo_L_beta here)
        declared = [str(p) for p in inst.spec.get("params") or []]
        with recorded_reads() as reads:
            result = runner.invoke(app, shlex.split(inst.spec["cmd"])[1:])
        assert result.exit_code == 0, f"{inst.name}: {inst.spec['cmd']}\n{result.output}"
        missing = sorted(r for r in reads if not _covered(r, declared))
        if missing:
            undeclared[inst.name] = missing
        read.setdefault(inst.stage, set()).update(reads)
    assert not undeclared, f"params read but not declared in dvc.yaml: {undeclared}"
    assert {"real_preprocess", "real_triangulate", "unlabelled_mirror"} <= set(read)
    assert {"real.root", "real.sequences", "real.unlabelled"} <= read["download"]
    assert {"real.sequences", "real.unlabelled"} <= read["pretrain"]
    assert {"real.sequences", "real.unlabelled"} <= read["finetune"]  # unlabelled: simultaneous_L_beta's critic
    assert "real.sequences" in read["baselines"]


def test_the_recorder_sees_a_read_and_ignores_the_loader(tmp_path):
    path = tmp_path / "params.yaml"
    path.write_text("{}")
    with recorded_reads() as reads:
        p = config.load_params(path)
        config.flatten(p)  # the loader's walk: not a read
        _ = config.replace(p.train, device="cpu").device
        _ = p.cross.root
    assert reads == {"train.device", "cross.root"}


def test_an_undeclared_read_is_not_covered():
    assert not _covered("train.portable", ["evaluate", "train.device", "tracking"])
    assert _covered("finetune.iterations", ["finetune.iterations.wganvo_L_beta"])
    assert _covered("data.synthetic.frames", ["data.synthetic"])
    assert _schema_key("finetune.iterations.wganvo_L_p") and not _schema_key("train.portabel")


if __name__ == "__main__":
    sys.exit(pytest.main([__file__, *sys.argv[1:]]))
