"""report: tables in the paper's layout, summary.json, self-contained HTML, figures, learning check."""

from __future__ import annotations

import json
import re
from pathlib import Path

import numpy as np
import pytest

from tests.evaluation import _plane_world
from wganvo.data.kitti import write_poses
from wganvo.errors import DataError
from wganvo.evaluation.baselines.sequence import METHODS as BASELINES
from wganvo.evaluation.baselines.sequence import REPORTED_ALIGNMENT
from wganvo.evaluation.collect import collect
from wganvo.evaluation.report import ReportInputs, build_report
from wganvo.evaluation.scoring import metrics_dict, score_method, split_numbers
from wganvo.fsutil import write_json
from wganvo.geometry.se3 import accumulate, make_pose, relative_poses

RUNS = ("wganvo_L_beta", "only_vo_L_beta", "simultaneous_L_beta", "wganvo_L_p")
# per-frame scale error of each method's translation: a controlled ranking
SCALE_ERROR = {
    "wganvo_L_beta": 0.03,
    "only_vo_L_beta": 0.06,
    "simultaneous_L_beta": 0.10,
    "wganvo_L_p": 0.02,
    "classical_stereo": 0.005,
    "classical_mono": 0.5,  # a wrong global scale: only Sim(3) alignment makes it good
    "constant_motion": 0.0,
}


def _estimate(gt: np.ndarray, method: str, seed: int = 0) -> np.ndarray:
    rel = relative_poses(gt).copy()
    rel[:, :3, 3] *= 1 + SCALE_ERROR[method] + 0.01 * seed  # each seed a little worse
    if method == "constant_motion":  # straight on at the mean step
        step = np.linalg.norm(rel[:, :3, 3], axis=1).mean()
        rel = np.broadcast_to(make_pose(np.eye(3), np.array([0, 0, step])), rel.shape)
    return accumulate(rel)


def make_eval_tree(root: Path, folds=("03", "07"), runs=RUNS, frames: int = 90, seeds=(0,)) -> Path:
    """eval/XX/<run>/sN/ and eval/XX/baselines/ as the evaluate and baselines stages write them."""
    for k, fold in enumerate(folds):
        gt = _plane_world.trajectory(frames, speed=1.5, yaw_rate=0.01 * (k + 1))
        write_poses(root / "poses" / f"{fold}.txt", gt)
        for run, seed in ((r, s) for r in runs for s in seeds):
            folder = root / "eval" / fold / run / f"s{seed}"
            est = _estimate(gt, run, seed)
            write_poses(folder / "trajectory.txt", est)
            timing = {"ms_mean": 2.0, "fps": 500.0}
            numbers, info = split_numbers(metrics_dict(score_method(gt, est, run), fold, {"timing": timing}))
            write_json(folder / "metrics.json", numbers)
            write_json(folder / "info.json", info)
            write_json(folder / "timings.json", {"ms_per_frame": list(np.linspace(1.5, 2.5, 20))})
        folder = root / "eval" / fold / "baselines"
        metrics, infos, timings = {}, {}, {}
        for name in BASELINES:
            est = _estimate(gt, name)
            write_poses(folder / "trajectories" / f"{name}.txt", est)
            score = score_method(gt, est, name, REPORTED_ALIGNMENT[name])
            counts = {"counts": {"pairs": 89, "failures": 1}}
            metrics[name], infos[name] = split_numbers(metrics_dict(score, fold, counts))
            if name != "constant_motion":
                timings[name] = {"ms_per_frame": list(np.linspace(40, 80, 89))}
        write_json(folder / "metrics.json", metrics)
        write_json(folder / "info.json", infos)
        write_json(folder / "timings.json", timings)
    return root


@pytest.fixture(scope="module")
def built(tmp_path_factory):
    root = make_eval_tree(tmp_path_factory.mktemp("report"))
    results = collect(root / "eval", ("03", "07"), RUNS, 0)
    report = build_report(ReportInputs(results, root / "poses", "Test report"), root / "reports")
    return root, report


