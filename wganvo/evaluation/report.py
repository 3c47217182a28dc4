"""The report: the paper's tables and figures from every evaluation of the pipeline.

Writes under `out` (atomically, file by file):

    report.md       Markdown; figures referenced as figures/*.png
    report.html     self-contained: CSS inline, every figure embedded as a base64 PNG, nothing fetched
    summary.json    {"folds": {fold: {method: {"t_rel", "r_rel"}}}, "mean": {method: {...}}}  (DVC metric),
                    "seeds": {fold: {method: {"t_rel": {"mean", "low", "high", "n"}, "r_rel": ...}}} and
                    "comparisons": {"<A>_vs_<B>": {"t_rel": {"mean", "low", "high", "n", "p",
                    "p_improvement"}, ...}}, "gan_quality": {fold: {seed: {"step", "kid", "kid_std",
                    ...}}} (the last generator snapshot's): numbers only, null where none exists
    claim.json      the seed statistics in full (stats.claim_summary per metric: values, seeds,
                    interval kind, the Wilcoxon method, and why an interval or a test is missing)
    figures/        trajectories_<fold>.png, timing.png, samples_<fold>.png, kid_curves.png,
                    curves_<fold>.png, seeds_t_rel.png, paired_t_rel.png

The tables, trajectories, samples and curves are of one training seed (`ReportInputs.seed`, the
first of `seeds`); the seed statistics (evaluation/stats.py) are over every seed: per fold and
method the mean and its bootstrap 95 % interval, and the paired comparisons of stats.DEFAULT_PAIRS
(same fold, same seed) with their interval, Wilcoxon p and probability of improvement. With one
seed they say that no interval exists.

Contents: the tables of types of training, of the classical baselines and of the losses (the
paper's Tables 1, 2 and 3), each with
the constant-motion reference and the mean over folds, the paper's published figures beside ours
on real KITTI data; every metric of every method (unaligned and Sim(3)); the learning check
(WGANVO at most half the error of constant motion on every held-out sequence); the GAN's sample
quality (the gan_quality stage: KID of its last snapshot on the Only-VO trunk and the motion the
Only-VO pose head reads from generated pairs, per fold and seed, also in the sample grids' captions,
and the KID along the pretraining); figures.
"""

from __future__ import annotations

import base64
import html
import math
import re
import shutil
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from wganvo.data.kitti import read_poses
from wganvo.evaluation.collect import FoldResults, cross_summary, observations, summary
from wganvo.evaluation.report_figures import fold_trajectories, kid_curves, timing_boxplot, training_curves
from wganvo.evaluation.seed_figures import paired_differences_figure, seed_intervals_figure
from wganvo.evaluation.stats import DEFAULT_PAIRS, claim_summary, group_estimates, paired_comparison
from wganvo.evaluation.tables import (
    CROSS_TABLE,
    FRAME_SCALE_TABLE,
    PAPER_TABLES,
    Table,
    build_table,
    plain_table,
    to_html,
    to_markdown,
)
from wganvo.fsutil import atomic_dir, atomic_open, atomic_path, write_json
from wganvo.layout import CLAIM

WGANVO = "wganvo_L_beta"
CONSTANT = "constant_motion"
LEARNING_FACTOR = 0.5  # the learning check: WGANVO's errors at most half of constant motion's
METHOD_ORDER = (
    "wganvo_L_beta",
    "only_vo_L_beta",
    "simultaneous_L_beta",
    "wganvo_L_p",
    "classical_stereo",
    "classical_mono",
    "constant_motion",
)

Curves = Mapping[str, Mapping[str, tuple[np.ndarray, np.ndarray]]]  # run -> key -> (steps, values)


@dataclass(frozen=True)
class ReportInputs:
    results: dict[str, FoldResults]  # from collect.collect
    gt_dir: Path  # KITTI poses/ folder: XX.txt per fold
    title: str = "WGANVO reproduction"
    data_source: str = "synthetic"  # the paper's figures are shown beside ours unless synthetic
    samples: Mapping[str, Path] = field(default_factory=dict)  # fold -> PNG grid of generated pairs
    cross: Mapping[tuple[str, str], FoldResults] = field(default_factory=dict)  # (fold, cross seq) -> results
    cross_gt: Mapping[str, Path] = field(default_factory=dict)  # cross seq -> its ground-truth pose file
    cross_source: str = ""  # the cross-evaluation folder (cross.root)
    curves: Mapping[str, Curves] = field(default_factory=dict)  # fold -> training curves
    seed: int = 0  # the training seed of `results` (tables, trajectories, samples, curves)
    seed_results: Mapping[int, Mapping[str, FoldResults]] = field(default_factory=dict)  # seed -> runs' results
    quality: Mapping[str, Mapping[int, Mapping[str, Any]]] = field(default_factory=dict)  # fold -> seed -> quality.json

    @property
    def show_paper(self) -> bool:
        return self.data_source != "synthetic"


