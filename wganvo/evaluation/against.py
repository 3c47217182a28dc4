"""Two projects, the same methods: what a change of data or params did, paired by fold and seed.

`wganvo results --against OTHER` sets one finished project beside another: the sim2real profile beside
the same fold trained on synthetic data alone, an experiment beside main. Every training run of both is
scored on the same held-out sequence with the same training seed, so the comparison is paired: for a
method both projects ran, each (fold, seed) both hold gives one difference this - other, and
evaluation/stats.paired_comparison gives the mean difference, its bootstrap interval, the Wilcoxon p
and the probability that this project's run has the lower error. Only what both ran is paired; what
one of them lacks is counted, never filled in.

The numbers are the evaluate stage's own, eval/<fold>/<run>/s<seed>/metrics.json of the folds, runs
and seeds each project's params.yaml lists, for every scoring the file holds: t_rel unaligned, after
Sim(3) and at the ground truth's frame scale, and r_rel (the same under all three). A run params.yaml
lists whose metrics.json is missing is a DataError naming the file: the project is not finished.

`training_frames` says what the runs of a project learnt from: per fold, the frames of the labelled
synthetic and real training tables and of the unlabelled ones only the adversarial training reads
(mirrors included where train.mirrored is on), counted from the frames tables themselves.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from wganvo.config import Params, load_params
from wganvo.data.domains import is_real
from wganvo.data.frames import open_frames
from wganvo.data.pairs import training_tables
from wganvo.errors import DataError
from wganvo.evaluation.collect import _number  # a JSON number as float, nan otherwise
from wganvo.evaluation.report import METHOD_ORDER
from wganvo.evaluation.stats import Comparison, Observation, paired_comparison
from wganvo.fsutil import read_json
from wganvo.layout import EVAL, FRAMES, METRICS, evaluation_dir
from wganvo.schema import flatten

# (scoring block of metrics.json, metric): r_rel only unaligned, the alignments do not change it
SCORINGS: tuple[tuple[str, str], ...] = (
    ("unaligned", "t_rel"),
    ("sim3", "t_rel"),
    ("frame_scale", "t_rel"),
    ("unaligned", "r_rel"),
)
SCORING_NAMES = {"unaligned": "unaligned", "sim3": "Sim(3)", "frame_scale": "frame scale"}
THIS, OTHER = "this", "other"
BOOTSTRAP_SEED = 0  # the bootstrap's own seed, as the report's


@dataclass(frozen=True)
class Pairing:
    """One method under one scoring, this project against the other over their common (fold, seed) pairs."""

    method: str
    scoring: str  # a metrics.json block: unaligned, sim3, frame_scale
    metric: str  # t_rel or r_rel
    this_mean: float  # over the pairs
    other_mean: float
    comparison: Comparison  # a = this, b = other


def per_seed(project: Path) -> dict[tuple[str, str, str], dict[tuple[str, int], float]]:
    """{(run, scoring, metric): {(fold, seed): value}} of every training run `project`'s params.yaml lists."""
    p = load_params(Path(project) / "params.yaml")
    out: dict[tuple[str, str, str], dict[tuple[str, int], float]] = {}
    for fold in p.folds:
        for run in p.runs:
            for seed in p.seeds:
                path = evaluation_dir(Path(project) / EVAL, fold, run, seed) / METRICS
                if not path.is_file():
                    raise DataError(
                        f"{path}: no such file (params.yaml lists fold {fold}, run {run}, seed {seed}: "
                        "run the project's evaluate stages first)"
                    )
                metrics = read_json(path)
                for scoring, metric in SCORINGS:
                    block = metrics.get(scoring) if isinstance(metrics, Mapping) else None
                    if isinstance(block, Mapping) and metric in block:
                        out.setdefault((run, scoring, metric), {})[(fold, int(seed))] = _number(block[metric])
    return out


def _order(key: tuple[str, str, str]) -> tuple[int, str, int]:
    run, scoring, metric = key
    rank = METHOD_ORDER.index(run) if run in METHOD_ORDER else len(METHOD_ORDER)
    return rank, run, SCORINGS.index((scoring, metric))


def pair_projects(this: Path, other: Path) -> list[Pairing]:
    """Every (method, scoring) both projects hold, paired over their common (fold, seed) pairs; a method
    with no common pair is left out."""
    a, b = per_seed(this), per_seed(other)
    out = []
    for key in sorted(set(a) & set(b), key=_order):
        obs = [Observation(f, THIS, s, v) for (f, s), v in a[key].items()]
        obs += [Observation(f, OTHER, s, v) for (f, s), v in b[key].items()]
        comparison = paired_comparison(obs, THIS, OTHER, BOOTSTRAP_SEED)
        if comparison.n_pairs == 0:
            continue
        keys = comparison.keys
        this_mean = sum(a[key][k] for k in keys) / len(keys)
        other_mean = sum(b[key][k] for k in keys) / len(keys)
        out.append(Pairing(key[0], key[1], key[2], this_mean, other_mean, comparison))
    return out