def test_summary_json_has_exactly_the_issue_shape(built):
    root, report = built
    data = json.loads((root / "reports" / "summary.json").read_text())
    assert set(data) == {"folds", "mean"}
    assert set(data["folds"]) == {"03", "07"}
    methods = set(RUNS) | set(BASELINES)
    for fold in ("03", "07"):
        assert set(data["folds"][fold]) == methods
        for entry in data["folds"][fold].values():
            assert set(entry) == {"t_rel", "r_rel"}
    assert set(data["mean"]) == methods
    # classical_mono is reported after Sim(3): its 50% scale error disappears
    mono = data["folds"]["03"]["classical_mono"]["t_rel"]
    assert mono < 1.0
    unaligned = json.loads((root / "eval/03/baselines/metrics.json").read_text())["classical_mono"]["unaligned"]
    assert unaligned["t_rel"] > 30
    # the mean is the arithmetic mean over folds
    w = [data["folds"][f]["wganvo_L_beta"]["t_rel"] for f in ("03", "07")]
    assert data["mean"]["wganvo_L_beta"]["t_rel"] == pytest.approx(np.mean(w))
    # 3% too long a step: 3% of each segment's chord, a little less than 3% of its path length
    assert data["folds"]["03"]["wganvo_L_beta"]["t_rel"] == pytest.approx(3.0, abs=0.1)


def test_tables_bold_the_best_and_skip_the_reference(built):
    root, report = built
    t = {f: {m: f"{v['t_rel']:.2f}" for m, v in d.items()} for f, d in report.summary["folds"].items()}
    md = (root / "reports" / "report.md").read_text()
    table2 = md[md.index("### Types of training") : md.index("### WGANVO against classical")]
    row03 = next(line for line in table2.splitlines() if line.startswith("| 03 "))
    cells = [c.strip() for c in row03.strip("|").split("|")]
    # Sequence | WGANVO t r | Only-VO t r | Simult t r | Constant motion t r
    assert cells[1] == f"**{t['03']['wganvo_L_beta']}**"  # the smallest scale error of the three
    assert cells[3] == t["03"]["only_vo_L_beta"] and cells[5] == t["03"]["simultaneous_L_beta"]
    assert not cells[7].startswith("**")  # constant motion: a reference, never bold
    assert "| **mean** |" in table2
    table3 = md[md.index("### Loss functions") : md.index("### Every metric")]
    row07 = next(line for line in table3.splitlines() if line.startswith("| 07 "))
    assert [c.strip() for c in row07.strip("|").split("|")][3] == f"**{t['07']['wganvo_L_p']}**"  # L_p wins
    table4 = md[md.index("### WGANVO against classical") : md.index("### Loss functions")]
    assert "Classical mono (Sim(3))" in table4 and "Classical stereo" in table4
    assert not re.search(r"\d\.\d\d \(", md)  # synthetic data: no published figures beside ours


def test_html_is_self_contained(built):
    root, report = built
    text = (root / "reports" / "report.html").read_text()
    assert "<table>" in text and "the paper&#x27;s Table 1" in text
    sources = re.findall(r'src="([^"]+)"', text)
    assert sources and all(s.startswith("data:image/png;base64,") for s in sources)
    assert not re.search(r"(href|src)=\"(https?:)?//", text)
    assert "@import" not in text and "<script" not in text
    names = set(report.figures)
    assert {"trajectories_03", "trajectories_07", "timing"} <= names
    for path in report.figures.values():
        assert path.is_file() and path.parent == root / "reports" / "figures"


def test_learning_check(built):
    _, report = built
    assert [c.fold for c in report.learning] == ["03", "07"]
    assert all(c.passed for c in report.learning)  # a 3% scale error against going straight on


def test_paper_figures_appear_on_kitti_data(tmp_path):
    root = make_eval_tree(tmp_path, folds=("03",))
    results = collect(root / "eval", ("03",), RUNS, 0)
    report = build_report(ReportInputs(results, root / "poses", data_source="kitti"), root / "reports")
    md = (root / "reports" / "report.md").read_text()
    assert "(8.96)" in md and "(5.70)" in md  # the paper's Table 1, WGANVO on 03, as published
    assert "(1.12)" in md and "(0.73)" in md  # its Table 2, ORB-SLAM2 mono and stereo on 03
    assert "(9.68)" in md  # its Table 3, L_p on 03
    synthetic = build_report(ReportInputs(results, root / "poses"), root / "synthetic")
    assert "(8.96)" not in (root / "synthetic" / "report.md").read_text()
    assert report.tables and synthetic.tables


