"""The whole pipeline end to end: a tiny `dvc repro` in a temporary copy of the repository.

One module-scoped project (tiny synthetic world, tiny training) goes through, in order:
1. two folds as two concurrent `dvc repro -s` processes (after the shared data stages), then the
   report: no run and no metric lost in the one MLflow store;
2. a second `dvc repro` does nothing;
3. `mlflow server` on 127.0.0.1 against that store: its REST API lists one evaluated run per fold
   and finetune run, each with t_rel and r_rel and its trajectory artifact;
4. changing an evaluate param reruns only the evaluations and the report, never the training;
   changing one run's steps reruns only that run; adding a fold runs only that fold's stages (and
   the report, and every features stage: a fold's tables are whole frames);
5. `dvc exp run -S key=value` lands in the same MLflow store; docs/comparing.md's DVC recipes
   (`dvc exp run`, `dvc exp show`, `dvc metrics diff`, `dvc plots diff`) run as copied;
6. a second training seed runs only its own stages (and the report), through `wganvo repro --jobs 2`
   (stages side by side), and the MLflow runs table groups the evaluations by fold and method with
   t_rel averaged over the seeds.
"""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
import urllib.parse
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
BIN = Path(sys.executable).parent
FOLDS = ("03", "07")
RUNS = ("wganvo_L_beta", "only_vo_L_beta", "simultaneous_L_beta", "wganvo_L_p")

# Everything tiny: 3 sequences of 110 frames (about 120 m: the KITTI metric's 100 m segments exist).
OVERRIDES = {
    "data.sequences": ["00", "03", "07"],
    "data.synthetic.frames": 110,
    "data.synthetic.workers": 2,
    "features.features": 400,
    "triangulate.max_points": 64,
    "model.width": 0.125,
    "folds": list(FOLDS),
    "train.batch": 8,
    "train.device": "cpu",
    "pretrain.iterations": 4,
    "pretrain.checkpoint_every": 4,
    "pretrain.log_every": 2,
    "pretrain.sample_every": 4,
    "pretrain.snapshot_every": 2,
    "gan_quality.pairs": 16,
    "gan_quality.subsets": 2,
    "gan_quality.subset_size": 8,
    "finetune.iterations": {"wganvo_L_beta": 6, "only_vo_L_beta": 6, "simultaneous_L_beta": 4, "wganvo_L_p": 6},
    "finetune.checkpoint_every": 6,
    "finetune.log_every": 2,
    "evaluate.timing_frames": 3,
    "evaluate.warmup": 1,
    "evaluate.throughput_batch": 8,
}

pytestmark = pytest.mark.slow


def _env(project: Path) -> dict[str, str]:
    env = {k: v for k, v in os.environ.items() if not k.startswith(("MLFLOW_", "DVC_"))}
    env["PATH"] = f"{BIN}{os.pathsep}{env.get('PATH', '')}"
    env["GIT_AUTHOR_NAME"] = env["GIT_COMMITTER_NAME"] = "test"
    env["GIT_AUTHOR_EMAIL"] = env["GIT_COMMITTER_EMAIL"] = "test@example.com"
    return env


def sh(project: Path, *args: str, check: bool = True, timeout: float = 600) -> subprocess.CompletedProcess:
    result = subprocess.run(args, cwd=project, env=_env(project), capture_output=True, text=True, timeout=timeout)
    if check and result.returncode != 0:
        raise AssertionError(f"{' '.join(args)} exited {result.returncode}:\n{result.stdout}\n{result.stderr}")
    return result


def dvc(project: Path, *args: str, **kw) -> subprocess.CompletedProcess:
    return sh(project, str(BIN / "dvc"), "--wait-for-lock", *args, **kw)


def set_params(params: Path, overrides: dict) -> None:
    """Change keys of params.yaml in place, keeping its comments (ruamel round trip, as DVC edits it)."""
    from ruamel.yaml import YAML

    yaml = YAML()
    yaml.preserve_quotes = True
    data = yaml.load(params.read_text())
    for dotted, value in overrides.items():
        node = data
        *parents, key = dotted.split(".")
        for p in parents:
            node = node.setdefault(p, {})
        node[key] = value
    with params.open("w") as f:
        yaml.dump(data, f)


