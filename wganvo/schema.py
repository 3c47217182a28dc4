"""Frozen dataclasses built from plain data and validated against their annotations.

The one home of the rules a config value must obey: its type (`int`, `float`, `bool`, `str`,
`Literal`, tuples, dicts, nested dataclasses) and the marks in its `Annotated` hint: a `Range`, a
non-empty list (`NON_EMPTY`), a sequence id (`SequenceId`). A dataclass's own `__post_init__`
holds the rules that tie several keys together. Every number must be finite: `.nan` and `.inf`
are refused whatever the range (a comparison with NaN is always false, so a range alone would
let it through).

`from_dict` builds a dataclass from a mapping (the params loader, a model's saved config);
`validate` checks one built in code, so that a library entry point refuses what the loader would
have refused; `replace` changes keys of one with the same checks. Errors are one-line
`ConfigError`s naming the key's path (`finetune.lr: expected float, got 'abc'`).
"""

from __future__ import annotations

import dataclasses
import difflib
import hashlib
import json
import math
import os
import re
import types
import typing
from collections.abc import Hashable, Iterable, Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Annotated, Any, Literal

from wganvo.errors import ConfigError

# Marks a string field as a KITTI-style sequence id ('00', '08', '21').
SEQUENCE_ID = "sequence_id"
SequenceId = Annotated[str, SEQUENCE_ID]
_SEQUENCE_ID_RE = re.compile(r"[0-9]{2}")  # fullmatch, ASCII: "$" lets "00\n" through, \d lets "٠٠" through
# Marks a pipeline sequence id: a source sequence ('03') or a real one (wganvo.data.domains: 'r00').
PIPELINE_ID = "pipeline_id"
PipelineId = Annotated[str, PIPELINE_ID]
_PIPELINE_ID_RE = re.compile(r"r?[0-9]{2}")

NON_EMPTY = "non_empty"  # marks a list that must hold at least one value


@dataclass(frozen=True)
class Range:
    """The allowed values of a numeric param: low <= v <= high (or < where open), either bound optional."""

    low: float | None = None
    high: float | None = None
    open_low: bool = False
    open_high: bool = False

    def contains(self, v: float) -> bool:
        if not math.isfinite(v):  # NaN compares false with every bound
            return False
        if self.low is not None and (v <= self.low if self.open_low else v < self.low):
            return False
        return not (self.high is not None and (v >= self.high if self.open_high else v > self.high))

    def describe(self) -> str:
        def num(x: float) -> str:
            return f"{x:g}"

        if self.low is not None and self.high is not None:
            return f"{'(' if self.open_low else '['}{num(self.low)}, {num(self.high)}{')' if self.open_high else ']'}"
        if self.low is not None:
            return f"{'>' if self.open_low else '>='} {num(self.low)}"
        assert self.high is not None, "a Range bounds at least one side"
        return f"{'<' if self.open_high else '<='} {num(self.high)}"


# Numeric params, each with its range; a value outside it is one line naming the key and the range.
Count = Annotated[int, Range(1)]  # steps, sizes, batches: at least 1
Optional0 = Annotated[int, Range(0)]  # 0 means "off" / "all" / "one per core" (the key's comment says which)
Seed = Annotated[int, Range(0, 2**32 - 1)]
Workers = Annotated[int, Range(0, 1024)]
Probability = Annotated[float, Range(0.0, 1.0)]
Fraction = Annotated[float, Range(0.0, 1.0, open_low=True)]  # Lowe's ratio
Positive = Annotated[float, Range(0.0, open_low=True)]
NonNegative = Annotated[float, Range(0.0)]
LearningRate = Annotated[float, Range(0.0, 1.0, open_low=True)]
Beta = Annotated[float, Range(0.0, 1.0, open_high=True)]  # an Adam beta


def unique(values: Iterable[Hashable], key: str) -> None:
    """ConfigError naming `key` when a value is listed twice."""
    seen: set[Hashable] = set()
    for v in values:
        if v in seen:
            raise ConfigError(f"{key}: {v!r} is listed twice")
        seen.add(v)


def _describe(value: Any) -> str:
    return repr(value) if isinstance(value, str) else f"{value!r}"


