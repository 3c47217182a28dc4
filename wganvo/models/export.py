"""Exported models: weights plus the model config, loadable without params.yaml.

- pose model (`models/finetune/XX/<run>/model.pt`): the critic (trunk, pose head, value head) of a
  finished finetune run; `wganvo infer` and the evaluate stage load it with `load_pose_model`.
- GAN (`models/pretrain/XX/gan.pt`): critic and generator of a finished pretrain run; the WGANVO
  finetune starts from its critic.
- generator snapshot (`models/pretrain/XX/sN/snapshots/generator_XXXXXXX.pt`): the generator alone at
  one step of a pretrain run, for the gan_quality stage to measure afterwards (`load_generator`).

Files hold plain data only (state dicts, the config as a dict, a JSON-able `meta`), so they load
with `torch.load(weights_only=True)`: no pickled code runs on load.
"""

from __future__ import annotations

import hashlib
import json
import os
from collections.abc import Mapping
from pathlib import Path
from typing import Any, TypeVar

import torch

from wganvo.config import ModelConfig, from_dict, to_dict
from wganvo.errors import ConfigError, DataError
from wganvo.fsutil import atomic_path
from wganvo.models.critic import Critic
from wganvo.models.generator import Generator

M = TypeVar("M", Critic, Generator)

POSE_FORMAT = "wganvo-pose-model"
GAN_FORMAT = "wganvo-gan"
GENERATOR_FORMAT = "wganvo-generator"
VERSION = 1


def _plain_state(module: torch.nn.Module) -> dict[str, torch.Tensor]:
    module = getattr(module, "module", module)  # DistributedDataParallel -> the model
    module = getattr(module, "_orig_mod", module)  # torch.compile -> the model
    return {k: v.detach().cpu().clone() for k, v in module.state_dict().items()}


def tensor_digest(tree: Any) -> str:
    """SHA-256 (16 hex digits) of every tensor in a nested dict/list, in key order: the `checksum` a
    model or checkpoint file is written with and verified against (torch's zip format checks none)."""
    digest = hashlib.sha256()

    def walk(node: Any, key: str) -> None:
        if isinstance(node, torch.Tensor):
            t = node.detach().cpu().contiguous()
            digest.update(f"{key}:{t.dtype}:{tuple(t.shape)};".encode())
            digest.update(t.reshape(-1).view(torch.uint8).numpy().tobytes() if t.numel() else b"")
        elif isinstance(node, Mapping):
            for k in sorted(node, key=str):
                walk(node[k], f"{key}.{k}")
        elif isinstance(node, list | tuple):
            for i, v in enumerate(node):
                walk(v, f"{key}[{i}]")

    walk(tree, "")
    return digest.hexdigest()[:16]


def verify_digest(path: Path, tree: Any, expected: str | None, error: type = DataError) -> None:
    """The weights match the checksum the file was written with; a file without one is refused too
    (edited, or not written by wganvo): its weights could be anything."""
    if not isinstance(expected, str):
        raise error(f"{path}: no checksum of its weights (edited, or not written by wganvo; run its stage again)")
    if tensor_digest(tree) != expected:
        raise error(f"{path}: its weights do not match their checksum (the file is corrupt)")


def _check_meta(meta: dict[str, Any]) -> dict[str, Any]:
    try:
        return json.loads(json.dumps(meta))
    except TypeError as e:
        raise ValueError(f"model meta must be JSON-able: {e}") from None


def save_pose_model(
    path: str | os.PathLike[str], critic: torch.nn.Module, model_cfg: ModelConfig, meta: dict[str, Any]
) -> None:
    """Write the pose model: critic weights (on the CPU), its ModelConfig and `meta`, atomically."""
    state = _plain_state(critic)
    _write(path, POSE_FORMAT, model_cfg, meta, {"state_dict": state}, state)