def ran_stages(output: str) -> list[str]:
    """Stage names DVC says it ran ("Running stage 'x':")."""
    return [line.split("'")[1] for line in output.splitlines() if line.startswith("Running stage '")]


def copy_repo(dst: Path) -> Path:
    """The repository's files (tracked and untracked, not ignored) in a fresh git repository."""
    listed = (
        subprocess.run(
            ["git", "ls-files", "-co", "--exclude-standard", "-z"], cwd=ROOT, capture_output=True, check=True
        )
        .stdout.decode()
        .split("\0")
    )
    for name in filter(None, listed):
        src = ROOT / name
        if src.is_file():
            (dst / name).parent.mkdir(parents=True, exist_ok=True)
            shutil.copy2(src, dst / name)
    sh(dst, "git", "init", "-q", "-b", "main")  # the branch the docs' recipes name
    return dst


def commit(project: Path, message: str) -> None:
    sh(project, "git", "add", "-A")
    sh(project, "git", "commit", "-q", "-m", message, "--allow-empty")


@pytest.fixture(scope="module")
def project(tmp_path_factory):
    """A tiny pipeline run: the shared data stages, then both folds concurrently, then the report."""
    if shutil.which("git") is None:
        pytest.skip("git is needed for DVC")
    project = copy_repo(tmp_path_factory.mktemp("pipeline"))
    set_params(project / "params.yaml", OVERRIDES)
    commit(project, "tiny pipeline")
    dvc(project, "repro", "triangulate", "mirror")
    # Two folds as two concurrent processes sharing the MLflow store (and the workspace).
    procs = []
    for fold in FOLDS:
        stages = [f"pretrain@{fold}-0"] + [f"finetune@{fold}-{r}-0" for r in RUNS]
        stages += [f"evaluate@{fold}-{r}-0" for r in RUNS] + [f"baselines@{fold}", f"gan_quality@{fold}-0"]
        procs.append(
            subprocess.Popen(
                [str(BIN / "dvc"), "--wait-for-lock", "repro", "-s", *stages],
                cwd=project,
                env=_env(project),
                stdout=subprocess.PIPE,
                stderr=subprocess.STDOUT,
                text=True,
            )
        )
    for proc in procs:
        out, _ = proc.communicate(timeout=900)
        assert proc.returncode == 0, out
    report = dvc(project, "repro")
    assert ran_stages(report.stdout) == ["report"], report.stdout
    return project


def _store(project: Path) -> str:
    return f"sqlite:///{project / 'mlflow.db'}"


def test_outputs_and_no_lost_metric(project):
    summary = json.loads((project / "reports/summary.json").read_text())
    for fold in FOLDS:
        methods = set(summary["folds"][fold])
        assert methods == set(RUNS) | {"constant_motion", "classical_mono", "classical_stereo"}
        for run in RUNS:
            assert (project / f"eval/{fold}/{run}/s0/trajectory.txt").is_file()
        for run in RUNS:  # one seed: a mean, and no interval
            entry = summary["seeds"][fold][run]["t_rel"]
            assert entry["n"] == 1 and entry["low"] is None and entry["high"] is None
    html = (project / "reports/report.html").read_text()
    assert "data:image/png;base64," in html and "Types of training" in html
    assert "One seed: no interval over seeds exists" in html
    for fold in FOLDS:  # the GAN's snapshots (steps 2 and 4) measured on the fold's Only-VO trunk
        quality = json.loads((project / f"models/pretrain/{fold}/s0/quality.json").read_text())
        assert sorted(quality["snapshots"], key=int) == ["2", "4"]
        assert summary["gan_quality"][fold]["0"]["kid"] == quality["last"]["kid"]
    assert "The GAN's samples: KID and pose plausibility" in html
    lock = (project / "dvc.lock").read_text()
    for fold in FOLDS:
        for run in RUNS:
            assert f"evaluate@{fold}-{run}-0:" in lock  # both concurrent writers' stages were recorded


def test_second_repro_does_nothing(project):
    again = dvc(project, "repro")
    assert ran_stages(again.stdout) == [], again.stdout
    assert dvc(project, "status").stdout.strip().endswith("Data and pipelines are up to date.")


BASELINES = ("constant_motion", "classical_mono", "classical_stereo")


