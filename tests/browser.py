"""A real, headless Chromium for the tests of the pages users look at (selenium + the system chromedriver).

`.ci/run` installs Debian's chromium and chromium-driver and sets WGANVO_BROWSER_TESTS=required, so
that CI fails, not skips, when the browser is missing; elsewhere the tests skip without it.
The browser itself and `mlflow_server` live in tools/browser.py (docs/screenshots.py uses them too).
"""

from __future__ import annotations

import contextlib
import os
from collections.abc import Iterator

import pytest

from tools.browser import (  # noqa: F401 (re-exported for the tests)
    CHROMEDRIVER,
    CHROMIUM,
    console_errors,
    external,
    free_port,
    get_json,
    missing_browser,
    mlflow_server,
    post_json,
    requested_urls,
)
from tools.browser import chromium as _chromium
from tools.browser import wait_for as _wait_for


def require_browser() -> None:
    """Skip (or, where CI asks for the browser tests, fail) without chromium, chromedriver and selenium."""
    missing = missing_browser()
    if missing:
        message = f"browser tests need {', '.join(missing)}"
        if os.environ.get("WGANVO_BROWSER_TESTS") == "required":
            pytest.fail(message)
        pytest.skip(message)


@contextlib.contextmanager
def chromium(width: int = 1400, height: int = 1000) -> Iterator:
    """tools.browser.chromium, skipping (or failing in CI) without the browser."""
    require_browser()
    with _chromium(width, height) as driver:
        yield driver


def wait_for(driver, predicate, timeout: float = 60.0, what: str = "the page"):
    """tools.browser.wait_for, its timeout a test failure."""
    try:
        return _wait_for(driver, predicate, timeout, what)
    except TimeoutError as e:
        pytest.fail(str(e))


def pick_from_menu(driver, button: str, item: str, search: str = "input[placeholder*='earch']") -> None:
    """Open the toolbar menu whose button's text starts with `button` (MLflow's "Group by", "Columns"),
    type `item` into its search box and click the entry named exactly `item`, then close the menu. (The
    search highlights its match in every entry, so 'sim3.t_rel' holds an element reading 't_rel': the
    entry is the element whose parent, too, reads `item` alone.)"""
    import time

    from selenium.webdriver.common.keys import Keys

    xpath = f"//button[starts-with(normalize-space(.), '{button}')]"
    wait_for(driver, lambda d: next(iter(d.find_elements("xpath", xpath)), None), 30, f"the {button} button").click()
    shown = lambda d: next((i for i in d.find_elements("css selector", search) if i.is_displayed()), None)  # noqa: E731
    box = wait_for(driver, shown, 30, f"the {button} menu's search box")
    box.send_keys(item)
    menus = "@role='dialog' or @role='menu' or @role='listbox' or @role='tree'"
    entry = (
        f"//*[@role='menuitemcheckbox' or @role='option'][normalize-space(.)='{item}'] | "
        f"//*[{menus}]//*[normalize-space(.)='{item}' and normalize-space(..)='{item}']"
    )
    wait_for(driver, lambda d: next(iter(d.find_elements("xpath", entry)), None), 30, f"{item!r} in {button}").click()
    time.sleep(0.5)  # the menu applies the choice, then closes on Escape
    driver.find_element("tag name", "body").send_keys(Keys.ESCAPE)


def grouped_rows(driver) -> list[tuple[str, int, float]]:
    """The runs table's group rows as (label, number of runs, the aggregated value of its one metric
    column), in order. The grid draws a group's name (pinned left) and its metric cells (centre) as two
    row elements, and clips a long number's " (average)" out of the rendered text: read textContent."""
    import re

    texts = driver.execute_script(
        "return Array.from(document.querySelectorAll('[role=row]')).map(r => [r.innerText, r.textContent])"
    )
    labels = []
    for inner, _ in texts:
        cells = inner.split("\n")
        labels += [
            (c, int(cells[i + 1]))
            for i, c in enumerate(cells[:-1])
            if c.startswith("Group: ") and cells[i + 1].isdigit()
        ]
    # unsigned: the empty cells before it read "-", so a sign could not be told from them (t_rel, r_rel >= 0)
    number = re.compile(r"(\d+(?:\.\d+)?(?:e[-+]?\d+)?) \(average\)")
    values = [float(m.group(1)) for _, content in texts if (m := number.search(content))]
    return [(label, n, value) for (label, n), value in zip(labels, values, strict=False)]
