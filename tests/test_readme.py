"""The README's quick start: exactly two shell commands, the second of which `.ci/run` runs verbatim."""

from __future__ import annotations

import re
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def quick_start_commands() -> list[str]:
    text = (ROOT / "README.md").read_text()
    section = text.split("## Quick start", 1)[1].split("\n## ", 1)[0]
    return [block.strip() for block in re.findall(r"```bash\n(.*?)```", section, flags=re.S)]


def test_quick_start_is_two_one_line_commands():
    commands = quick_start_commands()
    assert len(commands) == 2, commands
    assert all("\n" not in c for c in commands), commands
    main, tests = commands
    assert main.endswith("dvc repro"), main
    assert tests.endswith("pytest"), tests


def test_ci_runs_the_readme_test_command_verbatim():
    _, tests = quick_start_commands()
    lines = [line.strip() for line in (ROOT / ".ci" / "run").read_text().splitlines()]
    assert lines[-1] == tests, (lines[-1], tests)
    assert "set -euo pipefail" in lines  # a failing step fails CI


def test_the_docs_name_the_default_frames_and_folds():
    # The numbers the README and docs/ quote for the default run are the shipped params'.
    from wganvo.config import load_params

    params = load_params(ROOT / "params.yaml")
    text = "\n".join(path.read_text() for path in [ROOT / "README.md", *sorted((ROOT / "docs").glob("*.md"))])
    assert f"per sequence ({params.data.synthetic.frames})" in text
    assert f"default `{list(params.folds)}`" in text
