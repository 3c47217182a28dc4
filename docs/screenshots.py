"""The README's screenshots, taken from a real run: the MLflow UI over a project's store and its report.

    python docs/screenshots.py --project PATH_OF_A_FINISHED_DVC_REPRO [--out docs/images]

Serves a copy of `<project>/mlflow.db` with `mlflow server` on a free loopback port and opens it in the
headless Chromium of the browser tests (both from tools/browser.py, as the pipeline test uses them),
and saves, each showing the variants by name:
- mlflow_runs.png: the scored runs (`tags.scored = 'true'`: the evaluations and the baselines) grouped
  by fold, the Run Name column wide enough for `<fold>/<method>/s<seed>/evaluate`, t_rel and r_rel shown;
- mlflow_run.png: the first variant's evaluation run (its metrics, datasets, tags, training run);
- mlflow_compare.png: the compare view of one fold's evaluation runs (`--fold`, else the first fold):
  their run names over the metrics table (plots, params and tags folded away). The table is a virtualised
  grid of 6 rows; scrolled from here (a wheel event over the values, or their scrollTop) it moved the values
  but not the metric names beside them (MLflow 3.18.2), a picture pairing names with wrong values, so it is
  left at its top;
- mlflow_chart.png: the same runs in the runs page's chart view searched for `t_rel`: a bar per run;
- report.png: the top of `reports/report.html`.
The project is only read: MLflow serves a copy of its store.
"""

from __future__ import annotations

import argparse
import json
import shutil
import sqlite3
import sys
import tempfile
import time
import urllib.parse
from pathlib import Path

from selenium.webdriver.common.action_chains import ActionChains
from selenium.webdriver.common.keys import Keys

from tools.browser import chromium, get_json, mlflow_server, post_json, wait_for


def _text(driver) -> str:
    return driver.execute_script("return document.body.innerText") or ""


def _click(driver, css: str, text: str) -> None:
    """Click the first element matching `css` whose text is `text`, then let the page settle."""
    found = wait_for(driver, lambda d: [e for e in d.find_elements("css selector", css) if e.text == text], what=text)
    found[0].click()
    time.sleep(1)


def _close_assistant(driver) -> None:
    """Close MLflow 3's assistant panel (it takes a third of the window), if it is open."""
    time.sleep(2)
    for button in driver.find_elements("css selector", "button[aria-label='Close']"):
        button.click()
    time.sleep(1)


def _collapse(driver, *sections: str) -> None:
    """Fold the compare page's sections named `sections` (their headers toggle), if they are open."""
    for name in sections:
        for header in driver.find_elements(
            "xpath", f"//*[normalize-space(text())='{name}']/ancestor-or-self::*[@aria-expanded][1]"
        ):
            if header.get_attribute("aria-expanded") == "true":
                header.click()
                time.sleep(1)


def _widen(driver, col_id: str, by: int) -> None:
    """Drag the right edge of the runs table's column `col_id` (ag-grid's resize handle) `by` px wider."""
    handle = driver.find_element("css selector", f'[role=columnheader][col-id="{col_id}"] .ag-header-cell-resize')
    ActionChains(driver).click_and_hold(handle).move_by_offset(by, 0).release().perform()
    time.sleep(1)


def _copy_store(project: Path, scratch: Path) -> str:
    """A consistent copy of the project's mlflow.db in `scratch` (the server never writes the project's)."""
    source = sqlite3.connect(f"file:{project / 'mlflow.db'}?mode=ro", uri=True)
    target = sqlite3.connect(scratch / "mlflow.db")
    try:
        source.backup(target)
    finally:
        source.close()
        target.close()
    return f"sqlite:///{scratch / 'mlflow.db'}"


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--project", type=Path, required=True)
    parser.add_argument("--out", type=Path, default=Path(__file__).parent / "images")
    parser.add_argument("--fold", default=None, help="the fold of the compare view (default: the first)")
    args = parser.parse_args()
    project, out = args.project.resolve(), args.out
    if not (project / "mlflow.db").is_file() or not (project / "reports" / "report.html").is_file():
        sys.exit(f"error: {project}: no mlflow.db and reports/report.html (run `dvc repro` there first)")
    out.mkdir(parents=True, exist_ok=True)
    scratch = Path(tempfile.mkdtemp(prefix="wganvo-screenshots-"))
    try:
        _screenshots(project, out, args.fold, _copy_store(project, scratch), scratch)
    finally:
        shutil.rmtree(scratch, ignore_errors=True)
    for name in ("mlflow_runs", "mlflow_run", "mlflow_compare", "mlflow_chart", "report"):
        print(out / f"{name}.png")


