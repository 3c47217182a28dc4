"""dvc.yaml's code deps are exactly what each stage's command imports.

For every stage, the command `wganvo <name> ...` names a module of `stages/` (stages.cli.COMMANDS);
the project files it imports, at module level or inside functions, and what those import in turn
(package `__init__` files included: importing `wganvo.data.kitti` runs `wganvo/data/__init__.py`)
are the stage's code. Each of them must be a dep (itself, or a folder dep holding it), so that
changing it reruns the stage; and each code dep must be imported, a folder dep only when the
stage imports every file in it, so that changing unrelated code reruns nothing.

The code deps are written, not typed: `python -m tests.test_dvc_deps --write` rewrites each
stage's deps in dvc.yaml as its data deps (kept, in their order) followed by its code deps (the
closure, a folder standing for all of its files where the stage imports every one), leaving
every other line and comment as it is. The test checks dvc.yaml is what that writes.
"""

from __future__ import annotations

import argparse
import ast
import functools
import re
import sys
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
    return _stages_of(YAML(typ="safe", pure=True).load((ROOT / "dvc.yaml").read_text()))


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


def code_deps(cmd: str) -> list[str]:
    """The code deps the generator writes for a command: its closure, a folder (below the package
    roots) in place of its files wherever the closure holds every file of it."""
    closure = code_closure(_command_module(cmd))

    def whole(folder: Path) -> bool:
        return all(p.relative_to(ROOT).as_posix() in closure for p in folder.rglob("*.py"))

    deps = set()
    for path in closure:
        dep, folder = path, (ROOT / path).parent
        while folder.relative_to(ROOT).as_posix() not in PACKAGES and whole(folder):
            dep, folder = folder.relative_to(ROOT).as_posix(), folder.parent
        deps.add(dep)
    return sorted(deps)


def _is_code(dep: str) -> bool:
    return dep.split("/")[0] in PACKAGES


def write_deps(text: str) -> str:
    """dvc.yaml `text` with each stage's deps list rewritten: data deps first, then `code_deps`."""
    stages = _stages_of(YAML(typ="safe", pure=True).load(text))
    lines = text.splitlines(keepends=True)
    out: list[str] = []
    stage = None
    i = 0
    while i < len(lines):
        line = lines[i]
        head = re.match(r"^  ([A-Za-z_][\w-]*):\s*$", line)
        if head:
            stage = head.group(1)
        deps = re.match(r"^(\s+)deps:\s*$", line)
        if not (deps and stage in stages):
            out.append(line)
            i += 1
            continue
        indent = deps.group(1) + "  "
        out.append(line)
        i += 1
        data = []
        while i < len(lines) and lines[i].startswith(indent + "- "):
            item = lines[i][len(indent) + 2 :].strip()
            if not _is_code(item):
                data.append(item)
            i += 1
        out += [f"{indent}- {d}\n" for d in data + code_deps(stages[stage]["cmd"])]
    return "".join(out)


def _stages_of(doc: dict) -> dict[str, dict]:
    return {name: st.get("do", st) for name, st in doc["stages"].items()}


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


def test_dvc_yaml_is_what_the_generator_writes():
    text = (ROOT / "dvc.yaml").read_text()
    assert write_deps(text) == text, "dvc.yaml's deps are not as generated: run python -m tests.test_dvc_deps --write"


@pytest.mark.parametrize("name", sorted(STAGES))
def test_data_deps_come_first(name):
    kinds = [_is_code(str(d)) for d in STAGES[name]["deps"]]
    assert kinds == sorted(kinds), f"{name}: a data dep after a code dep"


def test_the_generator_keeps_data_deps_and_comments():
    text = (ROOT / "dvc.yaml").read_text()
    # a code dep before a data dep, and one that is not imported: both put right
    poses = "\n        - data/raw/poses\n"
    scrambled = text.replace(poses, "\n        - wganvo/layout.py" + poses, 1)
    assert scrambled != text and write_deps(scrambled) == text
    comments = [line for line in text.splitlines() if line.lstrip().startswith("#")]
    assert comments and all(c in write_deps(text).splitlines() for c in comments)


def test_function_level_imports_count():
    # The evaluate stage imports its library only inside its command function.
    assert "wganvo/evaluation/evaluate.py" in code_closure("stages.evaluate")
    # A module that nothing in the stage imports is no part of it.
    assert "wganvo/training/scaffold.py" not in code_closure("stages.evaluate")


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description="Check or write dvc.yaml's code deps.")
    parser.add_argument("--write", action="store_true", help="rewrite dvc.yaml's deps (data first, code generated)")
    args = parser.parse_args(argv)
    path = ROOT / "dvc.yaml"
    text = path.read_text()
    new = write_deps(text)
    if args.write:
        if new != text:
            path.write_text(new)
        print(f"{path}: {'rewritten' if new != text else 'unchanged'}")
        return 0
    print(f"{path}: {'up to date' if new == text else 'out of date (run with --write)'}")
    return int(new != text)


if __name__ == "__main__":
    sys.exit(main())