def test_mlflow_runs_through_the_rest_api_and_in_a_real_browser(project, tmp_path):
    """The MLflow server shows the runs as a newcomer should find them: training runs with their
    datasets and model, and every scored method of every fold (evaluations and baselines) side by
    side in the runs table of a real browser, each run page with its metrics and artifacts."""
    from tests.browser import chromium, get_json, mlflow_server, post_json, wait_for

    with mlflow_server(BIN / "mlflow", _store(project), project, _env(project)) as base:
        experiment = get_json(f"{base}/api/2.0/mlflow/experiments/get-by-name?experiment_name=wganvo")["experiment"]
        eid = experiment["experiment_id"]
        assert {"key": "mlflow.experimentKind", "value": "custom_model_development"} in experiment["tags"]
        runs = post_json(f"{base}/api/2.0/mlflow/runs/search", {"experiment_ids": [eid], "max_results": 500})["runs"]
        by_name = {}
        for run in runs:
            tags = {t["key"]: t["value"] for t in run["data"].get("tags", [])}
            metrics = {m["key"]: m["value"] for m in run["data"].get("metrics", [])}
            by_name.setdefault(run["info"]["run_name"], []).append((run, tags, metrics))
        scored = {}
        for fold in FOLDS:
            for name in RUNS:
                ((train, tags, metrics),) = by_name[f"{fold}/{name}/s0"]  # one training run per fold, run and seed
                assert "pose_loss" in metrics and "system/cpu_utilization_percentage" in metrics
                assert train["inputs"]["dataset_inputs"] and tags["dvc_exp"] == "workspace" and tags["seed"] == "0"
                assert tags["mlflow.source.git.commit"] and tags["dvc_stage"] == f"finetune@{fold}-{name}-0"
                ((evaluation, etags, emetrics),) = by_name[f"{fold}/{name}/s0/evaluate"]
                assert etags["training_run_id"] == train["info"]["run_id"] and {"t_rel", "r_rel"} <= set(emetrics)
                assert etags["seed"] == "0"
                scored[f"{fold}/{name}/s0/evaluate"] = evaluation["info"]["run_id"]
            ((pretrain, ptags, _),) = by_name[f"{fold}/pretrain/s0"]
            assert ptags["seed"] == "0" and ptags["dvc_stage"] == f"pretrain@{fold}-0"
            for name in BASELINES:
                ((baseline, btags, bmetrics),) = by_name[f"{fold}/{name}"]
                assert btags["scored"] == "true" and "t_rel" in bmetrics
                scored[f"{fold}/{name}"] = baseline["info"]["run_id"]
        models = post_json(f"{base}/api/2.0/mlflow/logged-models/search", {"experiment_ids": [eid]})["models"]
        assert len(models) == len(FOLDS) * len(RUNS)  # a pose model (pyfunc) per training run

        with chromium() as driver:
            query = urllib.parse.quote("tags.scored = 'true'")
            driver.get(f"{base}/#/experiments/{eid}/runs?workflowType=machine_learning&searchFilter={query}")
            text = wait_for(
                driver,
                lambda d: (
                    (t := d.execute_script("return document.body.innerText")) and all(n in t for n in scored) and t
                ),
                timeout=90,
                what="every scored run",
            )
            driver.save_screenshot(str(tmp_path / "mlflow_runs.png"))
            assert f"{2 * len(scored)} matching runs" not in text  # the training runs are not in this view
            run_id = scored[f"{FOLDS[0]}/wganvo_L_beta/s0/evaluate"]
            driver.get(f"{base}/#/experiments/{eid}/runs/{run_id}?workflowType=machine_learning")
            wait_for(
                driver,
                lambda d: "t_rel" in d.execute_script("return document.body.innerText"),
                timeout=60,
                what="the run page's metrics",
            )
            driver.save_screenshot(str(tmp_path / "mlflow_run.png"))
            driver.get(f"{base}/#/experiments/{eid}/runs/{run_id}/artifacts?workflowType=machine_learning")
            wait_for(
                driver,
                lambda d: (
                    "trajectory.txt" in d.execute_script("return document.body.innerText") or _expand_evaluation(d)
                ),
                timeout=60,
                what="the run's artifacts",
            )
            driver.save_screenshot(str(tmp_path / "mlflow_artifacts.png"))


