"""Statistics over seeds: means with bootstrap intervals, and paired comparisons of methods (issue 22).

One seed gives a figure, not a ranking (DESIGN.md, Evidence). The inputs are `Observation`s, one
number (t_rel, r_rel, ...) of one method on one fold with one seed; methods are run names
`<variant>_<loss>` (wganvo_L_beta, only_vo_L_beta, simultaneous_L_beta, wganvo_L_p).

- `mean_interval`: the mean of a group's values and a percentile bootstrap interval of it
  (Efron & Tibshirani, ch. 13: resample the values with replacement, the interval is the
  (1 - level) / 2 and (1 + level) / 2 quantiles of the resampled means). With fewer than 2 values
  no interval exists: `low`/`high` are None and `reason` says why; nothing is made up.
  The plain percentile interval is too narrow for few values: the resampled means spread like
  sd * sqrt((n - 1) / n) / sqrt(n), not like Student's t. Measured over 1000 normal samples
  (n_boot 2000), a nominal 95 % covered the true mean in 75.7 % (n = 3), 82.8 % (n = 5), 91.4 %
  (n = 10), 92.2 % (n = 20) of them. So by default (`expand=True`) the percentiles are taken at
  the widened level of Hesterberg's expanded percentile interval ("What teachers should know
  about the bootstrap", 2015, Sec. 6.4): alpha' / 2 = Phi(-sqrt(n / (n - 1)) t_{1 - alpha/2, n-1}).
  Measured the same way it covers 90.7 % (n = 5), 95.5 % (n = 10), 95.1 % (n = 20); `expand=False`
  gives the plain percentile interval. No bootstrap interval leaves the range of the data, which
  holds the true mean with probability 1 - 2^(1 - n) (symmetric data): 50 % for n = 2, 75 % for 3,
  87.5 % for 4; below `level` the Estimate carries a `note` saying so.
- `wilcoxon_signed_rank`: the two-sided Wilcoxon signed-rank test of paired differences. Zero
  differences are dropped (Wilcoxon's own treatment, scipy's zero_method="wilcox"). Exact p (the
  null distribution of W+ counted over all 2^n sign patterns) when the remaining n <= 50 and no
  |d| are tied; otherwise the normal approximation of W+ with the tie correction of its variance,
  sum(t^3 - t) / 48 over groups of t tied |d| (no continuity correction). `method` names which.
- `paired_comparison`: A vs B over the (fold, seed) keys both have: the mean of d = A - B with
  a bootstrap interval over the pairs (the pairs are resampled, each keeping its fold and seed),
  the Wilcoxon p, and the probability of improvement P(A < B), ties counted half (lower is better
  for errors; `lower_is_better=False` for scores).

Numbers closer than 1e-9 of the data's magnitude count as equal (ties and zeros), so that
8.09 - 6.05 computed two ways is one value. Values that are not finite are left out and counted.
Everything is numpy; the bootstrap's randomness comes from an explicit seed only.
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import asdict, dataclass
from typing import Any

import numpy as np

LEVEL = 0.95
N_BOOT = 10_000
EXACT_MAX_N = 50  # exact Wilcoxon p up to this many nonzero differences (as scipy)
TIE_TOLERANCE = 1e-9  # relative to the largest |value|: closer numbers are equal

# The comparisons of issue 22: (A, B), the difference is A - B.
DEFAULT_PAIRS: tuple[tuple[str, str], ...] = (
    ("wganvo_L_beta", "only_vo_L_beta"),
    ("wganvo_L_beta", "simultaneous_L_beta"),
    ("wganvo_L_p", "wganvo_L_beta"),
)


@dataclass(frozen=True)
class Observation:
    """One number of one run: `method` on the held-out `fold` with training seed `seed`."""

    fold: str
    method: str
    seed: int
    value: float


@dataclass(frozen=True)
class Estimate:
    """Mean of n values and its bootstrap interval; low = high = None (and `reason`) when none exists."""

    mean: float | None
    low: float | None
    high: float | None
    n: int
    level: float
    excluded: int = 0  # values left out because they are not finite
    reason: str | None = None
    interval: str = "expanded percentile bootstrap"  # or "percentile bootstrap"; "none" without one
    note: str | None = None  # a caveat of an interval that exists (too few values for its level)

    def to_dict(self) -> dict[str, Any]:
        return asdict(self)


@dataclass(frozen=True)
class Wilcoxon:
    """Two-sided Wilcoxon signed-rank test: W+ over the n nonzero differences, p and how it was computed."""

    statistic: float | None  # W+, the sum of the ranks of the positive differences
    p: float | None
    n: int  # nonzero differences used
    zeros: int  # zero differences dropped
    method: str  # "exact", "normal (tie-corrected)" or "none"
    reason: str | None = None


@dataclass(frozen=True)
class Comparison:
    """A vs B over paired (fold, seed) keys: d = A - B."""

    a: str
    b: str
    n_pairs: int
    difference: Estimate  # mean of d and its bootstrap interval
    wilcoxon: Wilcoxon
    p_improvement: float | None  # P(A better than B), ties half
    unpaired: int  # keys that only one of A, B has (or with a value that is not finite)
    lower_is_better: bool = True
    keys: tuple[tuple[str, int], ...] = ()  # (fold, seed) of each pair, sorted
    differences: tuple[float, ...] = ()  # A - B of each pair, in the order of `keys`

    def to_dict(self) -> dict[str, Any]:
        return asdict(self)


def _finite(values: Iterable[float]) -> tuple[np.ndarray, int]:
    x = np.asarray(list(values), dtype=np.float64).reshape(-1)
    keep = np.isfinite(x)
    return x[keep], int((~keep).sum())


def _tolerance(*arrays: np.ndarray) -> float:
    scale = max((float(np.abs(a).max()) for a in arrays if a.size), default=0.0)
    return TIE_TOLERANCE * max(scale, 1e-300)


def bootstrap_means(values: np.ndarray, seed: int, n_boot: int = N_BOOT) -> np.ndarray:
    """(n,) values -> (n_boot,) means of resamples with replacement, drawn with `seed`."""
    values = np.asarray(values, dtype=np.float64)
    rng = np.random.default_rng(seed)
    idx = rng.integers(0, len(values), size=(n_boot, len(values)))
    return values[idx].mean(axis=1)


def student_t_quantile(p: float, df: int) -> float:
    """The p-quantile (0.5 <= p < 1) of Student's t with `df` degrees of freedom (Simpson's rule on the
    density, bisection; 1e-7 accurate: t_0.975 = 12.7062 at df 1, 2.7764 at df 4)."""
    if not 0.5 <= p < 1.0 or df < 1:
        raise ValueError(f"student_t_quantile needs 0.5 <= p < 1 and df >= 1, got p={p}, df={df}")
    c = math.lgamma((df + 1) / 2) - math.lgamma(df / 2) - 0.5 * math.log(df * math.pi)

    def cdf(x: float) -> float:
        g = np.linspace(0.0, x, 4001)
        f = np.exp(c - (df + 1) / 2 * np.log1p(g * g / df))
        return 0.5 + (g[1] - g[0]) / 3 * (f[0] + f[-1] + 4 * f[1:-1:2].sum() + 2 * f[2:-1:2].sum())

    lo, hi = 0.0, 1.0
    while cdf(hi) < p:
        hi *= 2.0
    for _ in range(60):
        mid = 0.5 * (lo + hi)
        lo, hi = (mid, hi) if cdf(mid) < p else (lo, mid)
    return 0.5 * (lo + hi)


def expanded_level(level: float, n: int) -> float:
    """The level whose percentiles give Hesterberg's expanded percentile interval of `level` for n >= 2 values."""
    t = student_t_quantile((1.0 + level) / 2.0, n - 1)
    return 1.0 - 2.0 * _normal_sf(math.sqrt(n / (n - 1)) * t)