def test_a_missing_evaluation_is_named(tmp_path):
    root = make_eval_tree(tmp_path, folds=("03",), runs=("wganvo_L_beta",))
    with pytest.raises(DataError, match="eval/03/only_vo_L_beta/s0/metrics.json"):
        collect(root / "eval", ("03",), ("wganvo_L_beta", "only_vo_L_beta"), 0)
    (root / "eval/03/baselines/trajectories/classical_stereo.txt").unlink()
    with pytest.raises(DataError, match="classical_stereo.txt"):
        collect(root / "eval", ("03",), ("wganvo_L_beta",), 0)


def test_a_sequence_shorter_than_100_m_is_named_not_failed(tmp_path):
    root = make_eval_tree(tmp_path, folds=("07",), frames=40)  # 58 m: no KITTI segment
    results = collect(root / "eval", ("07",), RUNS, 0)
    report = build_report(ReportInputs(results, root / "poses"), root / "reports")
    assert report.summary["folds"]["07"]["wganvo_L_beta"] == {"t_rel": None, "r_rel": None}
    assert report.summary["mean"]["wganvo_L_beta"] == {"t_rel": None, "r_rel": None}
    (check,) = report.learning
    assert not check.defined and not check.passed and check.verdict.startswith("undefined")
    md = (root / "reports" / "report.md").read_text()
    assert "07 are shorter than 100 m" in md


def test_one_method_without_a_segment_is_named_not_its_sequence(tmp_path):
    # the stereo baseline on a sequence whose right camera stops early: the sequence is long enough
    root = make_eval_tree(tmp_path, folds=("03",))
    results = collect(root / "eval", ("03",), RUNS, 0)
    results["03"].methods["classical_stereo"].metrics["unaligned"]["segments"] = 0
    md = (build_report(ReportInputs(results, root / "poses"), root / "reports").paths["report_md"]).read_text()
    assert "shorter than 100 m" not in md
    assert "No 100 m segment for classical_stereo on 03" in md


def test_the_report_in_a_real_browser(built, tmp_path):
    """Chromium opens report.html from disk: no console error, every image decodes, every table has
    its rows, and no request leaves the machine (a screenshot lands in the test's folder)."""
    from tests.browser import chromium, console_errors, external, requested_urls

    root, report = built
    with chromium() as driver:
        driver.get((root / "reports" / "report.html").as_uri())
        images = driver.execute_script(
            "return [...document.images].map(i => [i.complete, i.naturalWidth, i.naturalHeight, i.alt])"
        )
        tables = driver.execute_script(
            "return [...document.querySelectorAll('table')].map(t => t.querySelectorAll('tbody tr').length)"
        )
        heading = driver.find_element("tag name", "h1").text
        driver.save_screenshot(str(tmp_path / "report.png"))
        errors, urls = console_errors(driver), requested_urls(driver)
    assert heading == "Test report"
    assert len(images) == len(report.figures) and all(ok and w > 0 and h > 0 for ok, w, h, _ in images), images
    assert len(tables) >= 3 and all(rows > 0 for rows in tables), tables
    assert errors == []
    assert urls and external(urls) == []  # the page itself was requested, nothing else left the machine
    assert (tmp_path / "report.png").stat().st_size > 10_000


def _seed_report(root: Path, seeds: tuple[int, ...]):
    make_eval_tree(root, folds=("03", "07"), seeds=seeds)
    from wganvo.evaluation.collect import collect_seeds

    seed_results = collect_seeds(root / "eval", ("03", "07"), RUNS, seeds)
    results = collect(root / "eval", ("03", "07"), RUNS, seeds[0])
    inputs = ReportInputs(results, root / "poses", seed=seeds[0], seed_results=seed_results)
    return build_report(inputs, root / "reports")


def _numbers_or_null(node) -> bool:
    if isinstance(node, dict):
        return all(_numbers_or_null(v) for v in node.values())
    return node is None or (isinstance(node, int | float) and not isinstance(node, bool))