def _expand_evaluation(driver) -> bool:
    """Open the artifact tree's `evaluation` folder (clicked once it is shown); False until its files show."""
    for node in driver.find_elements("xpath", "//*[normalize-space(text())='evaluation']"):
        try:
            node.click()
        except Exception:  # not clickable yet
            pass
    return False


def _changed(status: str) -> set[str]:
    """Stage names in `dvc status` output (unindented lines ending with ':')."""
    return {line[:-1] for line in status.splitlines() if line and not line[0].isspace() and line.endswith(":")}


def test_an_evaluate_param_reruns_only_evaluations(project):
    set_params(project / "params.yaml", {"evaluate.warmup": 2})
    status = dvc(project, "status").stdout
    changed = sorted(_changed(status))
    # status names the stages whose own deps changed; the report follows them on `dvc repro`
    # (the exp run below checks what actually reruns)
    assert changed == sorted(f"evaluate@{f}-{r}-0" for f in FOLDS for r in RUNS), status
    # one run's own param (its steps) reruns only that run in every fold, not the other variants
    set_params(project / "params.yaml", {"evaluate.warmup": 1, "finetune.iterations.simultaneous_L_beta": 5})
    changed = sorted(_changed(dvc(project, "status").stdout))
    assert changed == sorted(f"finetune@{f}-simultaneous_L_beta-0" for f in FOLDS), changed
    set_params(project / "params.yaml", {"finetune.iterations.simultaneous_L_beta": 4})
    # and adding a fold touches nothing of the existing folds' training and evaluation; every features
    # stage reads `folds` (a fold's tables are whole frames, the others' triangulation's windows:
    # data/keypoints.py), so each is listed and re-detects
    set_params(project / "params.yaml", {"evaluate.warmup": 1, "folds": ["03", "07", "00"]})
    status = dvc(project, "status").stdout
    changed = _changed(status)
    assert changed, status
    assert all("@00" in s or s == "report" or s.startswith("features@") for s in changed), status
    set_params(project / "params.yaml", {"folds": list(FOLDS)})
    assert dvc(project, "status").stdout.strip().endswith("Data and pipelines are up to date.")


def test_dvc_exp_run_lands_in_the_same_store(project):
    from mlflow.tracking import MlflowClient

    client = MlflowClient(tracking_uri=_store(project))
    experiment = client.get_experiment_by_name("wganvo").experiment_id
    before = len(client.search_runs([experiment], "tags.stage = 'report'"))
    commit(project, "after the first run")
    exp = dvc(project, "exp", "run", "-S", "evaluate.warmup=2", timeout=900)
    assert sorted(ran_stages(exp.stdout)) == sorted([f"evaluate@{f}-{r}-0" for f in FOLDS for r in RUNS] + ["report"])
    reports = client.search_runs([experiment], "tags.stage = 'report'")
    assert len(reports) == before + 1
    (name,) = {r.data.tags["dvc_exp"] for r in reports} - {"workspace"}  # the experiment's name, for the UI
    # The experiment's evaluations are runs of their own, tagged with it; the first run's stay as they were.
    ours = client.search_runs([experiment], f"tags.stage = 'evaluate' and tags.dvc_exp = '{name}'")
    theirs = client.search_runs([experiment], "tags.stage = 'evaluate' and tags.dvc_exp = 'workspace'")
    assert len(ours) == len(FOLDS) * len(RUNS) and len(theirs) >= len(FOLDS) * len(RUNS)
    assert all(r.data.params["evaluate.warmup"] == "2" for r in ours)
    assert all(r.data.params["evaluate.warmup"] != "2" for r in theirs)
    training = client.search_runs([experiment], "tags.stage = 'finetune'")
    assert all("t_rel" not in r.data.metrics for r in training)  # no later stage writes a training run


