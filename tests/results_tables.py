"""Reading back what `wganvo results` writes: the numbers of a Markdown table, a section of the results page."""

from __future__ import annotations

import re

from wganvo.evaluation.results import MARKER


def tables(text: str) -> list[dict[tuple[str, str], str]]:
    """Every Markdown table of `text` as {(first cell of the row, column header): cell}."""
    out: list[dict[tuple[str, str], str]] = []
    lines = text.splitlines()
    k = 0
    while k < len(lines):
        if lines[k].startswith("|") and k + 1 < len(lines) and re.fullmatch(r"\|(---\|)+", lines[k + 1]):
            header = [c.strip() for c in lines[k].strip("|").split("|")]
            cells: dict[tuple[str, str], str] = {}
            k += 2
            while k < len(lines) and lines[k].startswith("|"):
                row = [c.strip() for c in lines[k].strip("|").split("|")]
                cells.update({(row[0], h): c for h, c in zip(header[1:], row[1:], strict=True)})
                k += 1
            out.append(cells)
        else:
            k += 1
    return out


def block(text: str, key: str) -> str | None:
    """The text between `<!-- results:KEY -->` and `<!-- /results:KEY -->`; None without that block."""
    opened = None
    for m in MARKER.finditer(text):
        if m.group(2) != key:
            continue
        if m.group(1) != "/":
            opened = m.end()
        elif opened is not None:
            return text[opened : m.start()]
    return None


def headline_keys(text: str) -> list[str]:
    """The NAMEs of every `results:NAME:headline` block in `text`."""
    found = MARKER.finditer(text)
    return [m.group(2).removesuffix(":headline") for m in found if not m.group(1) and m.group(2).endswith(":headline")]