@dataclass(frozen=True)
class LearningCheck:
    fold: str
    t_ratio: float  # WGANVO t_rel / constant motion t_rel
    r_ratio: float

    @property
    def defined(self) -> bool:
        """False where a score is missing (a sequence shorter than 100 m has no KITTI segment)."""
        return math.isfinite(self.t_ratio) and math.isfinite(self.r_ratio)

    @property
    def passed(self) -> bool:
        return self.defined and self.t_ratio <= LEARNING_FACTOR and self.r_ratio <= LEARNING_FACTOR

    @property
    def verdict(self) -> str:
        if not self.defined:
            return "undefined (no 100 m segment: the sequence is too short for the KITTI metric)"
        return "passed" if self.passed else "FAILED"


@dataclass(frozen=True)
class Report:
    tables: list[Table]
    summary: dict[str, Any]
    learning: list[LearningCheck]
    figures: dict[str, Path]  # name -> PNG
    paths: dict[str, Path]  # report_md, report_html, summary, claim
    claim: dict[str, Any] = field(default_factory=dict)  # seed_statistics (claim.json); empty without seed results


BOOTSTRAP_SEED = 0  # the seed statistics' own resampling: the same numbers on every run of the report
SEED_METRICS = {"t_rel": "t_rel [%]", "r_rel": "r_rel [deg/100m]"}


def seed_statistics(seed_results: Mapping[int, Mapping[str, FoldResults]]) -> dict[str, dict[str, Any]]:
    """claim.json: {metric: stats.claim_summary} over every (fold, method, seed), for t_rel and r_rel."""
    return {metric: claim_summary(observations(seed_results, metric), BOOTSTRAP_SEED) for metric in SEED_METRICS}


def seed_summary(claim: Mapping[str, Mapping[str, Any]]) -> dict[str, Any]:
    """summary.json's numbers of `seed_statistics`: {"seeds": {fold: {method: {metric: {mean, low, high,
    n}}}}, "comparisons": {"A_vs_B": {metric: {mean, low, high, n, p, p_improvement}}}} (DVC metrics:
    numbers only; low and high are null where no interval exists, p where no test exists)."""
    seeds: dict[str, Any] = {}
    comparisons: dict[str, Any] = {}
    for metric, block in claim.items():
        for g in block["groups"]:
            entry = seeds.setdefault(g["fold"], {}).setdefault(g["method"], {})
            entry[metric] = {"mean": g["mean"], "low": g["low"], "high": g["high"], "n": g["n"]}
        for c in block["comparisons"]:
            d = c["difference"]
            comparisons.setdefault(f"{c['a']}_vs_{c['b']}", {})[metric] = {
                "mean": d["mean"],
                "low": d["low"],
                "high": d["high"],
                "n": c["n_pairs"],
                "p": c["wilcoxon"]["p"],
                "p_improvement": c["p_improvement"],
            }
    return {"seeds": seeds, "comparisons": comparisons}


def _interval(entry: Mapping[str, Any], digits: int = 2) -> str:
    if entry.get("low") is None or entry.get("high") is None:
        return "no interval (" + str(entry.get("reason") or "fewer than 2 values") + ")"
    return f"[{_f(entry['low'], digits)}, {_f(entry['high'], digits)}]" + (" †" if entry.get("note") else "")


def seed_notes(claim: Mapping[str, Mapping[str, Any]]) -> list[str]:
    """The caveats of the intervals that exist (stats.Estimate.note: too few values for the level), once each."""
    notes: list[str] = []
    for block in claim.values():
        entries = list(block["groups"]) + [c["difference"] for c in block["comparisons"]]
        notes.extend(n for e in entries if (n := e.get("note")) and n not in notes)
    return [f"† {n}." for n in notes]