def test_one_seed_says_that_no_interval_exists(tmp_path):
    report = _seed_report(tmp_path, (0,))
    entry = report.summary["seeds"]["03"]["wganvo_L_beta"]["t_rel"]
    assert entry["n"] == 1 and entry["low"] is None and entry["high"] is None
    assert entry["mean"] == pytest.approx(report.summary["folds"]["03"]["wganvo_L_beta"]["t_rel"])
    vs = report.summary["comparisons"]["wganvo_L_beta_vs_only_vo_L_beta"]["t_rel"]
    assert vs["n"] == 2 and vs["low"] is not None  # two folds x one seed: two pairs
    assert _numbers_or_null(report.summary)  # a DVC metric
    md = (tmp_path / "reports" / "report.md").read_text()
    assert "One seed: no interval over seeds exists" in md
    assert "no interval (1 value: no interval from fewer than 2 seeds)" in md
    claim = json.loads((tmp_path / "reports" / "claim.json").read_text())
    assert claim["seeds"] == [0] and claim["t_rel"]["groups"][0]["reason"].startswith("1 value")
    assert {"seeds_t_rel", "paired_t_rel"} <= set(report.figures)


def test_several_seeds_give_intervals_and_paired_comparisons(tmp_path):
    report = _seed_report(tmp_path, (0, 1, 2))
    entry = report.summary["seeds"]["07"]["only_vo_L_beta"]["t_rel"]
    assert entry["n"] == 3 and entry["low"] < entry["mean"] < entry["high"]
    # every seed scales each method's steps the same, so WGANVO (3 %) beats Only-VO (6 %) on every pair
    vs = report.summary["comparisons"]["wganvo_L_beta_vs_only_vo_L_beta"]["t_rel"]
    assert vs["n"] == 6 and vs["mean"] < 0 and vs["high"] < 0 and vs["p_improvement"] == 1.0
    assert vs["p"] < 0.05  # Wilcoxon: all six differences negative (tied |d|: the normal approximation)
    lp = report.summary["comparisons"]["wganvo_L_p_vs_wganvo_L_beta"]["t_rel"]
    assert lp["mean"] < 0  # L_p (2 %) below L_beta (3 %)
    html = (tmp_path / "reports" / "report.html").read_text()
    assert "Seeds: means, intervals and paired comparisons" in html and "One seed" not in html
    assert "† 3 values: a bootstrap interval stays inside their range" in html  # the caveat of 3 seeds
    assert report.figures["seeds_t_rel"].is_file() and report.figures["paired_t_rel"].is_file()


def _table_row(md: str, title: str, end: str, label: str) -> list[str]:
    table = md[md.index(title) : md.index(end)]
    row = next(line for line in table.splitlines() if line.startswith(f"| {label} "))
    return [c.strip().strip("*") for c in row.strip("|").split("|")]


def test_the_frame_scale_table_stands_beside_the_others(built):
    root, report = built
    md = (root / "reports" / "report.md").read_text()
    assert "TartanVO's scoring" in md[: md.index("### Types of training")]  # the intro names it
    cells = _table_row(md, "### At ground-truth scale", "### Every metric", "03")
    # Sequence | WGANVO | Only-VO | Simult. | L_p | mono | stereo (t, r each) | constant motion (ref.)
    assert len(cells) == 1 + 2 * 7
    # every method's error is a per-frame length error (mono's 50 %): gone at ground-truth scale
    assert all(float(cells[k]) == pytest.approx(0, abs=0.01) for k in range(1, 13, 2))
    assert float(cells[13]) > 1  # constant motion: a straight line at the true speed through a turn
    metrics = json.loads((root / "eval/03/baselines/metrics.json").read_text())["classical_mono"]
    assert metrics["frame_scale"]["t_rel"] < 0.01 < 30 < metrics["unaligned"]["t_rel"]
    every = _table_row(md, "### Every metric", "### Learning check", "Sequence")
    wganvo = _table_row(md, "### Every metric", "### Learning check", "03 | wganvo_L_beta")
    frame = every.index("t_rel frame scale (%)")
    assert wganvo[frame] == "0.00" and float(wganvo[every.index("t_rel unaligned (%)")]) > 2


def test_evaluations_without_the_frame_scale_block_have_no_such_table(tmp_path):
    root = make_eval_tree(tmp_path, folds=("03",))
    for path in (root / "eval").rglob("metrics.json"):
        data = json.loads(path.read_text())
        blocks = data.values() if "baselines" in path.parts else [data]
        for block in blocks:
            block.pop("frame_scale")
        write_json(path, data)
    results = collect(root / "eval", ("03",), RUNS, 0)
    build_report(ReportInputs(results, root / "poses", "Old metrics"), root / "reports")
    md = (root / "reports" / "report.md").read_text()
    assert "### At ground-truth scale" not in md and "TartanVO" not in md
    assert _table_row(md, "### Every metric", "### Learning check", "03 | wganvo_L_beta")[7] == "–"


