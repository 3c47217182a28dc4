"""dvc.yaml read as DVC reads it: every stage expanded over its `foreach` or `matrix`, with
`${...}` interpolated from the params (and `${item}`), for the tests that compare it with the code."""

from __future__ import annotations

import re
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from ruamel.yaml import YAML

ROOT = Path(__file__).resolve().parents[1]
_REF = re.compile(r"\$\{\s*([^}\s]+)\s*\}")
# The foreach lists of dvc.yaml and the id their item is (the layout's names).
FOREACH_IDS = {
    "folds": "fold",
    "data.sequences": "seq",
    "cross.sequences": "seq",
    "real.sequences": "seq",  # the real folder's id ('00'); the pipeline's is 'r00' (wganvo/data/domains.py)
    "real.unlabelled": "seq",
    "seeds": "seed",
}


def load(path: Path = ROOT / "dvc.yaml") -> dict[str, Any]:
    return YAML(typ="safe", pure=True).load(Path(path).read_text())


def _lookup(ctx: dict[str, Any], dotted: str) -> Any:
    node: Any = ctx
    for part in dotted.split("."):
        node = node[part]
    return node


def interpolate(value: Any, ctx: dict[str, Any]) -> Any:
    """`value` with every `${key}` replaced; a string that is one reference becomes its value (a list)."""
    if isinstance(value, str):
        whole = _REF.fullmatch(value.strip())
        if whole:
            return _lookup(ctx, whole.group(1))
        return _REF.sub(lambda m: str(_lookup(ctx, m.group(1))), value)
    if isinstance(value, list):
        return [interpolate(v, ctx) for v in value]
    if isinstance(value, dict):
        return {interpolate(k, ctx): interpolate(v, ctx) for k, v in value.items()}
    return value


@dataclass(frozen=True)
class Instance:
    """One stage DVC runs: `preprocess@00`, `finetune@03-wganvo_L_beta`."""

    name: str
    stage: str  # its stage in dvc.yaml
    ids: dict[str, str]  # fold, run, seq: what its item names
    spec: dict[str, Any]  # cmd, deps, params, outs, metrics, plots, interpolated

    def paths(self, *keys: str) -> list[str]:
        """The paths of entries under `keys` (strings, or one-key mappings with options)."""
        out = []
        for key in keys:
            for entry in self.spec.get(key) or []:
                out.append(next(iter(entry)) if isinstance(entry, dict) else str(entry))
        return out

    @property
    def outputs(self) -> list[str]:
        return self.paths("outs", "metrics", "plots")


def expand(params: dict[str, Any], doc: dict[str, Any] | None = None) -> list[Instance]:
    """Every stage instance of dvc.yaml for `params` (a plain mapping, as params.yaml loads)."""
    doc = load() if doc is None else doc
    out = []
    for stage, spec in doc["stages"].items():
        if "foreach" in spec:
            ref = _REF.fullmatch(str(spec["foreach"]).strip())
            items = interpolate(spec["foreach"], params)
            id_name = FOREACH_IDS[ref.group(1)] if ref else "item"
            for item in items:
                ctx = {**params, "item": item}
                out.append(Instance(f"{stage}@{item}", stage, {id_name: str(item)}, interpolate(spec["do"], ctx)))
        elif "matrix" in spec:
            axes = {k: interpolate(v, params) for k, v in spec["matrix"].items()}
            combos: list[dict[str, Any]] = [{}]
            for key, values in axes.items():
                combos = [{**c, key: v} for c in combos for v in values]
            body = {k: v for k, v in spec.items() if k != "matrix"}
            for combo in combos:
                name = f"{stage}@{'-'.join(str(v) for v in combo.values())}"
                ctx = {**params, "item": combo}
                out.append(Instance(name, stage, {k: str(v) for k, v in combo.items()}, interpolate(body, ctx)))
        else:
            out.append(Instance(stage, stage, {}, interpolate(spec, params)))
    return out