def _p(value: float | None) -> str:
    if value is None:
        return "–"
    return f"{value:.2g}" if value >= 1e-3 else "< 0.001"


def seed_rows(claim: Mapping[str, Mapping[str, Any]], metric: str) -> tuple[list[str], list[list[str]]]:
    """Per fold and method: its seeds, the mean and the bootstrap interval of `metric`."""
    block = claim[metric]
    level = f"{block['level']:.0%}"
    header = ["Sequence", "Method", "seeds", f"{metric} mean", f"{level} interval"]
    rows = [
        [g["fold"], g["method"], ", ".join(str(s) for s in g["seeds"]), _f(g["mean"]), _interval(g)]
        for g in block["groups"]
    ]
    return header, rows


def comparison_rows(claim: Mapping[str, Mapping[str, Any]], metric: str) -> tuple[list[str], list[list[str]]]:
    """Per pair A - B (same fold, same seed): pairs, mean difference, interval, Wilcoxon p, P(A better)."""
    block = claim[metric]
    level = f"{block['level']:.0%}"
    header = [
        "A - B",
        "(fold, seed) pairs",
        f"mean {metric} difference",
        f"{level} interval",
        "Wilcoxon p",
        "P(A better)",
    ]
    rows = [
        [f"{c['a']} - {c['b']}", str(c["n_pairs"]), _f(c["difference"]["mean"]), *comparison_cells(c)]
        for c in block["comparisons"]
    ]
    return header, rows


def comparison_cells(c: Mapping[str, Any]) -> list[str]:
    """A Comparison's (as JSON) interval, Wilcoxon p (and how it was computed) and P(A better), as table cells."""
    w = c["wilcoxon"]
    p = _p(w["p"]) + (f" ({w['method']})" if w["p"] is not None else f" ({w['reason'] or 'no test'})")
    better = "–" if c["p_improvement"] is None else f"{c['p_improvement']:.2f}"
    return [_interval(c["difference"]), p, better]


def _seed_intro(inputs: ReportInputs) -> str:
    seeds = sorted(inputs.seed_results)
    text = (
        f"Training seeds: {', '.join(str(s) for s in seeds)}. Per held-out sequence and method, the mean over the "
        "seeds and its bootstrap 95 % interval (expanded percentile); per pair of methods the paired difference "
        "A - B over every (sequence, seed) both have, its interval, the two-sided Wilcoxon signed-rank p and the "
        "probability that A has the lower error. Negative differences favour A."
    )
    if len(seeds) < 2:
        text += (
            " **One seed: no interval over seeds exists; the per-method numbers are single runs, not a ranking, "
            "and the paired comparisons pool one pair per held-out sequence, so they say nothing of the spread "
            "between seeds (run more: `dvc exp run -S 'seeds=[0,1,2,3,4]'`).**"
        )
    if len(seeds) > 1:
        text += f" The tables above and the trajectories are of seed {inputs.seed}."
    return text


def learning_checks(results: Mapping[str, FoldResults]) -> list[LearningCheck]:
    out = []
    for fold, res in results.items():
        if WGANVO in res.methods and CONSTANT in res.methods:
            w, c = res.methods[WGANVO], res.methods[CONSTANT]
            out.append(LearningCheck(fold, _ratio(w.t_rel, c.t_rel), _ratio(w.r_rel, c.r_rel)))
    return out


def _ratio(a: float, b: float) -> float:
    return a / b if math.isfinite(a) and math.isfinite(b) and b > 0 else math.nan


def _f(value: float, digits: int = 2) -> str:
    return "–" if value is None or not math.isfinite(value) else f"{value:.{digits}f}"