def _write(
    path: str | os.PathLike[str],
    fmt: str,
    model_cfg: ModelConfig,
    meta: dict[str, Any],
    weights: dict[str, dict[str, torch.Tensor]],
    digested: Any,
) -> None:
    """One file of ours, atomically: format, version, ModelConfig, `weights` (named state dicts), meta,
    and the checksum of `digested` (what the loader verifies: one state dict, or a dict of them)."""
    blob = {"format": fmt, "version": VERSION, "model": to_dict(model_cfg), **weights, "meta": _check_meta(meta)}
    blob["checksum"] = tensor_digest(digested)
    with atomic_path(path) as tmp:
        torch.save(blob, tmp)


def safe_load(path: Path, what: str, error: type = DataError, map_location: str | torch.device = "cpu") -> Any:
    """`torch.load(weights_only=True)` of a file this project wrote, with one line of our own when it
    is not one: a foreign pickle is refused without running it (and without torch's advice to load
    it unsafely), a truncated or non-torch file is named as such."""
    try:
        return torch.load(path, map_location=map_location, weights_only=True)
    except FileNotFoundError:
        raise error(f"{path}: no such {what}") from None
    except Exception as e:  # a truncated or foreign file: pickle, zip or weights-only errors
        text = str(e)
        if "Unsupported global" in text or "GLOBAL" in text:
            why = "it holds Python objects besides tensors and plain data; it was not written by wganvo and is not run"
        else:
            why = "a truncated file, or not a torch file"
        raise error(f"{path}: not a {what} of this project ({why})") from None


def _is_state(value: Any) -> bool:
    return isinstance(value, dict) and all(isinstance(k, str) and isinstance(v, torch.Tensor) for k, v in value.items())


# What a file's entries must be, by kind: a well-formed file with a wrong inner type (a list where
# the weights go, a number for the config) is one line, not a traceback from deep in torch.
_KINDS: dict[str, tuple[str, Any]] = {
    "state": ("a state dict (names -> tensors)", _is_state),
    "states": ("state dicts by module", lambda v: isinstance(v, dict) and all(_is_state(x) for x in v.values())),
    "dict": ("a mapping", lambda v: isinstance(v, dict) and all(isinstance(k, str) for k in v)),
    "str": ("text", lambda v: isinstance(v, str)),
    "int": ("a whole number", lambda v: isinstance(v, int) and not isinstance(v, bool)),
}


def check_layout(path: Path, blob: Mapping[str, Any], layout: Mapping[str, str], error: type = DataError) -> None:
    """Every key of `layout` is in `blob` with the kind it names (`_KINDS`); one `error` line otherwise."""
    for key, kind in layout.items():
        what, ok = _KINDS[kind]
        if key not in blob:
            raise error(f"{path}: no {key!r} entry (edited, or not written by wganvo)")
        if not ok(blob[key]):
            raise error(f"{path}: its {key!r} entry is {type(blob[key]).__name__}, expected {what} (edited?)")


_LAYOUTS = {
    POSE_FORMAT: {"model": "dict", "state_dict": "state", "meta": "dict", "checksum": "str"},
    GAN_FORMAT: {"model": "dict", "critic": "state", "generator": "state", "meta": "dict", "checksum": "str"},
    GENERATOR_FORMAT: {"model": "dict", "generator": "state", "meta": "dict", "checksum": "str"},
}


def _read(path: Path, fmt: str, map_location: str | torch.device) -> dict[str, Any]:
    blob = safe_load(path, "model file", DataError, map_location)
    if not isinstance(blob, dict) or blob.get("format") != fmt:
        found = blob.get("format") if isinstance(blob, dict) else type(blob).__name__
        raise DataError(f"{path}: expected a {fmt} file, found {found!r}")
    if blob.get("version") != VERSION:
        raise DataError(f"{path}: {fmt} version {blob.get('version')}, this code reads {VERSION}")
    check_layout(path, blob, _LAYOUTS[fmt])
    return blob


def _model_config(path: Path, data: Any) -> ModelConfig:
    try:
        return from_dict(ModelConfig, data, "model")
    except ConfigError as e:
        raise DataError(f"{path}: {e}") from None