def _convert(value: Any, tp: Any, path: str, moved: Mapping[str, str]) -> Any:
    """Check `value` against the annotation `tp`; return it in the dataclass's own form."""
    origin = typing.get_origin(tp)
    if origin is Annotated:
        base, *marks = typing.get_args(tp)
        out = _convert_sequence_id(value, path) if SEQUENCE_ID in marks else None
        out = _convert_pipeline_id(value, path) if PIPELINE_ID in marks else out
        out = out if out is not None else _convert(value, base, path, moved)
        for mark in marks:
            if isinstance(mark, Range) and not mark.contains(out):
                raise ConfigError(f"{path}: {_describe(value)} is out of range (allowed: {mark.describe()})")
            if mark == NON_EMPTY and len(out) == 0:
                raise ConfigError(f"{path}: empty (list at least one value)")
        return out
    if isinstance(tp, type) and dataclasses.is_dataclass(tp):
        if isinstance(value, tp):  # a section already built (config.replace of a whole section)
            return value
        if value is None:  # a section whose keys are all commented out
            value = {}
        if not isinstance(value, Mapping):
            raise ConfigError(f"{path}: expected a mapping of {tp.__name__} keys, got {_describe(value)}")
        return _build(tp, value, path, moved)
    if origin is Literal:
        choices = typing.get_args(tp)
        if value not in choices:
            listed = ", ".join(repr(c) for c in choices)
            raise ConfigError(f"{path}: expected one of {listed}, got {_describe(value)}")
        return value
    if origin in (types.UnionType, typing.Union):
        args = typing.get_args(tp)
        if value is None and type(None) in args:
            return None
        errors = []
        for arg in args:
            if arg is type(None):
                continue
            try:
                return _convert(value, arg, path, moved)
            except ConfigError as e:
                errors.append(str(e))
        raise ConfigError(errors[0] if errors else f"{path}: unexpected {_describe(value)}")
    if origin is dict:
        key_tp, value_tp = typing.get_args(tp)
        if not isinstance(value, Mapping):
            raise ConfigError(f"{path}: expected a mapping, got {_describe(value)}")
        return {_convert(k, key_tp, path, moved): _convert(v, value_tp, f"{path}.{k}", moved) for k, v in value.items()}
    if origin is tuple:
        args = typing.get_args(tp)
        if not isinstance(value, list | tuple):
            raise ConfigError(f"{path}: expected a list, got {_describe(value)}")
        if len(args) == 2 and args[1] is Ellipsis:
            return tuple(_convert(v, args[0], f"{path}[{i}]", moved) for i, v in enumerate(value))
        if len(value) != len(args):
            raise ConfigError(f"{path}: expected a list of {len(args)} values, got {len(value)}")
        return tuple(_convert(v, a, f"{path}[{i}]", moved) for i, (v, a) in enumerate(zip(value, args, strict=True)))
    if tp is bool:
        if not isinstance(value, bool):
            raise ConfigError(f"{path}: expected bool (true/false), got {_describe(value)}")
        return value
    if tp is int:
        if isinstance(value, bool) or not isinstance(value, int):
            raise ConfigError(f"{path}: expected int, got {_describe(value)}")
        return value
    if tp is float:
        if isinstance(value, bool) or not isinstance(value, int | float):
            raise ConfigError(f"{path}: expected float, got {_describe(value)}")
        if not math.isfinite(value):
            raise ConfigError(f"{path}: expected a finite number, got {value!r}")
        return float(value)
    if tp is str:
        if not isinstance(value, str):
            raise ConfigError(f"{path}: expected str, got {_describe(value)}")
        return value
    raise TypeError(f"schema.py: unsupported annotation {tp!r} at {path}")  # a bug in the dataclass


def sequence_id(value: Any, where: str) -> str:
    """`value` as a sequence id ('08'), or a one-line ConfigError naming `where` (a key or option):
    ids become file names (data/frames/08.arrow), so nothing else may pass."""
    return _convert_sequence_id(value, where)


def pipeline_id(value: Any, where: str) -> str:
    """`value` as a pipeline sequence id: a source sequence ('08') or a real one ('r00'); a one-line
    ConfigError naming `where` otherwise."""
    return _convert_pipeline_id(value, where)


def _convert_pipeline_id(value: Any, path: str) -> str:
    if isinstance(value, str) and _PIPELINE_ID_RE.fullmatch(value):
        return value
    try:
        return _convert_sequence_id(value, path)
    except ConfigError as e:
        raise ConfigError(f"{e} (or a real sequence's id such as 'r00')") from None


