"""The README's screenshots, taken from a real run: the MLflow UI over a project's store and its report.

    python docs/screenshots.py --project PATH_OF_A_FINISHED_DVC_REPRO [--out docs/images]

Serves `<project>/mlflow.db` with `mlflow server` on a free loopback port and opens it in the
headless Chromium of the browser tests (both from tools/browser.py, as the pipeline test uses them),
and saves: the scored runs of every fold (`tags.scored = 'true'`), an evaluation run's page, the
compare view of fold 03's four variants, and the top of `reports/report.html`.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
import urllib.parse
from pathlib import Path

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


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--project", type=Path, required=True)
    parser.add_argument("--out", type=Path, default=Path(__file__).parent / "images")
    parser.add_argument("--fold", default="03")
    args = parser.parse_args()
    project, out = args.project.resolve(), args.out
    if not (project / "mlflow.db").is_file() or not (project / "reports" / "report.html").is_file():
        sys.exit(f"error: {project}: no mlflow.db and reports/report.html (run `dvc repro` there first)")
    out.mkdir(parents=True, exist_ok=True)
    store = f"sqlite:///{project / 'mlflow.db'}"
    with mlflow_server(Path(sys.executable).parent / "mlflow", store, project) as base:
        eid = get_json(f"{base}/api/2.0/mlflow/experiments/get-by-name?experiment_name=wganvo")["experiment"][
            "experiment_id"
        ]
        runs = post_json(
            f"{base}/api/2.0/mlflow/runs/search",
            {"experiment_ids": [eid], "max_results": 1000, "filter": "tags.dvc_exp = 'workspace'"},
        )["runs"]
        ids = {r["info"]["run_name"]: r["info"]["run_id"] for r in runs if r["info"]["status"] == "FINISHED"}
        variants = [n for n in ids if n.startswith(f"{args.fold}/") and n.endswith("/evaluate")]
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
            time.sleep(2)
            driver.save_screenshot(str(out / "mlflow_runs.png"))
            run_id = ids[min(n for n in variants if n.startswith(f"{args.fold}/wganvo_L_beta/"))]  # its first seed
            driver.get(f"{base}/#/experiments/{eid}/runs/{run_id}?workflowType=machine_learning")
            wait_for(driver, lambda d: "t_rel" in _text(d), timeout=60, what="the run page")
            _close_assistant(driver)
            driver.save_screenshot(str(out / "mlflow_run.png"))
            chosen = urllib.parse.quote(json.dumps([ids[n] for n in sorted(variants)]))
            experiments = urllib.parse.quote(json.dumps([eid]))
            driver.get(f"{base}/#/compare-runs?runs={chosen}&experiments={experiments}&workflowType=machine_learning")
            wait_for(driver, lambda d: "t_rel" in _text(d), timeout=60, what="the compare view")
            _close_assistant(driver)
            driver.save_screenshot(str(out / "mlflow_compare.png"))
        with chromium(1400, 1000) as driver:
            driver.get((project / "reports" / "report.html").as_uri())
            wait_for(driver, lambda d: "t_rel" in _text(d), timeout=60, what="the report")
            driver.save_screenshot(str(out / "report.png"))
    for name in ("mlflow_runs", "mlflow_run", "mlflow_compare", "report"):
        print(out / f"{name}.png")


if __name__ == "__main__":
    main()
