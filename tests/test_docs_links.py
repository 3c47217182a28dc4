"""Every relative link of README.md and docs/*.md reaches a file of the repository, and every #anchor
a heading of its page (GitHub's slugs), so a moved section or a renamed page fails here."""

from __future__ import annotations

import re
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
PAGES = [ROOT / "README.md", *sorted((ROOT / "docs").glob("*.md"))]
LINK = re.compile(r"\]\(([^)\s]+)\)")
# Pictures the runs write (`wganvo results`, docs/screenshots.py): checked only where the page exists.
GENERATED = ("docs/images/results/",)


def slug(heading: str) -> str:
    """GitHub's anchor of a heading: lower case, punctuation but '-' and '_' dropped, spaces to '-'."""
    text = re.sub(r"[`*]", "", heading.strip().lower())
    text = re.sub(r"[^\w\- ]", "", text)
    return text.replace(" ", "-")


def anchors(page: Path) -> set[str]:
    text = re.sub(r"```.*?```", "", page.read_text(), flags=re.S)
    found = {slug(m) for m in re.findall(r"(?m)^#{1,6} (.*)$", text)}
    found |= set(re.findall(r'<a (?:name|id)="([^"]+)"', text))
    return found


def links(page: Path) -> list[str]:
    text = re.sub(r"```.*?```", "", page.read_text(), flags=re.S)
    text = re.sub(r"`[^`\n]*`", "", text)
    return [t for t in LINK.findall(text) if not re.match(r"[a-z]+:", t)]


@pytest.mark.parametrize("page", PAGES, ids=[p.relative_to(ROOT).as_posix() for p in PAGES])
def test_relative_links_reach_a_file_and_a_heading(page):
    broken = []
    for target in links(page):
        path, _, anchor = target.partition("#")
        dest = (page.parent / path).resolve() if path else page
        rel = dest.relative_to(ROOT).as_posix() if dest.is_relative_to(ROOT) else str(dest)
        if not dest.exists():
            if not rel.startswith(GENERATED):
                broken.append(f"{target}: no file {rel}")
            continue
        if anchor and dest.suffix == ".md" and anchor not in anchors(dest):
            broken.append(f"{target}: no heading #{anchor} in {rel}")
    assert not broken, broken


def test_the_slug_rule():
    assert slug("Trained on one dataset, tested on another") == "trained-on-one-dataset-tested-on-another"
    assert slug("Comparing runs: MLflow") == "comparing-runs-mlflow"
    assert slug("The paper profile on a GPU") == "the-paper-profile-on-a-gpu"
