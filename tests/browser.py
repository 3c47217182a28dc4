"""A real, headless Chromium for the tests of the pages users look at (selenium + the system chromedriver).

`.ci/run` installs Debian's chromium and chromium-driver and sets WGANVO_BROWSER_TESTS=required, so
that CI fails, not skips, when the browser is missing; elsewhere the tests skip without it.
The browser starts with background networking off (this machine reaches no external host), and
records the console and every network request, so a test can say that a page fetched nothing
from outside the machine.
"""

from __future__ import annotations

import contextlib
import json
import os
import shutil
import tempfile
from collections.abc import Iterator
from pathlib import Path
from urllib.parse import urlsplit

import pytest

CHROMIUM = os.environ.get("WGANVO_CHROMIUM", "/usr/bin/chromium")
CHROMEDRIVER = os.environ.get("WGANVO_CHROMEDRIVER", "/usr/bin/chromedriver")
LOCAL_HOSTS = {"127.0.0.1", "localhost", "::1"}


def require_browser() -> None:
    """Skip (or, where CI asks for the browser tests, fail) without chromium, chromedriver and selenium."""
    missing = [p for p in (CHROMIUM, CHROMEDRIVER) if not (Path(p).is_file() or shutil.which(p))]
    try:
        import selenium  # noqa: F401
    except ImportError:
        missing.append("selenium")
    if missing:
        message = f"browser tests need {', '.join(missing)}"
        if os.environ.get("WGANVO_BROWSER_TESTS") == "required":
            pytest.fail(message)
        pytest.skip(message)


@contextlib.contextmanager
def chromium(width: int = 1400, height: int = 1000) -> Iterator:
    """A headless Chromium webdriver recording console messages and network requests."""
    require_browser()
    from selenium import webdriver
    from selenium.webdriver.chrome.service import Service

    profile = tempfile.mkdtemp(prefix="wganvo-chromium-")
    options = webdriver.ChromeOptions()
    options.binary_location = CHROMIUM
    for flag in (
        "--headless=new", "--no-sandbox", "--disable-gpu", "--disable-dev-shm-usage", "--disable-quic",
        "--no-first-run", "--disable-background-networking", "--disable-component-update", "--disable-sync",
        "--disable-default-apps", "--disable-extensions", f"--window-size={width},{height}",
        f"--user-data-dir={profile}",
    ):  # fmt: skip
        options.add_argument(flag)
    options.set_capability("goog:loggingPrefs", {"browser": "ALL", "performance": "ALL"})
    driver = webdriver.Chrome(service=Service(CHROMEDRIVER), options=options)
    try:
        yield driver
    finally:
        driver.quit()
        shutil.rmtree(profile, ignore_errors=True)


def console_errors(driver) -> list[str]:
    """SEVERE console messages since the last call (the log is drained on reading)."""
    return [e["message"] for e in driver.get_log("browser") if e["level"] == "SEVERE"]


def requested_urls(driver) -> list[str]:
    """URLs of every request the page made since the last call (DevTools' Network events)."""
    urls = []
    for entry in driver.get_log("performance"):
        message = json.loads(entry["message"])["message"]
        if message.get("method") == "Network.requestWillBeSent":
            urls.append(message["params"]["request"]["url"])
    return urls


def external(urls: list[str]) -> list[str]:
    """The URLs that would leave the machine: neither file:, data:, blob: nor a loopback host."""
    out = []
    for url in urls:
        parts = urlsplit(url)
        if parts.scheme in ("file", "data", "blob", "about", "chrome", "devtools"):
            continue
        if (parts.hostname or "") in LOCAL_HOSTS:
            continue
        out.append(url)
    return out


def wait_for(driver, predicate, timeout: float = 60.0, what: str = "the page"):
    """Wait until predicate(driver) is truthy; its value, or a failure naming `what`."""
    from selenium.common.exceptions import TimeoutException
    from selenium.webdriver.support.ui import WebDriverWait

    try:
        return WebDriverWait(driver, timeout, poll_frequency=0.25).until(predicate)
    except TimeoutException:
        pytest.fail(f"timed out after {timeout:.0f} s waiting for {what}")