def metrics_rows(results: Mapping[str, FoldResults]) -> tuple[list[str], list[list[str]]]:
    """Every metric of every method: the full picture behind the paper's tables."""
    header = [
        "Sequence",
        "Method",
        "reported",
        "t_rel unaligned (%)",
        "r_rel unaligned (deg/100m)",
        "t_rel Sim(3) (%)",
        "r_rel Sim(3) (deg/100m)",
        "t_rel frame scale (%)",
        "ATE (m)",
        "ATE Sim(3) (m)",
        "failures",
        "ms/frame",
        "frames/s",
    ]
    rows = []
    for fold, res in results.items():
        for name in METHOD_ORDER:
            if name not in res.methods:
                continue
            m = res.methods[name]
            t_u, r_u = m.aligned("unaligned")
            t_s, r_s = m.aligned("sim3")
            t_f, _ = m.aligned("frame_scale")  # its r_rel is the unaligned one: rotations stay as estimated
            timing = m.metrics.get("timing") or {}
            counts = m.metrics.get("counts") or {}
            rows.append(
                [
                    fold,
                    name,
                    "Sim(3)" if m.reported == "sim3" else "unaligned",
                    _f(t_u),
                    _f(r_u),
                    _f(t_s),
                    _f(r_s),
                    _f(t_f),
                    _f(_num((m.metrics.get("unaligned") or {}).get("ate"))),
                    _f(_num((m.metrics.get("sim3") or {}).get("ate"))),
                    str(counts["failures"]) if "failures" in counts else "",
                    _f(_num(timing.get("ms_mean"))),
                    _f(_num(timing.get("fps")), 0),
                ]
            )
    return header, rows


def _num(value: Any) -> float:
    return float(value) if isinstance(value, int | float) and not isinstance(value, bool) else math.nan


def make_figures(inputs: ReportInputs, folder: Path) -> dict[str, Path]:
    """Every figure of the report under `folder`; returns {name: path} in display order."""
    folder.mkdir(parents=True, exist_ok=True)
    figures: dict[str, Path] = {}
    for fold, res in inputs.results.items():
        gt = read_poses(Path(inputs.gt_dir) / f"{fold}.txt")
        figures[f"trajectories_{fold}"] = fold_trajectories(folder / f"trajectories_{fold}.png", gt, res, METHOD_ORDER)
    pooled: dict[str, list[np.ndarray]] = {}
    for res in inputs.results.values():
        for name in METHOD_ORDER:
            if name in res.methods and len(res.methods[name].ms_per_frame):
                pooled.setdefault(name, []).append(res.methods[name].ms_per_frame)
    if pooled:
        times = {name: np.concatenate(v) for name, v in pooled.items()}
        title = "per-frame time, all held-out sequences"
        figures["timing"] = timing_boxplot(folder / "timing.png", times, title)
    for (fold, seq), res in inputs.cross.items():
        name = f"cross_{fold}-{seq}"
        gt = read_poses(inputs.cross_gt[seq])
        figures[name] = fold_trajectories(folder / f"{name}.png", gt, res, METHOD_ORDER)
    for fold, src in inputs.samples.items():
        dst = folder / f"samples_{fold}.png"
        with atomic_path(dst) as tmp:
            shutil.copyfile(src, tmp)
        figures[f"samples_{fold}"] = dst
    if inputs.quality:
        title = "KID of generated vs real training pairs (Only-VO trunk), +- sd over subsets"
        figures["kid_curves"] = kid_curves(folder / "kid_curves.png", inputs.quality, title)
    for fold, curves in inputs.curves.items():
        path = folder / f"curves_{fold}.png"
        figures[f"curves_{fold}"] = training_curves(path, curves, title=f"training, fold {fold}")
    if inputs.seed_results:
        obs = observations(inputs.seed_results, "t_rel")
        order = [m for m in METHOD_ORDER if any(o.method == m for o in obs)]
        figures["seeds_t_rel"] = seed_intervals_figure(
            folder / "seeds_t_rel.png",
            obs,
            group_estimates(obs, BOOTSTRAP_SEED),
            order,
            SEED_METRICS["t_rel"],
            "t_rel per seed: points, mean and bootstrap 95 % interval",
        )
        methods = {o.method for o in obs}
        comparisons = [
            paired_comparison(obs, a, b, BOOTSTRAP_SEED) for a, b in DEFAULT_PAIRS if a in methods and b in methods
        ]
        if comparisons:
            figures["paired_t_rel"] = paired_differences_figure(
                folder / "paired_t_rel.png", comparisons, SEED_METRICS["t_rel"], "paired differences A - B"
            )
    return figures