def load_model_state(
    path: str | os.PathLike[str], name: str, module: torch.nn.Module, state: Mapping, error: type = DataError
) -> None:
    """`module.load_state_dict(state)`, with a one-line `error` naming the tensors that do not fit."""
    own = module.state_dict()
    missing = sorted(set(own) - set(state))
    unexpected = sorted(set(state) - set(own))
    shapes = sorted(k for k in set(own) & set(state) if tuple(own[k].shape) != tuple(state[k].shape))
    if missing or unexpected or shapes:
        parts = []
        if shapes:
            shown = ", ".join(f"{k} {tuple(state[k].shape)} -> {tuple(own[k].shape)}" for k in shapes[:4])
            parts.append(f"shapes differ: {shown}" + (f" (+{len(shapes) - 4} more)" if len(shapes) > 4 else ""))
        if missing:
            parts.append(f"missing: {', '.join(missing[:4])}" + (" ..." if len(missing) > 4 else ""))
        if unexpected:
            parts.append(f"unexpected: {', '.join(unexpected[:4])}" + (" ..." if len(unexpected) > 4 else ""))
        raise error(f"{path}: {name} weights from a different architecture ({'; '.join(parts)})")
    module.load_state_dict(state)


def _build(path: Path, cls: type[M], cfg: ModelConfig, state: dict[str, torch.Tensor]) -> M:
    module = cls(cfg)
    load_model_state(path, cls.__name__.lower(), module, state)
    return module


def load_pose_model(
    path: str | os.PathLike[str], map_location: str | torch.device = "cpu"
) -> tuple[Critic, dict[str, Any]]:
    """(critic in eval mode, meta) from a file written by `save_pose_model`."""
    path = Path(path)
    blob = _read(path, POSE_FORMAT, map_location)
    verify_digest(path, blob["state_dict"], blob.get("checksum"))
    critic = _build(path, Critic, _model_config(path, blob["model"]), blob["state_dict"])
    return critic.to(map_location).eval(), blob["meta"]


def save_gan(
    path: str | os.PathLike[str],
    critic: torch.nn.Module,
    generator: torch.nn.Module,
    model_cfg: ModelConfig,
    meta: dict[str, Any],
) -> None:
    """Write a pretrained GAN (critic and generator weights, ModelConfig, meta), atomically."""
    weights = {"critic": _plain_state(critic), "generator": _plain_state(generator)}
    _write(path, GAN_FORMAT, model_cfg, meta, weights, weights)


def load_gan(
    path: str | os.PathLike[str], map_location: str | torch.device = "cpu"
) -> tuple[Critic, Generator, ModelConfig, dict[str, Any]]:
    """(critic, generator, model config, meta) from a file written by `save_gan`."""
    path = Path(path)
    blob = _read(path, GAN_FORMAT, map_location)
    verify_digest(path, {"critic": blob["critic"], "generator": blob["generator"]}, blob.get("checksum"))
    cfg = _model_config(path, blob["model"])
    critic = _build(path, Critic, cfg, blob["critic"])
    generator = _build(path, Generator, cfg, blob["generator"])
    return critic, generator, cfg, blob["meta"]


def save_generator(
    path: str | os.PathLike[str], generator: torch.nn.Module, model_cfg: ModelConfig, meta: dict[str, Any]
) -> None:
    """Write a generator snapshot (its weights, ModelConfig, meta), atomically. Draws no random numbers."""
    state = _plain_state(generator)
    _write(path, GENERATOR_FORMAT, model_cfg, meta, {"generator": state}, state)


def load_generator(
    path: str | os.PathLike[str], map_location: str | torch.device = "cpu"
) -> tuple[Generator, ModelConfig, dict[str, Any]]:
    """(generator in eval mode, model config, meta) from a file written by `save_generator`."""
    path = Path(path)
    blob = _read(path, GENERATOR_FORMAT, map_location)
    verify_digest(path, blob["generator"], blob.get("checksum"))
    cfg = _model_config(path, blob["model"])
    return _build(path, Generator, cfg, blob["generator"]).to(map_location).eval(), cfg, blob["meta"]