def test_the_docs_dvc_recipes_run_as_copied(project, tmp_path):
    """docs/comparing.md's DVC block, line by line as a user copies it, on this project: the commit of
    the finished run (metrics and plots are git-tracked, cache: false), the experiment, `dvc exp show`
    with each `--keep` (its columns), `dvc metrics diff` (the headline's changed means) and
    `dvc plots diff` (both revisions' trajectories and curves)."""
    from tests.test_readme import commands

    text = (ROOT / "docs" / "comparing.md").read_text()
    block = text.split("## Comparing experiments: DVC", 1)[1].split("```bash\n", 1)[1].split("```", 1)[0]
    copied = [c for row in block.splitlines() for c in commands(row)]
    assert copied[:2] == [["git", "add", "-A"], ["git", "commit", "-m", "default run"]], block
    for command in copied[:2]:  # the finished run committed: dvc.lock and the git-tracked metrics and plots
        sh(project, *command)
    lines = [c for c in copied if c[:1] == ["dvc"]]
    assert [line[1:3] for line in lines] == [
        ["exp", "run"],
        ["exp", "show"],
        ["exp", "show"],
        ["metrics", "diff"],
        ["plots", "diff"],
    ], block
    env = _env(project) | {"COLUMNS": "1000"}  # a wide terminal: rich's table keeps every kept column
    out = {}
    for i, line in enumerate(lines):
        result = subprocess.run(
            [str(BIN / "dvc"), *line[1:]], cwd=project, env=env, capture_output=True, text=True, timeout=900
        )
        assert result.returncode == 0, (line, result.stdout, result.stderr)
        out[i] = result.stdout
    name = lines[0][lines[0].index("-n") + 1]
    means = [f"mean.{r}.t_rel" for r in RUNS]
    assert name in out[1] and all(m in out[1] for m in means), out[1]
    assert "folds.07" not in out[1] and "seeds." not in out[1], out[1]
    assert name in out[2] and all(f"folds.03.{r}.t_rel" in out[2] for r in RUNS), out[2]
    assert "folds.07" not in out[2] and "mean." not in out[2], out[2]
    # metrics diff: a row per changed headline metric, old and new value
    assert "reports/summary.json" in out[3] and all(m in out[3] for m in means), out[3]
    # plots diff: one page with both revisions' series
    index = project / "dvc_plots" / "index.html"
    assert index.is_file(), out[4]
    page = index.read_text()
    assert "var spec = {};" not in page, page  # an empty plot: a revision without the data (git-ignored)
    for rev in ("main", name):
        assert f'"rev": "{rev}"' in page, rev
    for series in ("trajectory", "t_rel_by_length"):
        assert f'id = "eval_03_wganvo_L_beta_s0_series_{series}_csv"' in page, series


def test_timings_prints_where_the_last_repro_went(project):
    result = sh(project, str(BIN / "wganvo"), "timings", "--each")
    assert "last repro:" in result.stdout and "report" in result.stdout
    assert "of which DVC itself" in result.stdout


def test_results_writes_the_runs_figures_from_its_outputs(project, tmp_path):
    """`wganvo results` on the real run: the headline is summary.json's, the timings `wganvo timings`' last repro."""
    from tests.results_tables import block, tables

    page, readme = tmp_path / "docs" / "results.md", tmp_path / "README.md"
    readme.write_text("<!-- results:tiny:headline -->\n<!-- /results:tiny:headline -->\n")
    wganvo = str(BIN / "wganvo")
    sh(project, wganvo, "results", "--section", "tiny", "--out", str(page), "--readme", str(readme))
    section = block(page.read_text(), "tiny")
    summary = json.loads((project / "reports/summary.json").read_text())
    headline = tables(section)[0]
    for fold in FOLDS:
        t_rel = summary["folds"][fold]["wganvo_L_beta"]["t_rel"]
        assert headline[("wganvo_L_beta", f"{fold} t_rel (%)")] == ("–" if t_rel is None else f"{t_rel:.2f}")
    assert tables(block(readme.read_text(), "tiny:headline"))[0].items() <= headline.items()
    stages = sh(project, wganvo, "timings").stdout.splitlines()[0].split()[2]  # "last repro: N stages, ..."
    commit = sh(project, "git", "rev-parse", "--short", "HEAD").stdout.strip()
    run = next(line for line in section.splitlines() if line.startswith("**Run:**"))
    assert f"commit `{commit}`" in run and f"; {stages} stage" in run and "folds 03, 07" in run, run
    assert (page.parent / "images/results/tiny/trajectories_03.png").is_file()