FIGURE_CAPTIONS = {
    "trajectories": "Trajectories of held-out sequence {fold}: ground truth and every method, top-down (x-z). "
    "Classical mono is drawn after its Sim(3) alignment; the others as estimated.",
    "timing": "Time to process each frame (ms, log scale), pooled over the held-out sequences: the networks "
    "at batch 1 (after warm-up), the classical methods including their feature detection.",
    "samples": "Pairs of frames generated by the GAN pretrained for fold {fold} (frame i | frame i+1).",
    "kid": "KID of every generator snapshot vs the fold's real training pairs along the pretraining, per fold and "
    "seed, on the frozen critic trunk of the fold's Only-VO model (0: the same distribution; bars: sd over subsets).",
    "cross": "Cross-domain trajectories, fold -> sequence {fold} of the cross-evaluation folder: every model "
    "of the fold and the baselines on it, top-down (x-z).",
    "curves": "Training curves of fold {fold}.",
    "seeds": "{fold} of every training seed, per held-out sequence and method: each seed a point (labelled), "
    "beside them the mean and its bootstrap 95 % interval (a hollow marker where one seed gives no interval).",
    "paired": "Paired differences of {fold}, A - B, per (sequence, seed): each pair a point, the mean difference "
    "with its bootstrap 95 % interval, the Wilcoxon p and the probability that A is better. Left of 0: A better.",
}


def _caption(name: str, inputs: ReportInputs | None = None) -> str:
    kind, _, fold = name.partition("_")
    text = FIGURE_CAPTIONS.get(kind, name).format(fold=fold)
    doc = (inputs.quality.get(fold) or {}).get(inputs.seed) if inputs is not None and kind == "samples" else None
    return text + (" " + _sample_quality_text(doc) if doc else "")


QUALITY_HEADER = [
    "sequence",
    "seed",
    "step",
    "KID",
    "generated |t| median [m]",
    "labels |t| median [m]",
    "generated forward [%]",
    "generated rotation median [deg]",
    "KS |t| vs labels",
]


def quality_rows(quality: Mapping[str, Mapping[int, Mapping[str, Any]]]) -> tuple[list[str], list[list[str]]]:
    """The GAN's last snapshot per fold and seed: KID +- sd, and what the Only-VO pose head reads from its pairs."""
    rows = []
    for fold, seeds in quality.items():
        for seed, doc in sorted(seeds.items()):
            last, labels = doc["last"], doc.get("labels") or {}
            rows.append(
                [
                    fold,
                    str(seed),
                    str(int(_num(last.get("step")))) if math.isfinite(_num(last.get("step"))) else "–",
                    f"{_f(_num(last.get('kid')), 3)} ± {_f(_num(last.get('kid_std')), 3)}",
                    _f(_num(last.get("gen_t_norm_median"))),
                    _f(_num(labels.get("t_norm_median"))),
                    _f(100 * _num(last.get("gen_forward_fraction")), 0),
                    _f(_num(last.get("gen_rotation_deg_median"))),
                    _f(_num(last.get("vs_labels_ks_t_norm"))),
                ]
            )
    return QUALITY_HEADER, rows


def quality_summary(quality: Mapping[str, Mapping[int, Mapping[str, Any]]]) -> dict[str, Any]:
    """summary.json's "gan_quality": {fold: {seed: the last snapshot's numbers}} (null where not finite)."""
    keys = (
        "step",
        "kid",
        "kid_std",
        "gen_t_norm_median",
        "gen_forward_fraction",
        "gen_rotation_deg_median",
        "vs_labels_ks_t_norm",
    )
    out: dict[str, Any] = {}
    for fold, seeds in quality.items():
        for seed, doc in sorted(seeds.items()):
            values = {k: _num(doc["last"].get(k)) for k in keys}
            values["labels_t_norm_median"] = _num((doc.get("labels") or {}).get("t_norm_median"))
            entry = {k: (v if math.isfinite(v) else None) for k, v in values.items()}
            out.setdefault(fold, {})[str(seed)] = entry
    return out


def _sample_quality_text(doc: Mapping[str, Any]) -> str:
    last, labels = doc["last"], doc.get("labels") or {}
    return (
        f"At generator step {int(_num(last.get('step')))}: KID {_f(_num(last.get('kid')), 3)} ± "
        f"{_f(_num(last.get('kid_std')), 3)} (Only-VO trunk); the Only-VO pose head reads a median |t| of "
        f"{_f(_num(last.get('gen_t_norm_median')))} m from these pairs (training labels "
        f"{_f(_num(labels.get('t_norm_median')))} m), {_f(100 * _num(last.get('gen_forward_fraction')), 0)} % "
        "of them forward."
    )