def _convert_sequence_id(value: Any, path: str) -> str:
    if isinstance(value, int) and not isinstance(value, bool):
        raise ConfigError(
            f"{path}: expected a quoted sequence id such as '{value:02d}', got the number {value} "
            f"(YAML reads unquoted {value:02d} as a number; write '{value:02d}')"
        )
    if not isinstance(value, str) or not _SEQUENCE_ID_RE.fullmatch(value):
        raise ConfigError(f"{path}: expected a two-digit sequence id such as '08', got {_describe(value)}")
    return value


def _build(cls: type, data: Mapping[str, Any], path: str, moved: Mapping[str, str]) -> Any:
    hints = typing.get_type_hints(cls, include_extras=True)
    names = {f.name for f in dataclasses.fields(cls)}
    for key in data:
        if key not in names:
            where = f"{path}.{key}" if path else str(key)
            if where in moved:
                raise ConfigError(f"{where}: unknown key (use {moved[where]})")
            close = difflib.get_close_matches(str(key), sorted(names), n=1)
            hint = f"did you mean {close[0]!r}? " if close else ""
            known = ", ".join(sorted(names))
            raise ConfigError(f"{where}: unknown key ({hint}known keys here: {known})")
    kwargs = {key: _convert(value, hints[key], f"{path}.{key}" if path else key, moved) for key, value in data.items()}
    return cls(**kwargs)


def from_dict(cls: type, data: Mapping[str, Any], path: str = "", moved: Mapping[str, str] | None = None) -> Any:
    """Build the dataclass `cls` from a plain mapping, validating every key (see module docstring).

    `path` prefixes the keys in messages; `moved` maps keys that live elsewhere now to a hint.
    """
    return _build(cls, data, path, moved or {})


def validate(cfg: Any, path: str) -> Any:
    """`cfg` (a dataclass instance built in code) checked as the loader checks a file: the
    ConfigError of its first bad value, named `path`.key; returns `cfg`."""
    _build(type(cfg), to_dict(cfg), path, {})
    return cfg


def read_yaml(path: str | os.PathLike[str]) -> Any:
    """Read YAML 1.2 as DVC does (ruamel.yaml, safe loader)."""
    from ruamel.yaml import YAML, YAMLError

    path = Path(path)
    try:
        text = path.read_text()
    except FileNotFoundError:
        raise ConfigError(f"{path}: no such file") from None
    try:
        return YAML(typ="safe", pure=True).load(text)
    except YAMLError as e:
        mark = getattr(e, "problem_mark", None)
        line = f":{mark.line + 1}" if mark is not None else ""
        problem = getattr(e, "problem", None) or str(e).splitlines()[0]
        raise ConfigError(f"{path}{line}: not valid YAML ({problem})") from None


def to_dict(cfg: Any) -> Any:
    """A dataclass as plain JSON-able data (tuples as lists)."""
    if dataclasses.is_dataclass(cfg):
        return {f.name: to_dict(getattr(cfg, f.name)) for f in dataclasses.fields(cfg)}
    if isinstance(cfg, list | tuple):
        return [to_dict(v) for v in cfg]
    if isinstance(cfg, dict):
        return {k: to_dict(v) for k, v in cfg.items()}
    return cfg


def flatten(cfg: Any, prefix: str = "") -> dict[str, Any]:
    """`{'finetune.lr': 1e-4, ...}`: a config as dotted keys, as MLflow params are logged."""
    out: dict[str, Any] = {}
    data = to_dict(cfg)
    if not isinstance(data, dict):
        return {prefix: data}
    for key, value in data.items():
        name = f"{prefix}.{key}" if prefix else key
        if isinstance(value, dict):
            out.update(flatten(value, name))
        else:
            out[name] = value
    return out


def config_hash(cfg: Any) -> str:
    """A short, stable hash of a config (its canonical JSON)."""
    blob = json.dumps(to_dict(cfg), sort_keys=True, separators=(",", ":"))
    return hashlib.sha256(blob.encode()).hexdigest()[:12]


def replace(cfg: Any, **changes: Any) -> Any:
    """`dataclasses.replace` that validates the new values like the loader does.

    `None` values are ignored, so optional command-line overrides can be passed straight through.
    """
    changes = {k: v for k, v in changes.items() if v is not None}
    if not changes:
        return cfg
    hints = typing.get_type_hints(type(cfg), include_extras=True)
    names = {f.name for f in dataclasses.fields(cfg)}
    checked = {}
    for key, value in changes.items():
        if key not in names:
            raise ConfigError(f"{key}: unknown key")
        if isinstance(value, tuple):
            value = list(value)
        checked[key] = _convert(value, hints[key], key, {})
    return dataclasses.replace(cfg, **checked)
