"""The pipeline as one node per dvc.yaml stage name: the legible `dvc dag`.

    python tools/dag.py [--root .] [--all-edges] [--out docs/dag.md]

`dvc dag` draws every instance of a foreach or matrix stage (`preprocess@00` ... `evaluate@10-wganvo_L_p-4`),
thousands of columns wide. This asks DVC for the same graph (DVC's own index, its edges derived from the
stages' deps and outs exactly as `dvc repro` orders them) of the project's dvc.yaml and params.yaml in a
scratch copy where every empty foreach list (`real.sequences`, `real.unlabelled`, `cross.sequences` by default)
holds one made-up id, so that the branches that are off still show, and collapses the instances to their stage
name. It prints a mermaid flowchart (GitHub renders a ```mermaid block); `--out FILE.md` writes it as a
markdown page. By default an arrow is drawn only where no longer path implies it (download feeds the
report through every stage, not beside them); `--all-edges` draws every direct dependency.
"""

from __future__ import annotations

import argparse
import re
import shutil
import sys
import tempfile
from collections.abc import Iterable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import yaml

_REF = re.compile(r"\$\{\s*([^}\s]+)\s*\}")
_FILLER = 90  # made-up ids for empty foreach lists start here ('90', '91', ...): not a KITTI sequence


class DagError(RuntimeError):
    """dvc.yaml or params.yaml is missing or cannot be read."""


@dataclass(frozen=True)
class Group:
    """A dvc.yaml stage: `preprocess`, over `data.sequences` (foreach) or `folds x runs x seeds` (matrix)."""

    name: str
    over: tuple[str, ...]  # the params lists its instances run over; () for a single stage
    filled: tuple[str, ...]  # those of them that are empty in params.yaml (the stage is off)


def _read_yaml(path: Path) -> Any:
    try:
        return yaml.safe_load(path.read_text())
    except OSError as e:
        raise DagError(f"{path}: cannot read it ({e.strerror})") from None
    except yaml.YAMLError as e:
        raise DagError(f"{path}: not YAML ({str(e).splitlines()[0]})") from None


def _lists(spec: dict[str, Any]) -> list[str]:
    """The params keys a stage's foreach or matrix runs over (`${data.sequences}` -> data.sequences)."""
    values = [spec["foreach"]] if "foreach" in spec else list((spec.get("matrix") or {}).values())
    refs = [_REF.fullmatch(str(v).strip()) for v in values]
    return [m.group(1) for m in refs if m]


def _get(params: dict[str, Any], dotted: str) -> Any:
    node: Any = params
    for part in dotted.split("."):
        node = node.get(part) if isinstance(node, dict) else None
    return node


def _set(params: dict[str, Any], dotted: str, value: Any) -> None:
    *parents, last = dotted.split(".")
    node = params
    for part in parents:
        node = node.setdefault(part, {})
    node[last] = value


def groups_and_params(stages: dict[str, Any], params: dict[str, Any]) -> tuple[list[Group], dict[str, Any]]:
    """dvc.yaml's stages as groups, and `params` with every empty foreach list holding one unused id."""
    filled = yaml.safe_load(yaml.safe_dump(params))  # a deep copy
    used = {str(v) for key in {k for s in stages.values() for k in _lists(s)} for v in (_get(params, key) or [])}
    made: dict[str, str] = {}
    groups = []
    for name, spec in stages.items():
        over = tuple(_lists(spec))
        for key in over:
            if not _get(params, key) and key not in made:
                n = _FILLER
                while f"{n:02d}" in used:
                    n += 1
                made[key] = f"{n:02d}"
                used.add(made[key])
                _set(filled, key, [made[key]])
        groups.append(Group(name, over, tuple(k for k in over if k in made)))
    return groups, filled


