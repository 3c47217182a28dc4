"""Profiles: named sets of params that switch the pipeline between settings in one command.

A profile is a YAML file holding a subset of params.yaml (`profiles/paper.yaml`: the paper's
network and schedule; `profiles/cpu.yaml`: the default CPU profile, to switch back). Applying one
rewrites only the keys it names, in place, with ruamel's round-trip mode: every other key, the
comments, the quoting of sequence ids and the flow style of lists stay as they were. The result
is validated like any params file before it is written (atomically), so a bad profile changes
nothing.
"""

from __future__ import annotations

import io
import os
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from wganvo.config import Params, from_dict, read_yaml
from wganvo.errors import ConfigError
from wganvo.fsutil import atomic_open

PROFILE_DIR = "profiles"


@dataclass(frozen=True)
class Change:
    key: str  # dotted, e.g. 'model.width'
    old: Any  # None when the key was absent
    new: Any


def profile_path(name_or_path: str, params_path: str | os.PathLike[str]) -> Path:
    """`paper` -> <folder of params.yaml>/profiles/paper.yaml; a path to a .yaml file stays itself."""
    candidate = Path(name_or_path)
    if candidate.suffix in (".yaml", ".yml") or candidate.exists():
        return candidate
    return Path(params_path).resolve().parent / PROFILE_DIR / f"{name_or_path}.yaml"


def available_profiles(params_path: str | os.PathLike[str]) -> list[str]:
    folder = Path(params_path).resolve().parent / PROFILE_DIR
    return sorted(p.stem for p in folder.glob("*.yaml")) if folder.is_dir() else []


def read_profile(path: str | os.PathLike[str]) -> dict[str, Any]:
    """The profile's settings as a nested mapping, checked against the params schema."""
    path = Path(path)
    data = read_yaml(path)
    if not isinstance(data, Mapping):
        raise ConfigError(f"{path}: a profile is a mapping of params sections, got {type(data).__name__}")
    try:
        from_dict(Params, data)
    except ConfigError as e:
        raise ConfigError(f"{path}: {e}") from None
    return dict(data)


def _leaves(data: Mapping[str, Any], prefix: str = "") -> list[tuple[str, Any]]:
    out = []
    for key, value in data.items():
        name = f"{prefix}.{key}" if prefix else str(key)
        if isinstance(value, Mapping):
            out.extend(_leaves(value, name))
        else:
            out.append((name, value))
    return out


def _plain(value: Any) -> Any:
    if isinstance(value, list | tuple):
        return [_plain(v) for v in value]
    return value


def _styled(new: Any, old: Any) -> Any:
    """A new list keeps the flow style ([a, b]) of the list it replaces (flow when there was none, or it
    was empty: ruamel gives an empty [] no style); its strings are quoted ('r00', as ids always are)."""
    from ruamel.yaml.comments import CommentedSeq
    from ruamel.yaml.scalarstring import SingleQuotedScalarString

    if isinstance(new, str) and isinstance(old, SingleQuotedScalarString):
        return SingleQuotedScalarString(new)
    if not isinstance(new, list):
        return new
    seq = CommentedSeq([SingleQuotedScalarString(v) if isinstance(v, str) else v for v in new])
    flow = True
    if isinstance(old, CommentedSeq):
        flow = old.fa.flow_style() is not False
    if flow:
        seq.fa.set_flow_style()
    return seq


def apply_profile(
    params_path: str | os.PathLike[str], profile: Mapping[str, Any], dry_run: bool = False
) -> list[Change]:
    """Set every key of `profile` in the params file (round trip); returns the keys that changed."""
    from ruamel.yaml import YAML
    from ruamel.yaml.comments import CommentedMap

    params_path = Path(params_path)
    try:
        text = params_path.read_text()
    except FileNotFoundError:
        raise ConfigError(f"{params_path}: no such file") from None
    yaml = YAML()  # round trip
    yaml.preserve_quotes = True
    doc = yaml.load(text)
    if doc is None:
        doc = CommentedMap()
    changes = []
    for key, value in _leaves(profile):
        node = doc
        parts = key.split(".")
        for part in parts[:-1]:
            if part not in node or node[part] is None:
                node[part] = CommentedMap()
            node = node[part]
        old = node.get(parts[-1])
        if _plain(old) != _plain(value):
            changes.append(Change(key, _plain(old), _plain(value)))
            node[parts[-1]] = _styled(_plain(value), old)
    if not changes or dry_run:
        return changes
    buf = io.StringIO()
    yaml.dump(doc, buf)
    new_text = buf.getvalue()
    try:
        from_dict(Params, YAML(typ="safe", pure=True).load(new_text) or {})
    except ConfigError as e:
        raise ConfigError(f"{params_path}: the profile would make it invalid: {e}") from None
    with atomic_open(params_path, "w") as f:
        f.write(new_text)
    return changes