def mean_interval(
    values: Iterable[float], seed: int, n_boot: int = N_BOOT, level: float = LEVEL, expand: bool = True
) -> Estimate:
    """Mean of `values` ((n,), non-finite ones left out) and its bootstrap `level` interval: expanded
    percentile (default) or plain percentile (`expand=False`); module docstring.

    Fewer than 2 finite values: no interval (low = high = None, `reason` says so).
    """
    if not 0.0 < level < 1.0:
        raise ValueError(f"level must lie in (0, 1), got {level}")
    if n_boot < 1:
        raise ValueError(f"n_boot must be >= 1, got {n_boot}")
    x, excluded = _finite(values)
    n = len(x)
    if n == 0:
        return Estimate(None, None, None, 0, level, excluded, "no finite values", "none")
    mean = float(x.mean())
    if n == 1:
        return Estimate(mean, None, None, 1, level, excluded, "1 value: no interval from fewer than 2 seeds", "none")
    means = bootstrap_means(x, seed, n_boot)
    used = expanded_level(level, n) if expand else level
    low, high = np.quantile(means, [(1.0 - used) / 2.0, (1.0 + used) / 2.0])
    interval = "expanded percentile bootstrap" if expand else "percentile bootstrap"
    reach = 1.0 - 2.0 ** (1 - n)
    note = None
    if reach < level:
        note = (
            f"{n} values: a bootstrap interval stays inside their range, which holds the mean with "
            f"probability at most {reach:.1%}, not {level:.0%}"
        )
    return Estimate(mean, float(low), float(high), n, level, excluded, None, interval, note)