def _quality_intro() -> str:
    return (
        "The GAN phase measured by the gan_quality stage, at the last generator snapshot of each pretraining: "
        "KID (Binkowski et al. 2018; unbiased, 0 for one distribution) of generated vs real training pairs of the "
        "fold (never the held-out sequence), on the features of a fixed network that is not the GAN's own "
        "critic: the frozen critic trunk of the Only-VO model of the same fold and seed (trained on real pairs "
        "only, never adversarially), standardised by the real pairs' spread; ± its standard deviation over "
        "subsets. Beside it, the motion that Only-VO model's pose head reads from the generated pairs, against "
        "the training labels (KS: the Kolmogorov-Smirnov distance of the |t| distributions, 0 = the same). "
        "Every snapshot's numbers: models/pretrain/<fold>/s<seed>/quality.json, the pretrain's MLflow run "
        "(metrics quality/kid, ... at the generator step) and the KID figure below."
    )


def render_markdown(inputs: ReportInputs, report: Report, figures_rel: str = "figures") -> str:
    parts = [f"# {inputs.title}", "", _intro(inputs, report), ""]
    parts += [to_markdown(t) for t in report.tables]
    header, rows = metrics_rows(inputs.results)
    parts += ["### Every metric", "", plain_table(header, rows)[0], ""]
    parts += ["### Learning check", "", _learning_text(report.learning), ""]
    if report.claim:
        parts += ["### Seeds: means, intervals and paired comparisons", "", _seed_intro(inputs), ""]
        for metric in report.claim:
            parts += [plain_table(*seed_rows(report.claim, metric))[0], ""]
        for metric in report.claim:
            if report.claim[metric]["comparisons"]:
                parts += [plain_table(*comparison_rows(report.claim, metric))[0], ""]
        parts += [f"{note}  " for note in seed_notes(report.claim)] + [""]
    if inputs.quality:
        parts += ["### The GAN's samples: KID and pose plausibility", "", _quality_intro(), ""]
        parts += [plain_table(*quality_rows(inputs.quality))[0], ""]
    parts += ["## Figures", ""]
    for name, path in report.figures.items():
        parts += [f"![{name}]({figures_rel}/{path.name})", "", f"*{_caption(name, inputs)}*", ""]
    parts += ["## Comparing runs in MLflow", "", _mlflow_text(), ""]
    return "\n".join(parts)


def _intro(inputs: ReportInputs, report: Report) -> str:
    folds = ", ".join(inputs.results)
    methods: list[str] = []
    for res in inputs.results.values():
        methods.extend(m for m in res.methods if m not in methods)
    source = {
        "synthetic": "the procedurally rendered KITTI-format world (not KITTI: the paper's figures are not comparable "
        "and are not shown)",
        "kitti": "the real KITTI odometry data (the paper's published figures in parentheses)",
        "local": "a local copy of the KITTI odometry data (the paper's published figures in parentheses)",
    }.get(inputs.data_source, inputs.data_source)
    return (
        f"Data: {source}. Held-out sequences (one fold each, leave-one-sequence-out): {folds}. "
        f"Methods: {', '.join(methods)}. KITTI odometry metric: t_rel in %, r_rel in deg/100m, averaged "
        "over all 100-800 m segments of a sequence; unaligned for methods with metric scale, Sim(3)-aligned "
        "for monocular classical VO."
        + _frame_scale_text(report)
        + " Best value of each row and metric in bold."
        + _cross_text(inputs)
    ) + _short_text(inputs.results)


def _frame_scale_text(report: Report) -> str:
    if not any(t.key == FRAME_SCALE_TABLE.key for t in report.tables):
        return ""
    return " One more table scores every method at the ground truth's scale, frame by frame (TartanVO's scoring)."


def _cross_text(inputs: ReportInputs) -> str:
    if not inputs.cross:
        return ""
    sequences = ", ".join(sorted({seq for _, seq in inputs.cross}))
    return f" Cross-domain: every model is also scored on {inputs.cross_source}, sequence(s) {sequences}."


