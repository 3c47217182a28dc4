"""A real, headless Chromium for the tests of the pages users look at (selenium + the system chromedriver).

`.ci/run` installs Debian's chromium and chromium-driver and sets WGANVO_BROWSER_TESTS=required, so
that CI fails, not skips, when the browser is missing; elsewhere the tests skip without it.
The browser starts with background networking off (this machine reaches no external host), and
records the console and every network request, so a test can say that a page fetched nothing
from outside the machine. `mlflow_server` serves a project's MLflow store on a free loopback port
for the browser (the pipeline test and docs/screenshots.py).
"""

from __future__ import annotations

import contextlib
import json
import os
import shutil
import socket
import subprocess
import tempfile
import time
import urllib.request
from collections.abc import Iterator, Mapping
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
    """The URLs that would leave the machine: neither file:, data:, blob:, the browser's own pages
    (chrome:, chrome-untrusted:: Chromium 150's new-tab page, before the first navigation) nor a loopback host."""
    out = []
    for url in urls:
        parts = urlsplit(url)
        if parts.scheme in ("file", "data", "blob", "about", "chrome", "chrome-untrusted", "devtools"):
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
    entry = (f"//*[@role='menuitemcheckbox' or @role='option'][normalize-space(.)='{item}'] | "
             f"//*[{menus}]//*[normalize-space(.)='{item}' and normalize-space(..)='{item}']")  # fmt: skip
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
        labels += [(c, int(cells[i + 1])) for i, c in enumerate(cells[:-1])
                   if c.startswith("Group: ") and cells[i + 1].isdigit()]  # fmt: skip
    # unsigned: the empty cells before it read "-", so a sign could not be told from them (t_rel, r_rel >= 0)
    number = re.compile(r"(\d+(?:\.\d+)?(?:e[-+]?\d+)?) \(average\)")
    values = [float(m.group(1)) for _, content in texts if (m := number.search(content))]
    return [(label, n, value) for (label, n), value in zip(labels, values, strict=False)]


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def get_json(url: str) -> dict:
    with urllib.request.urlopen(url, timeout=30) as r:
        return json.loads(r.read())


def post_json(url: str, body: dict) -> dict:
    req = urllib.request.Request(url, json.dumps(body).encode(), {"Content-Type": "application/json"})
    with urllib.request.urlopen(req, timeout=30) as r:
        return json.loads(r.read())


@contextlib.contextmanager
def mlflow_server(mlflow: Path, store: str, cwd: Path, env: Mapping[str, str] | None = None) -> Iterator[str]:
    """`mlflow server` (the executable `mlflow`) over the store URI `store` on a free loopback port;
    yields its base URL once /health answers (at most 120 s)."""
    port = free_port()
    server = subprocess.Popen(
        [str(mlflow), "server", "--host", "127.0.0.1", "--port", str(port), "--backend-store-uri", store,
         "--workers", "1"],
        cwd=cwd, env=None if env is None else dict(env), stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True,
    )  # fmt: skip
    base = f"http://127.0.0.1:{port}"
    try:
        deadline = time.monotonic() + 120
        while True:
            try:
                with urllib.request.urlopen(f"{base}/health", timeout=2) as r:
                    if r.status == 200:
                        break
            except OSError:
                pass
            assert server.poll() is None, server.stderr.read()
            assert time.monotonic() < deadline, "mlflow server did not come up in 120 s"
            time.sleep(0.5)
        yield base
    finally:
        server.terminate()
        server.wait(timeout=30)