def _ranks(x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(n,) values -> (average ranks 1..n with ties sharing their mean rank, (groups,) tie group sizes)."""
    order = np.argsort(x, kind="stable")
    xs = x[order]
    starts = np.flatnonzero(np.r_[True, xs[1:] != xs[:-1]])
    sizes = np.diff(np.r_[starts, len(xs)])
    mean_rank = starts + (sizes + 1) / 2.0  # ranks starts+1 .. starts+size averaged
    ranks = np.empty(len(x))
    ranks[order] = np.repeat(mean_rank, sizes)
    return ranks, sizes


def signed_rank_counts(n: int) -> np.ndarray:
    """(n(n+1)/2 + 1,) number of subsets of {1..n} with each sum: the null counts of W+ (times 2^-n)."""
    counts = np.zeros(n * (n + 1) // 2 + 1, dtype=np.float64)  # float: 2^50 is exact in float64
    counts[0] = 1.0
    for k in range(1, n + 1):
        counts[k:] = counts[k:] + counts[:-k]  # the right side is evaluated before the assignment
    return counts


def _normal_sf(z: float) -> float:
    return 0.5 * math.erfc(z / math.sqrt(2.0))


def wilcoxon_signed_rank(differences: Iterable[float], scale: float | None = None) -> Wilcoxon:
    """Two-sided Wilcoxon signed-rank test of (n,) paired differences (module docstring for the method).

    `scale`: the magnitude of the values the differences came from (ties and zeros are judged at
    1e-9 of it); default the largest |difference|.
    """
    d, _ = _finite(differences)
    tol = _tolerance(d) if scale is None else TIE_TOLERANCE * max(abs(scale), 1e-300)
    d = np.round(d / tol) * tol  # equal within the tolerance -> equal
    zeros = int((d == 0).sum())
    d = d[d != 0]
    n = len(d)
    if n == 0:
        return Wilcoxon(None, None, 0, zeros, "none", "no nonzero differences")
    ranks, ties = _ranks(np.abs(d))
    w_plus = float(ranks[d > 0].sum())
    if n <= EXACT_MAX_N and (ties == 1).all():
        counts = signed_rank_counts(n)
        total = 2.0**n
        w = int(round(w_plus))
        p_low = counts[: w + 1].sum() / total  # P(W+ <= w)
        p_high = counts[w:].sum() / total  # P(W+ >= w)
        return Wilcoxon(w_plus, float(min(1.0, 2.0 * min(p_low, p_high))), n, zeros, "exact")
    mean = n * (n + 1) / 4.0
    var = n * (n + 1) * (2 * n + 1) / 24.0 - float((ties**3 - ties).sum()) / 48.0
    if var <= 0:
        return Wilcoxon(w_plus, None, n, zeros, "none", "the signed ranks have no variance")
    z = (w_plus - mean) / math.sqrt(var)
    return Wilcoxon(w_plus, min(1.0, 2.0 * _normal_sf(abs(z))), n, zeros, "normal (tie-corrected)")


def probability_of_improvement(a: Iterable[float], b: Iterable[float], lower_is_better: bool = True) -> float | None:
    """Fraction of pairs (a[k], b[k]), shapes (n,), where A is better than B; ties count half. None if n = 0."""
    a = np.asarray(list(a), dtype=np.float64)
    b = np.asarray(list(b), dtype=np.float64)
    if a.shape != b.shape:
        raise ValueError(f"paired values need equal shapes, got {a.shape} and {b.shape}")
    if a.size == 0:
        return None
    tol = _tolerance(a, b)
    d = (a - b) if lower_is_better else (b - a)
    better = (d < -tol).sum()
    ties = (np.abs(d) <= tol).sum()
    return float((better + 0.5 * ties) / a.size)


def _by_key(observations: Iterable[Observation], method: str) -> dict[tuple[str, int], float]:
    out: dict[tuple[str, int], float] = {}
    for o in observations:
        if o.method == method:
            key = (o.fold, int(o.seed))
            if key in out:
                raise ValueError(f"two values for {method} on fold {o.fold} with seed {o.seed}")
            out[key] = float(o.value)
    return out


def paired_values(
    observations: Sequence[Observation], a: str, b: str
) -> tuple[list[tuple[str, int]], np.ndarray, np.ndarray, int]:
    """(sorted (fold, seed) keys both methods have finite values for, A's (n,), B's (n,), the number of
    keys only one has or with a value that is not finite)."""
    va, vb = _by_key(observations, a), _by_key(observations, b)
    keys = sorted(k for k in set(va) & set(vb) if math.isfinite(va[k]) and math.isfinite(vb[k]))
    unpaired = len(set(va) | set(vb)) - len(keys)
    return keys, np.array([va[k] for k in keys], np.float64), np.array([vb[k] for k in keys], np.float64), unpaired


def paired_comparison(
    observations: Sequence[Observation],
    a: str,
    b: str,
    seed: int,
    n_boot: int = N_BOOT,
    level: float = LEVEL,
    lower_is_better: bool = True,
    expand: bool = True,
) -> Comparison:
    """A vs B over the (fold, seed) keys where both have a finite value: d = A - B (module docstring)."""
    keys, xa, xb, unpaired = paired_values(observations, a, b)
    diff = mean_interval(xa - xb, seed, n_boot, level, expand)
    if len(keys) == 1:
        diff = Estimate(
            diff.mean, None, None, 1, level, 0, "1 pair: no interval from fewer than 2 (fold, seed) pairs", "none"
        )
    return Comparison(
        a,
        b,
        len(keys),
        diff,
        wilcoxon_signed_rank(xa - xb, _tolerance(xa, xb) / TIE_TOLERANCE),
        probability_of_improvement(xa, xb, lower_is_better),
        unpaired,
        lower_is_better,
        tuple(keys),
        tuple(float(v) for v in xa - xb),
    )


def group_estimates(
    observations: Sequence[Observation], seed: int, n_boot: int = N_BOOT, level: float = LEVEL, expand: bool = True
) -> dict[tuple[str, str], Estimate]:
    """{(fold, method): mean and bootstrap interval over the seeds}, in first-seen order."""
    groups: dict[tuple[str, str], list[float]] = {}
    for o in observations:
        groups.setdefault((o.fold, o.method), []).append(float(o.value))
    return {k: mean_interval(v, seed, n_boot, level, expand) for k, v in groups.items()}


def claim_summary(
    observations: Sequence[Observation],
    seed: int,
    pairs: Sequence[tuple[str, str]] = DEFAULT_PAIRS,
    n_boot: int = N_BOOT,
    level: float = LEVEL,
    lower_is_better: bool = True,
    expand: bool = True,
) -> dict[str, Any]:
    """JSON-able {"groups": [...], "comparisons": [...]} of `observations` (one metric).

    groups: per (fold, method) the seeds, values and their Estimate; comparisons: per pair (A, B)
    whose methods both occur, pooled over every fold, the Comparison.
    """
    seeds: dict[tuple[str, str], list[int]] = {}
    for o in observations:
        seeds.setdefault((o.fold, o.method), []).append(int(o.seed))
    groups = []
    for (fold, method), est in group_estimates(observations, seed, n_boot, level, expand).items():
        values = [o.value for o in observations if (o.fold, o.method) == (fold, method)]
        groups.append(
            {"fold": fold, "method": method, "seeds": seeds[(fold, method)], "values": values, **est.to_dict()}
        )
    methods = {o.method for o in observations}
    comparisons = [
        paired_comparison(observations, a, b, seed, n_boot, level, lower_is_better, expand).to_dict()
        for a, b in pairs
        if a in methods and b in methods
    ]
    return {"level": level, "n_boot": n_boot, "bootstrap_seed": seed, "groups": groups, "comparisons": comparisons}


def observations_from(table: Mapping[tuple[str, str, int], float]) -> list[Observation]:
    """{(fold, method, seed): value} -> Observations, in the mapping's order."""
    return [Observation(str(f), str(m), int(s), float(v)) for (f, m, s), v in table.items()]