def _short_text(results: Mapping[str, FoldResults]) -> str:
    """A warning naming the held-out sequences too short for any 100 m segment (t_rel undefined for
    every method), and the methods that cover none on a longer one (the stereo baseline on a
    sequence with few right frames)."""

    def no_segment(m) -> bool:
        return ((m.metrics.get("unaligned") or {}).get("segments") or 0) == 0

    short, partial = [], []
    for fold, res in results.items():
        missing = [name for name, m in res.methods.items() if no_segment(m)]
        if missing and len(missing) == len(res.methods):
            short.append(fold)
        elif missing:
            partial.append(f"{', '.join(missing)} on {fold}")
    text = ""
    if short:
        text += (
            f" **Sequence(s) {', '.join(short)} are shorter than 100 m, the KITTI metric's shortest segment: "
            "their t_rel and r_rel are undefined (–); compare ATE in the table of every metric.**"
        )
    if partial:
        text += (
            f" **No 100 m segment for {'; '.join(partial)} (a method that ran on fewer frames, e.g. the stereo "
            "baseline on the frames with a right image): its t_rel and r_rel are undefined (–).**"
        )
    return text


def _learning_text(checks: Sequence[LearningCheck]) -> str:
    if not checks:
        return "Not evaluated (needs wganvo_L_beta and constant_motion)."
    lines = [
        f"WGANVO (wganvo_L_beta) must reach at most {LEARNING_FACTOR:g} x the constant-motion baseline's "
        "t_rel and r_rel on every held-out sequence.",
        "",
    ]
    for c in checks:
        lines.append(f"- sequence {c.fold}: t_rel ratio {_f(c.t_ratio)}, r_rel ratio {_f(c.r_ratio)}: **{c.verdict}**")
    return "\n".join(lines)


def _mlflow_text() -> str:
    return (
        "Run `mlflow ui --backend-store-uri sqlite:///$PWD/mlflow.db` in the project folder and open the `wganvo` "
        "experiment's runs (its **Model training** view). Runs are named `<fold>/<method>[/s<seed>]`: the training "
        "runs (`03/wganvo_L_beta/s0`, with their curves and the pose model), their evaluations "
        "(`03/wganvo_L_beta/s0/evaluate`: `t_rel`, `r_rel`, `sim3.t_rel`, ..., artifacts under `evaluation/`), the "
        "baselines (`03/classical_mono`, ...) and this report (`report`). Search `tags.scored = 'true'`, group by "
        "`fold`, select runs and press Compare. Over seeds: search `tags.stage = 'evaluate'`, group by `fold` and "
        "`method` and add the `t_rel` column: each group averages its seeds (min and max in the group menu)."
    )


_CSS = """
body{font-family:system-ui,-apple-system,'Segoe UI',sans-serif;max-width:1200px;margin:2em auto;padding:0 1em;
color:#222;line-height:1.45}
table{border-collapse:collapse;margin:1em 0;font-size:0.9em}
th,td{border:1px solid #ccc;padding:4px 8px;text-align:right}
thead th{background:#f2f2f2;text-align:center}
tbody th{text-align:left;background:#fafafa}
tr.mean{border-top:2px solid #888}
p.caption,figcaption{color:#555;font-size:0.9em;font-style:italic}
figure{margin:1.5em 0}
figure.half{display:inline-block;width:46%;margin:1em 1%;vertical-align:top}
img{max-width:100%;border:1px solid #eee}
.passed{color:#176b20;font-weight:bold}.failed{color:#b00020;font-weight:bold}
"""


def _embed(path: Path) -> str:
    data = base64.b64encode(Path(path).read_bytes()).decode("ascii")
    return f"data:image/png;base64,{data}"


def _md_inline_to_html(text: str) -> str:
    """The few inline Markdown forms the report's prose uses: **bold** and `code`."""
    text = html.escape(text)
    text = re.sub(r"\*\*(.+?)\*\*", r"<b>\1</b>", text)
    return re.sub(r"`(.+?)`", r"<code>\1</code>", text)


