"""`wganvo results` as a user runs it: the page and README beside them, one-line errors, nothing half-written."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest

from tests.evaluation.test_results import make_project
from tests.results_tables import block, tables

WGANVO = str(Path(sys.executable).with_name("wganvo"))


@pytest.fixture(scope="module")
def project(tmp_path_factory) -> Path:
    return make_project(tmp_path_factory.mktemp("run"), (0,))


def _results(cwd: Path, *args: str) -> subprocess.CompletedProcess:
    return subprocess.run([WGANVO, "results", *args], cwd=cwd, capture_output=True, text=True)


def test_writes_the_page_and_the_readme_block(project, tmp_path):
    markers = "<!-- results:default:headline -->\n<!-- /results:default:headline -->\n"
    (tmp_path / "README.md").write_text("# X\n\n" + markers)
    done = _results(tmp_path, "--project", str(project), "--section", "default", "--readme", "README.md")
    assert done.returncode == 0, done.stderr
    assert "README.md: headline block of default rewritten" in done.stderr
    page = (tmp_path / "docs" / "results.md").read_text()  # the default --out
    small = tables(block((tmp_path / "README.md").read_text(), "default:headline"))[0]
    assert small and small.items() <= tables(block(page, "default"))[0].items()
    assert (tmp_path / "docs" / "images" / "results" / "default" / "trajectories_03.png").is_file()
    assert "(docs/results.md#the-default-run)" in (tmp_path / "README.md").read_text()


def test_a_readme_without_the_block_is_named_and_left_alone(project, tmp_path):
    (tmp_path / "README.md").write_text("# X\n")
    done = _results(tmp_path, "--project", str(project), "--section", "sim2real", "--readme", "README.md")
    assert done.returncode == 0, done.stderr
    assert "README.md: no <!-- results:sim2real:headline --> block, left untouched" in done.stderr
    assert (tmp_path / "README.md").read_text() == "# X\n"


@pytest.mark.parametrize(
    ("args", "message"),
    [
        (["--section", "Bad Name"], "error: --section: 'Bad Name', expected lowercase letters"),
        (["--section", "default", "--project", "nowhere"], "error: nowhere/reports/summary.json: no such JSON file"),
        (["--section", "default", "--out", "open.md"], "error: open.md:1: results:default is opened but never closed"),
    ],
)
def test_bad_input_is_one_line_exit_2_and_nothing_written(project, tmp_path, args, message):
    (tmp_path / "open.md").write_text("<!-- results:default -->\n")
    if "--project" not in args:
        args = [*args, "--project", str(project)]
    done = _results(tmp_path, *args)
    assert done.returncode == 2 and done.stderr.startswith(message), done.stderr
    assert len(done.stderr.strip().splitlines()) == 1, done.stderr
    assert sorted(p.name for p in tmp_path.iterdir()) == ["open.md"]
    assert (tmp_path / "open.md").read_text() == "<!-- results:default -->\n"