def _measured(steps, kids):
    """What quality.measure_snapshots returns, with made-up numbers: KID falling along the run."""
    out = []
    for step, value in zip(steps, kids, strict=True):
        labels = {"n": 80.0, "t_norm_median": 1.25, "forward_fraction": 1.0, "rotation_deg_median": 0.4}
        generated = {**labels, "t_norm_median": 0.9, "forward_fraction": 0.75, "t_forward_mean": 0.8}
        kid = {"kid": value, "subset_mean": value, "subset_std": 0.1 * value, "n_generated": 32, "n_real": 32}
        q = {
            "kid": {**kid, "features": 768, "standardized": True, "layer": "trunk"},
            "plausibility": {
                "generated": generated,
                "labels": labels,
                "generated_vs_labels": {"ks_t_norm": 0.5, "ks_t_forward": 0.4, "in_range_fraction": 0.6},
            },
        }
        from wganvo.evaluation.plausibility import quality_metrics

        out.append({"step": step, **q, "metrics": quality_metrics(q)})
    return out


def test_the_gans_sample_quality_beside_its_samples_in_summary_and_figure(tmp_path):
    from wganvo import layout
    from wganvo.evaluation.history import gan_quality
    from wganvo.evaluation.quality import quality_document, write_quality

    root = make_eval_tree(tmp_path)
    models = root / "models"
    for fold, seed, kids in (("03", 0, (2.0, 1.0, 0.5)), ("03", 1, (2.2, 1.1, 0.7)), ("07", 0, (1.8, 0.9, 0.4))):
        doc = quality_document(_measured((10, 20, 40), kids))
        write_quality(layout.quality(models, fold, seed), None, None, doc)
    grid = models / "pretrain/03/s0/samples.png"
    import cv2

    cv2.imwrite(str(grid), np.zeros((20, 40), np.uint8))
    quality = gan_quality(models, ("03", "07"), (0, 1))
    assert sorted(quality) == ["03", "07"] and sorted(quality["03"]) == [0, 1] and sorted(quality["07"]) == [0]
    results = collect(root / "eval", ("03", "07"), RUNS, 0)
    inputs = ReportInputs(results, root / "poses", "Test report", samples={"03": grid}, quality=quality)
    report = build_report(inputs, root / "reports")
    data = json.loads((root / "reports" / "summary.json").read_text())
    last = data["gan_quality"]["03"]["1"]
    assert last["step"] == 40 and last["kid"] == pytest.approx(0.7) and last["kid_std"] == pytest.approx(0.07)
    assert last["gen_t_norm_median"] == 0.9 and last["labels_t_norm_median"] == 1.25
    assert last["gen_forward_fraction"] == 0.75 and last["vs_labels_ks_t_norm"] == 0.5
    assert set(data["gan_quality"]["07"]) == {"0"} and _numbers_or_null(data)
    md = (root / "reports" / "report.md").read_text()
    section = md[md.index("### The GAN's samples: KID and pose plausibility") : md.index("## Figures")]
    assert "Only-VO model of the same fold and seed" in section
    assert "| 03 | 1 | 40 | 0.700 ± 0.070 | 0.90 | 1.25 | 75 | 0.40 | 0.50 |" in section
    # the sample grid's caption carries its GAN's numbers (seed 0, the tables' seed)
    caption = md[md.index("![samples_03]") :].split("\n\n")[1]
    assert "At generator step 40: KID 0.500 ± 0.050" in caption and "75 % of them forward" in caption
    assert report.figures["kid_curves"].is_file()
    assert "KID of every generator snapshot" in (root / "reports" / "report.html").read_text()
    # a quality.json that is not the stage's is named
    layout.quality(models, "07", 1).parent.mkdir(parents=True)
    layout.quality(models, "07", 1).write_text('{"kid": 1}')
    with pytest.raises(DataError, match=r"07/s1/quality.json: expected the gan_quality stage's"):
        gan_quality(models, ("07",), (1,))
