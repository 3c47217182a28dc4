"""The repository's README figures are docs/results.md's, as `wganvo results` wrote them: a hand-edit fails here."""

from __future__ import annotations

import re
from pathlib import Path

import pytest

from tests.results_tables import block, headline_keys, tables
from wganvo.evaluation.results import slug

ROOT = Path(__file__).resolve().parents[1]
README = ROOT / "README.md"
PAGE = ROOT / "docs" / "results.md"
NAMES = headline_keys(README.read_text())


@pytest.mark.skipif(not NAMES, reason="README.md has no <!-- results:NAME:headline --> block yet")
@pytest.mark.parametrize("name", NAMES)
def test_readme_headline_matches_the_results_section(name):
    assert PAGE.is_file(), f"README.md has a results:{name}:headline block, but there is no {PAGE}"
    section = block(PAGE.read_text(), name)
    assert section is not None, f"{PAGE}: no section results:{name} (run wganvo results --section {name})"
    small = block(README.read_text(), f"{name}:headline")
    readme_cells, section_cells = tables(small), tables(section)
    assert readme_cells and section_cells, "both hold the headline table"
    differ = {k: (v, section_cells[0].get(k)) for k, v in readme_cells[0].items() if section_cells[0].get(k) != v}
    assert not differ, f"README's results:{name}:headline differs from {PAGE}'s section (README, page): {differ}"
    heading = re.search(r"^## (.+)$", section, flags=re.M)
    assert heading and f"results.md#{slug(heading.group(1))})" in small, "the README links the section's heading"


@pytest.mark.skipif(not PAGE.is_file(), reason="no docs/results.md yet")
def test_every_figure_the_results_page_links_is_committed():
    links = re.findall(r"!\[[^\]]*\]\(([^)]+)\)", PAGE.read_text())
    missing = [link for link in links if not (PAGE.parent / link).is_file()]
    assert not missing, f"{PAGE} links figures that are not there: {missing}"
