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
