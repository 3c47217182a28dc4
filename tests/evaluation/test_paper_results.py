"""The transcribed Tables 2-4 match the paper's LaTeX source number by number (when ../shared is present)."""

from __future__ import annotations

import re
from pathlib import Path

import pytest

from wganvo.evaluation.paper_results import LOSSES, ORB_MONO, ORB_SLAM2, ORB_STEREO, TRAINING_TYPES, paper_score

PAPER = Path(__file__).resolve().parents[2].parent / "shared" / "paper.tex"


def _rows(tex: str, label: str) -> dict[str, list[float | None]]:
    """Sequence rows ('00 & 10.54 & ...') of the table environment holding `label`."""
    end = tex.index(f"\\label{{{label}}}")
    start = tex.rindex("\\begin{table}", 0, end)
    rows = {}
    for line in tex[start:end].splitlines():
        m = re.match(r"^\s*(\d\d)\s*&(.*)\\\\\s*$", line)
        if not m:
            continue
        cells = [re.sub(r"\\textbf\{([^}]*)\}", r"\1", c).strip() for c in m.group(2).split("&")]
        rows[m.group(1)] = [None if c == "-" else float(c) for c in cells]
    return rows


def _pairs(values: list[float | None]) -> list[tuple[float, float] | None]:
    out = []
    for k in range(0, len(values), 2):
        t, r = values[k], values[k + 1]
        out.append(None if t is None else (t, r))
    return out


@pytest.mark.skipif(not PAPER.is_file(), reason="../shared/paper.tex not present")
def test_tables_match_the_paper_source():
    tex = PAPER.read_text()
    checks = [
        ("tab:semi-sup-results", TRAINING_TYPES, ("wganvo_L_beta", "only_vo_L_beta", "simultaneous_L_beta")),
        ("tab:orb-slam", ORB_SLAM2, ("wganvo_L_beta", ORB_MONO, ORB_STEREO)),
        ("tab:cost_func", LOSSES, ("wganvo_L_beta", "wganvo_L_p")),
    ]
    for label, table, methods in checks:
        rows = _rows(tex, label)
        assert sorted(rows) == [f"{i:02d}" for i in range(11)], label
        for seq, values in rows.items():
            assert [table[seq][m] for m in methods] == _pairs(values), (label, seq)


def test_paper_score_maps_our_baselines_to_orb_slam2():
    assert paper_score("03", "classical_mono") == (1.12, 0.19)
    assert paper_score("09", "classical_mono") is None  # ORB-SLAM2 mono lost track
    assert paper_score("03", "classical_stereo") == (0.73, 0.17)
    assert paper_score("03", "wganvo_L_p") == (9.68, 3.41)
    assert paper_score("03", "constant_motion") is None