def render_html(inputs: ReportInputs, report: Report) -> str:
    e = html.escape
    body = [f"<h1>{e(inputs.title)}</h1>", f"<p>{_md_inline_to_html(_intro(inputs, report))}</p>"]
    body += [to_html(t) for t in report.tables]
    header, rows = metrics_rows(inputs.results)
    body += ["<h3>Every metric</h3>", plain_table(header, rows)[1]]
    body.append("<h3>Learning check</h3>")
    if report.learning:
        body.append(f"<p>{_md_inline_to_html(_learning_text(report.learning).splitlines()[0])}</p><ul>")
        for c in report.learning:
            cls = "passed" if c.passed else "failed"
            body.append(
                f"<li>sequence {e(c.fold)}: t_rel ratio {_f(c.t_ratio)}, r_rel ratio {_f(c.r_ratio)}: "
                f'<span class="{cls}">{e(c.verdict)}</span></li>'
            )
        body.append("</ul>")
    else:
        body.append(f"<p>{e(_learning_text([]))}</p>")
    if report.claim:
        body += [
            "<h3>Seeds: means, intervals and paired comparisons</h3>",
            f"<p>{_md_inline_to_html(_seed_intro(inputs))}</p>",
        ]
        body += [plain_table(*seed_rows(report.claim, metric))[1] for metric in report.claim]
        body += [
            plain_table(*comparison_rows(report.claim, metric))[1]
            for metric in report.claim
            if report.claim[metric]["comparisons"]
        ]
        body += [f'<p class="caption">{e(note)}</p>' for note in seed_notes(report.claim)]
    if inputs.quality:
        body.append("<h3>The GAN's samples: KID and pose plausibility</h3>")
        body.append(f"<p>{_md_inline_to_html(_quality_intro())}</p>")
        body.append(plain_table(*quality_rows(inputs.quality))[1])
    body.append("<h2>Figures</h2>")
    for name, path in report.figures.items():
        half = ' class="half"' if name.startswith(("trajectories_", "samples_")) else ""
        body.append(
            f'<figure{half}><img alt="{e(name)}" src="{_embed(path)}">'
            f"<figcaption>{e(_caption(name, inputs))}</figcaption></figure>"
        )
    body += ["<h2>Comparing runs in MLflow</h2>", f"<p>{_md_inline_to_html(_mlflow_text())}</p>"]
    return (
        '<!DOCTYPE html>\n<html lang="en">\n<head>\n<meta charset="utf-8">\n'
        f"<title>{e(inputs.title)}</title>\n<style>{_CSS}</style>\n</head>\n<body>\n"
        + "\n".join(body)
        + "\n</body>\n</html>\n"
    )


def _has_block(results: Mapping[str, FoldResults], block: str | None) -> bool:
    """True when every method's metrics hold `block` (evaluations of before it was scored do not)."""
    return block is not None and all(block in m.metrics for r in results.values() for m in r.methods.values())


def build_report(inputs: ReportInputs, out: Path) -> Report:
    """Tables, figures, report.md, report.html and summary.json under `out`."""
    out = Path(out)
    tables = [t for spec in PAPER_TABLES if (t := build_table(spec, inputs.results, inputs.show_paper)) is not None]
    if _has_block(inputs.results, FRAME_SCALE_TABLE.alignment) and (
        table := build_table(FRAME_SCALE_TABLE, inputs.results, show_paper=False)
    ):
        tables.append(table)
    if inputs.cross:
        rows = {f"{fold} -> {seq}": res for (fold, seq), res in inputs.cross.items()}
        if (table := build_table(CROSS_TABLE, rows, show_paper=False)) is not None:
            tables.append(table)
    # The figures folder is replaced as a whole, so figures of folds no longer reported do not linger.
    with atomic_dir(out / "figures") as tmp:
        made = make_figures(inputs, tmp)
    figures = {name: out / "figures" / path.name for name, path in made.items()}
    headline = summary(inputs.results)
    if inputs.cross:
        headline["cross"] = cross_summary(inputs.cross)
    claim = seed_statistics(inputs.seed_results) if inputs.seed_results else {}
    if claim:
        headline.update(seed_summary(claim))
    if inputs.quality:
        headline["gan_quality"] = quality_summary(inputs.quality)
    report = Report(tables, headline, learning_checks(inputs.results), figures, {}, claim)
    paths = {"report_md": out / "report.md", "report_html": out / "report.html", "summary": out / "summary.json"}
    if claim:
        paths["claim"] = out / CLAIM
    with atomic_open(paths["report_md"], "w") as f:
        f.write(render_markdown(inputs, report))
    with atomic_open(paths["report_html"], "w") as f:
        f.write(render_html(inputs, report))
    write_json(paths["summary"], report.summary)
    if claim:
        write_json(paths["claim"], {"seeds": sorted(inputs.seed_results), "table_seed": inputs.seed, **claim})
    return Report(tables, report.summary, report.learning, figures, paths, claim)