def params_difference(this: Params, other: Params, skip: Sequence[str] = ()) -> list[tuple[str, Any, Any]]:
    """(dotted key, this value, other value) of every params key whose values differ, in key order."""
    a, b = flatten(this), flatten(other)
    keys = sorted(k for k in set(a) | set(b) if k not in skip and a.get(k) != b.get(k))
    return [(k, a.get(k), b.get(k)) for k in keys]


@dataclass(frozen=True)
class FoldFrames:
    fold: str
    synthetic: int  # labelled synthetic frames (mirrors included)
    real: int  # labelled real frames
    unlabelled: int  # real frames only the adversarial training sees


def _rows(frames_dir: Path, names: Sequence[str]) -> tuple[int, int]:
    """(synthetic, real) frames of the tables `names`."""
    synthetic = real = 0
    for name in names:
        path = frames_dir / f"{name}.arrow"
        if not path.is_file():
            raise DataError(f"{path}: no such frames table (run the project's preprocess and mirror stages)")
        n = len(open_frames(path))
        if is_real(name):
            real += n
        else:
            synthetic += n
    return synthetic, real


def training_frames(project: Path) -> list[FoldFrames]:
    """Per fold of `project`'s params.yaml, the frames its training runs learn from (module docstring)."""
    p = load_params(Path(project) / "params.yaml")
    frames_dir = Path(project) / FRAMES
    out = []
    for fold in p.folds:
        synthetic, real = _rows(frames_dir, training_tables(p.labelled, fold, p.train.mirrored))
        unlabelled = 0
        if p.real.unlabelled_ids:
            unlabelled = sum(_rows(frames_dir, training_tables(p.real.unlabelled_ids, fold, p.train.mirrored)))
        out.append(FoldFrames(fold, synthetic, real, unlabelled))
    return out


# --------------------------------------------------------------------------------------------
# As text (the results page)


def _value(value: Any) -> str:
    if isinstance(value, list | tuple):
        return "[" + ", ".join(_value(v) for v in value) + "]"
    return repr(value) if isinstance(value, str) else str(value)


def pairing_rows(pairings: Sequence[Pairing]) -> tuple[list[str], list[list[str]]]:
    """Per method and scoring: pairs, both means, the difference, its interval, Wilcoxon p, P(this better)."""
    from wganvo.evaluation.report import _f, comparison_cells

    header = [
        "Method",
        "scoring",
        "(fold, seed) pairs",
        "this",
        "other",
        "this - other",
        "95% interval",
        "Wilcoxon p",
        "P(this better)",
    ]
    rows = []
    for g in pairings:
        c = g.comparison.to_dict()
        means = [_f(g.this_mean), _f(g.other_mean), _f(c["difference"]["mean"])]
        rows.append(
            [g.method, f"{g.metric} {SCORING_NAMES[g.scoring]}", str(c["n_pairs"]), *means, *comparison_cells(c)]
        )
    return header, rows


def frames_rows(frames: Sequence[FoldFrames]) -> tuple[list[str], list[list[str]]]:
    header = ["Fold", "synthetic frames", "real frames (poses)", "real frames (unlabelled: GAN and simultaneous)"]
    return header, [[f.fold, str(f.synthetic), str(f.real), str(f.unlabelled)] for f in frames]


def against_text(this: Path, other: Path, title: str, other_line: str) -> list[str]:
    """The results page's paragraphs and table of `this` paired with `other` (titled `title`; `other_line`:
    its commit and params, as the run line says them)."""
    from wganvo.evaluation.report import seed_notes
    from wganvo.evaluation.tables import plain_table

    pairings = pair_projects(this, other)
    differ = params_difference(load_params(Path(this) / "params.yaml"), load_params(Path(other) / "params.yaml"))
    changed = "; ".join(f"`{k}` {_value(a)} here, {_value(b)} there" for k, a, b in differ) or "none"
    parts = [
        f"Paired with {title} (`{other}`: {other_line}). Its params differ from this run's in: {changed}.",
        "",
    ]
    if not pairings:
        return parts + ["No method both projects ran shares a (fold, seed) pair: nothing to pair.", ""]
    parts += [
        "Per method both ran and per scoring, over the (fold, seed) pairs both hold (the same held-out sequence "
        "and training seed): each side's mean, the mean difference this - other with its bootstrap 95 % "
        "interval, the Wilcoxon signed-rank p and the probability that this run has the lower error. "
        "Negative differences favour this run.",
        "",
        plain_table(*pairing_rows(pairings))[0],
    ]
    notes = seed_notes({"pairs": {"groups": [], "comparisons": [g.comparison.to_dict() for g in pairings]}})
    return parts + (["  \n".join(notes), ""] if notes else [])