def stage_edges(root: Path) -> tuple[list[Group], set[tuple[str, str]]]:
    """The stage groups of `root`'s dvc.yaml and DVC's dependency edges between them, (producer, consumer)."""
    doc = _read_yaml(root / "dvc.yaml")
    params = _read_yaml(root / "params.yaml")
    if not isinstance(doc, dict) or not isinstance(doc.get("stages"), dict):
        raise DagError(f"{root / 'dvc.yaml'}: no `stages:` mapping")
    if not isinstance(params, dict):
        raise DagError(f"{root / 'params.yaml'}: not a mapping")
    groups, filled = groups_and_params(doc["stages"], params)
    from dvc.exceptions import DvcException
    from dvc.repo import Repo  # DVC's own graph: the edges `dvc repro` follows

    scratch = Path(tempfile.mkdtemp(prefix="wganvo-dag-"))
    try:
        shutil.copy(root / "dvc.yaml", scratch / "dvc.yaml")
        (scratch / "params.yaml").write_text(yaml.safe_dump(filled, sort_keys=False))
        (scratch / ".dvc").mkdir()  # a DVC project's root (what `dvc init --no-scm` makes, without its message)
        (scratch / ".dvc" / "config").write_text("[core]\n    no_scm = True\n")
        with Repo(str(scratch)) as repo:
            graph = repo.index.graph  # an edge (a, b): stage a depends on stage b
            edges = {(b.name.split("@")[0], a.name.split("@")[0]) for a, b in graph.edges}
    except DvcException as e:
        raise DagError(f"{root / 'dvc.yaml'}: DVC cannot build its graph ({e})") from None
    finally:
        shutil.rmtree(scratch, ignore_errors=True)
    return groups, {(a, b) for a, b in edges if a != b}


def reduce(edges: set[tuple[str, str]]) -> set[tuple[str, str]]:
    """The edges no longer path implies (the transitive reduction of an acyclic graph)."""
    after: dict[str, set[str]] = {}
    for a, b in edges:
        after.setdefault(a, set()).add(b)

    def reachable(start: str, skip: tuple[str, str]) -> set[str]:
        seen, todo = set(), [start]
        while todo:
            node = todo.pop()
            for nxt in after.get(node, ()):
                if (node, nxt) != skip and nxt not in seen:
                    seen.add(nxt)
                    todo.append(nxt)
        return seen

    return {(a, b) for a, b in edges if b not in reachable(a, (a, b))}


def mermaid(groups: Iterable[Group], edges: set[tuple[str, str]]) -> str:
    """A mermaid flowchart, top to bottom, one node per group (labelled with what it runs over)."""
    lines = ["flowchart TD"]
    for g in groups:
        label = g.name
        if g.over:
            label += "<br/>per " + " x ".join(g.over)
        shape = f'(["{label}"])' if not g.over else f'["{label}"]'
        lines.append(f"    {g.name}{shape}")
        if g.filled:
            lines.append(f"    class {g.name} off")
    order = {g.name: i for i, g in enumerate(groups)}
    for a, b in sorted(edges, key=lambda e: (order.get(e[0], 0), order.get(e[1], 0))):
        lines.append(f"    {a} --> {b}")
    lines.append("    classDef off stroke-dasharray: 5 5")
    return "\n".join(lines) + "\n"


def page(groups: list[Group], edges: set[tuple[str, str]], reduced: bool) -> str:
    off = sorted({k for g in groups for k in g.filled})
    note = (
        "An arrow is drawn only where no longer path implies it (`python tools/dag.py --all-edges` draws every "
        "direct dependency)."
        if reduced
        else "Every direct dependency between stages is drawn."
    )
    dashed = f" Dashed: off while {', '.join(f'`{k}`' for k in off)} is empty." if off else ""
    return (
        "<!-- written by `python tools/dag.py --out docs/dag.md`; tests/test_dag.py checks it is current -->\n"
        "# The pipeline's stages\n\n"
        "One node per stage of dvc.yaml (`dvc dag` draws every instance: one per sequence, fold, run and seed), "
        "and what it runs over; the arrows are DVC's own dependencies (deps on outs) between them. "
        f"{note}{dashed}\n\n"
        f"```mermaid\n{mermaid(groups, edges)}```\n"
    )


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--root", type=Path, default=Path("."), help="the project (dvc.yaml, params.yaml)")
    parser.add_argument("--all-edges", action="store_true", help="every direct dependency, not the reduction")
    parser.add_argument("--out", type=Path, help="write a markdown page here (else print the flowchart)")
    args = parser.parse_args(argv)
    if args.out is not None and not args.out.parent.is_dir():
        sys.exit(f"error: --out {args.out}: no folder {args.out.parent}")
    try:
        groups, edges = stage_edges(args.root)
    except DagError as e:
        sys.exit(f"error: {e}")
    drawn = edges if args.all_edges else reduce(edges)
    if args.out is None:
        sys.stdout.write(mermaid(groups, drawn))
        return
    tmp = args.out.with_name(f".{args.out.name}.tmp")
    tmp.write_text(page(groups, drawn, not args.all_edges))
    tmp.replace(args.out)


if __name__ == "__main__":
    main()