def _screenshots(project: Path, out: Path, fold: str | None, store: str, scratch: Path) -> None:
    with mlflow_server(Path(sys.executable).parent / "mlflow", store, scratch) as base:
        eid = get_json(f"{base}/api/2.0/mlflow/experiments/get-by-name?experiment_name=wganvo")["experiment"][
            "experiment_id"
        ]
        runs = post_json(
            f"{base}/api/2.0/mlflow/runs/search",
            {"experiment_ids": [eid], "max_results": 1000, "filter": "tags.dvc_exp = 'workspace'"},
        )["runs"]
        ids = {r["info"]["run_name"]: r["info"]["run_id"] for r in runs if r["info"]["status"] == "FINISHED"}
        evaluations = sorted(n for n in ids if n.endswith("/evaluate") and "/cross/" not in n)
        if not evaluations:
            sys.exit(f"error: {project / 'mlflow.db'}: no finished evaluation runs of `dvc repro` (dvc_exp workspace)")
        fold = fold or evaluations[0].split("/")[0]
        variants = [n for n in evaluations if n.startswith(f"{fold}/")]
        if not variants:
            sys.exit(f"error: --fold {fold}: no evaluation runs of that fold in {project / 'mlflow.db'}")
        with chromium(1600, 900) as driver:
            query = urllib.parse.quote("tags.scored = 'true' and tags.dvc_exp = 'workspace'")
            driver.get(f"{base}/#/experiments/{eid}/runs?workflowType=machine_learning&searchFilter={query}")
            wait_for(driver, lambda d: all(n in _text(d) for n in variants), timeout=120, what="the scored runs")
            _close_assistant(driver)
            _click(driver, "button", "Group by")
            _click(driver, "[role=menuitemcheckbox]", "fold")
            driver.find_element("css selector", "body").send_keys(Keys.ESCAPE)
            for metric in ("t_rel", "r_rel"):
                if not driver.find_elements("css selector", "input[placeholder='Search columns']"):
                    _click(driver, "button", "Columns")
                box = driver.find_element("css selector", "input[placeholder='Search columns']")
                box.send_keys(Keys.CONTROL, "a")
                box.send_keys(Keys.BACKSPACE)  # clear() bypasses React's change events
                box.send_keys(metric)
                time.sleep(1)
                # the search highlights its match, so 'sim3.t_rel' also holds an element reading 't_rel':
                # take the one whose parent reads the metric's name alone
                driver.find_element(
                    "xpath", f"//*[normalize-space(.)='{metric}' and normalize-space(..)='{metric}']"
                ).click()
            driver.find_element("css selector", "body").send_keys(Keys.ESCAPE)
            time.sleep(1)
            _widen(driver, "attributes.`Run Name`", 130)  # `r00/simultaneous_L_beta/s0/evaluate` in full
            _widen(driver, "attributes.`Dataset`", -170)  # room for the metrics
            _widen(driver, "attributes.`Models`", -40)
            ActionChains(driver).move_to_element(driver.find_element("css selector", "h2, h1")).perform()  # no tooltip
            time.sleep(2)
            driver.save_screenshot(str(out / "mlflow_runs.png"))
            run_id = ids[variants[0]]
            driver.get(f"{base}/#/experiments/{eid}/runs/{run_id}?workflowType=machine_learning")
            wait_for(driver, lambda d: "t_rel" in _text(d), timeout=60, what="the run page")
            _close_assistant(driver)
            driver.save_screenshot(str(out / "mlflow_run.png"))
        with chromium(1500, 1000) as driver:
            chosen = urllib.parse.quote(json.dumps([ids[n] for n in variants]))
            experiments = urllib.parse.quote(json.dumps([eid]))
            driver.get(f"{base}/#/compare-runs?runs={chosen}&experiments={experiments}&workflowType=machine_learning")
            wait_for(driver, lambda d: all(n in _text(d) for n in variants), timeout=60, what="the compare view")
            _close_assistant(driver)
            # the run names over the metrics table: the plots (of no run names), params and tags folded away
            _collapse(driver, "Visualizations", "Parameters", "Artifacts", "Tags")
            ActionChains(driver).move_to_element(driver.find_element("css selector", "h2, h1")).perform()
            time.sleep(1)
            driver.save_screenshot(str(out / "mlflow_compare.png"))
        with chromium(1600, 900) as driver:  # a fresh profile: the runs page keeps its grouping per browser
            query = urllib.parse.quote(
                f"tags.stage = 'evaluate' and tags.fold = '{fold}' and tags.dvc_exp = 'workspace'"
            )
            driver.get(f"{base}/#/experiments/{eid}/runs?workflowType=machine_learning&searchFilter={query}")
            wait_for(driver, lambda d: all(n in _text(d) for n in variants), timeout=120, what="the evaluation runs")
            _close_assistant(driver)
            # the chart view (its radio input is hidden behind the toggle's icon): a bar per run of each metric
            driver.execute_script("arguments[0].click()", driver.find_element("css selector", "[value=CHART]"))
            box = wait_for(
                driver,
                lambda d: d.find_elements("css selector", "input[placeholder='Search metric charts']"),
                what="the chart view",
            )[0]
            box.send_keys("t_rel")
            time.sleep(3)
            ActionChains(driver).move_to_element(driver.find_element("css selector", "h2, h1")).perform()
            time.sleep(1)
            driver.save_screenshot(str(out / "mlflow_chart.png"))
        with chromium(1400, 1000) as driver:
            driver.get((project / "reports" / "report.html").as_uri())
            wait_for(driver, lambda d: "t_rel" in _text(d), timeout=60, what="the report")
            driver.save_screenshot(str(out / "report.png"))


if __name__ == "__main__":
    main()