def test_a_second_seed_runs_only_its_own_stages_and_groups_in_the_mlflow_ui(project, tmp_path):
    """seeds [0] -> [0, 1]: DVC runs the seed-1 pretrain, finetune, gan_quality and evaluate stages and the report,
    nothing of seed 0; the report has intervals over two seeds; MLflow's runs table, grouped by the
    fold and method tags, shows each group's two seeds and their average t_rel."""
    set_params(project / "params.yaml", {"seeds": [0, 1]})
    seed1 = {f"{stage}@{f}-1" for stage in ("pretrain", "gan_quality") for f in FOLDS}
    seed1 |= {f"{stage}@{f}-{r}-1" for stage in ("finetune", "evaluate") for f in FOLDS for r in RUNS}
    status = dvc(project, "status").stdout
    assert _changed(status) == seed1 | {"report"}, status  # the report: its `seeds` param
    # `wganvo repro`: the same stages as `dvc repro` would run, two at a time, one repro for `wganvo timings`
    result = sh(project, str(BIN / "wganvo"), "repro", "--jobs", "2", timeout=900)
    ran = [line.split()[1] for line in (result.stdout + result.stderr).splitlines() if line.startswith("ran ")]
    assert sorted(ran) == sorted(seed1 | {"report"}), result.stdout + result.stderr
    timings = sh(project, str(BIN / "wganvo"), "timings", "--each").stdout
    assert f"last repro: {len(seed1) + 1} stages, up to 2 at once (`wganvo repro --jobs 2`)" in timings, timings
    assert dvc(project, "status").stdout.strip().endswith("Data and pipelines are up to date.")
    summary = json.loads((project / "reports/summary.json").read_text())
    for fold in FOLDS:
        assert summary["seeds"][fold]["wganvo_L_beta"]["t_rel"]["n"] == 2
    assert summary["comparisons"]["wganvo_L_beta_vs_only_vo_L_beta"]["t_rel"]["n"] == 2 * len(FOLDS)

    from tests.browser import chromium, get_json, grouped_rows, mlflow_server, pick_from_menu, post_json, wait_for

    search = "tags.stage = 'evaluate' and tags.dvc_exp = 'workspace'"
    with mlflow_server(BIN / "mlflow", _store(project), project, _env(project)) as base:
        eid = get_json(f"{base}/api/2.0/mlflow/experiments/get-by-name?experiment_name=wganvo")["experiment"][
            "experiment_id"
        ]
        body = {"experiment_ids": [eid], "filter": search, "max_results": 500}
        expected: dict[str, list[float]] = {}
        for run in post_json(f"{base}/api/2.0/mlflow/runs/search", body)["runs"]:
            tags = {t["key"]: t["value"] for t in run["data"]["tags"]}
            metrics = {m["key"]: m["value"] for m in run["data"].get("metrics", [])}
            expected.setdefault(f"Group: fold: {tags['fold']}, method: {tags['method']}", []).append(metrics["t_rel"])
            assert tags["seed"] in ("0", "1")
        assert len(expected) == len(FOLDS) * len(RUNS) and all(len(v) == 2 for v in expected.values())
        with chromium(width=2400, height=2400) as driver:  # every group drawn (the grid draws only what shows)
            query = urllib.parse.quote(search)
            driver.get(f"{base}/#/experiments/{eid}/runs?workflowType=machine_learning&searchFilter={query}")
            wait_for(
                driver,
                lambda d: f"{FOLDS[0]}/wganvo_L_beta/s1/evaluate" in d.execute_script("return document.body.innerText"),
                timeout=90,
                what="the seed-1 evaluations",
            )
            pick_from_menu(driver, "Group by", "fold")
            pick_from_menu(driver, "Group by", "method")
            pick_from_menu(driver, "Columns", "t_rel")
            groups = wait_for(
                driver,
                lambda d: len(rows := grouped_rows(d)) == len(expected) and rows,
                timeout=60,
                what="a group per fold and method",
            )
            driver.save_screenshot(str(tmp_path / "mlflow_grouped.png"))
        for label, count, shown in groups:
            assert count == 2, (label, shown)
            mean = sum(expected[label]) / 2
            assert abs(shown - mean) <= 0.01 * max(1.0, abs(mean)), (label, shown, expected[label])
