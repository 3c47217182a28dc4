"""dvc.yaml's code deps are exactly what each stage's command imports.

For every stage, the command `wganvo <name> ...` names a module of `stages/` (stages.cli.COMMANDS);
the project files it imports, at module level or inside functions, and what those import in turn
(package `__init__` files included: importing `wganvo.data.kitti` runs `wganvo/data/__init__.py`)
are the stage's code. Each of them must be a dep (itself, or a folder dep holding it), so that
changing it reruns the stage; and each code dep must be imported, a folder dep only when the
stage imports every file in it, so that changing unrelated code reruns nothing.
"""

from __future__ import annotations

import ast
import functools
import re
from pathlib import Path

import pytest
from ruamel.yaml import YAML

from stages.cli import COMMANDS

ROOT = Path(__file__).resolve().parents[1]
PACKAGES = ("wganvo", "stages")


def _module_file(name: str) -> Path | None:
    path = ROOT.joinpath(*name.split("."))
    if (path / "__init__.py").is_file():
        return path / "__init__.py"
    if path.with_suffix(".py").is_file():
        return path.with_suffix(".py")
    return None


def _imported_names(path: Path) -> list[str]:
    """Dotted names of every import in the file (`from a.b import c` gives a.b and a.b.c)."""
    package = path.relative_to(ROOT).with_suffix("").parts[:-1]  # the package the file belongs to
    names = []
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.Import):
            names += [a.name for a in node.names]
        elif isinstance(node, ast.ImportFrom):
            base = node.module or ""
            if node.level:  # relative: from .x import y
                base = ".".join(list(package[: len(package) - node.level + 1]) + ([base] if base else []))
            names.append(base)
            names += [f"{base}.{a.name}" for a in node.names]
    return names


@functools.cache
def code_closure(module: str) -> frozenset[str]:
    """Project files (relative paths) that importing `module` runs."""
    seen: set[Path] = set()
    todo = [_module_file(module)]
    while todo:
        path = todo.pop()
        if path is None or path in seen:
            continue
        seen.add(path)
        for name in _imported_names(path):
            parts = name.split(".")
            if parts[0] not in PACKAGES:
                continue
            todo += [_module_file(".".join(parts[:k])) for k in range(1, len(parts) + 1)]
    return frozenset(p.relative_to(ROOT).as_posix() for p in seen)


def _stages() -> dict[str, dict]:
    doc = YAML(typ="safe", pure=True).load((ROOT / "dvc.yaml").read_text())
    return {name: st.get("do", st) for name, st in doc["stages"].items()}


def _command_module(cmd: str) -> str:
    match = re.match(r"\s*wganvo (\S+)", cmd)
    assert match, f"not a wganvo command: {cmd!r}"
    return COMMANDS[match.group(1)]


def _code_deps(stage: dict) -> list[str]:
    return [str(d) for d in stage["deps"] if str(d).split("/")[0] in PACKAGES]


def dep_errors(cmd: str, deps: list[str]) -> list[str]:
    """What is wrong with a stage's code deps: imported files no dep covers, deps nothing imports."""
    closure = code_closure(_command_module(cmd))
    errors = []
    for path in sorted(closure):
        if not any(path == d or path.startswith(d.rstrip("/") + "/") for d in deps):
            errors.append(f"missing dep: {path}")
    for dep in deps:
        target = ROOT / dep
        if target.is_dir():
            files = {p.relative_to(ROOT).as_posix() for p in target.rglob("*.py")}
            if not files <= closure:
                errors.append(f"folder dep {dep} holds files the stage does not import: {sorted(files - closure)}")
        elif dep not in closure:
            errors.append(f"dep not imported: {dep}")
    return errors


STAGES = _stages()


@pytest.mark.parametrize("name", sorted(STAGES))
def test_code_deps_are_what_the_command_imports(name):
    stage = STAGES[name]
    errors = dep_errors(stage["cmd"], _code_deps(stage))
    assert not errors, "\n".join(errors)


@pytest.mark.parametrize("name", sorted(STAGES))
def test_removing_any_code_dep_is_noticed(name):
    stage = STAGES[name]
    deps = _code_deps(stage)
    for k, dep in enumerate(deps):
        fewer = deps[:k] + deps[k + 1 :]
        assert dep_errors(stage["cmd"], fewer), f"removing {dep} from {name} went unnoticed"


def test_function_level_imports_count():
    # The evaluate stage imports its library only inside its command function.
    assert "wganvo/evaluation/evaluate.py" in code_closure("stages.evaluate")
    # A module that nothing in the stage imports is no part of it.
    assert "wganvo/training/scaffold.py" not in code_closure("stages.evaluate")
