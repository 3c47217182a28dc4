"""Seed statistics against hand-computed and published cases: intervals, Wilcoxon, paired comparisons."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

from wganvo.evaluation.paper_results import TRAINING_TYPES
from wganvo.evaluation.stats import (
    Observation,
    bootstrap_means,
    claim_summary,
    expanded_level,
    group_estimates,
    mean_interval,
    paired_comparison,
    probability_of_improvement,
    signed_rank_counts,
    student_t_quantile,
    wilcoxon_signed_rank,
)

# Hollander & Wolfe, Nonparametric Statistical Methods, Example 3.1 (Hamilton depression scale
# before (x) and after (y) a tranquilliser; also the example of R's wilcox.test): V = W+ = 40,
# one-sided p = 0.01953, so two-sided 0.0390625 = 20 / 512.
HW_X = [1.83, 0.50, 1.62, 2.48, 1.68, 1.88, 1.55, 3.06, 1.30]
HW_Y = [0.878, 0.647, 0.598, 2.05, 1.06, 1.29, 1.06, 3.14, 1.29]


def test_wilcoxon_exact_on_the_textbook_example():
    w = wilcoxon_signed_rank(np.subtract(HW_X, HW_Y))
    assert w.method == "exact" and w.n == 9 and w.zeros == 0
    assert w.statistic == 40.0
    assert w.p == pytest.approx(20 / 512, abs=1e-12)
    # A sign flip of every difference is the same two-sided test, W+ becomes W- = 5.
    flipped = wilcoxon_signed_rank(np.subtract(HW_Y, HW_X))
    assert flipped.statistic == 5.0 and flipped.p == pytest.approx(w.p)


def test_signed_rank_null_counts_are_the_subset_sums():
    # n = 3: subsets of {1, 2, 3} have sums 0, 1, 2, 3, 3, 4, 5, 6.
    assert signed_rank_counts(3).tolist() == [1, 1, 1, 2, 1, 1, 1]
    assert signed_rank_counts(20).sum() == 2.0**20


def test_wilcoxon_normal_approximation_with_ties_and_a_zero():
    # Wikipedia's example: d = x2 - x1; one zero (dropped), |d| = 5 twice (average rank 1.5).
    d = [15, -7, 5, 20, 0, -9, 17, -12, 5, -10]
    w = wilcoxon_signed_rank(d)
    assert w.method == "normal (tie-corrected)" and w.n == 9 and w.zeros == 1
    # By hand: ranks of |d| 5, 5, 7, 9, 10, 12, 15, 17, 20 are 1.5, 1.5, 3, ..., 9; W+ = 7 + 1.5 + 9 + 8 + 1.5.
    assert w.statistic == 27.0
    var = 9 * 10 * 19 / 24 - (2**3 - 2) / 48  # 71.125: one pair of ties
    z = (27 - 22.5) / math.sqrt(var)
    assert w.p == pytest.approx(math.erfc(z / math.sqrt(2)), rel=1e-12)
    assert w.p == pytest.approx(0.5936, abs=1e-4)


def test_wilcoxon_matches_scipy_where_it_is_installed():
    stats = pytest.importorskip("scipy.stats")
    rng = np.random.default_rng(3)
    for n in (5, 12, 30):
        d = rng.normal(0.3, 1.0, n)
        assert wilcoxon_signed_rank(d).p == pytest.approx(stats.wilcoxon(d, method="exact").pvalue, rel=1e-9)
    d = np.round(rng.normal(0.3, 1.0, 40), 1)  # ties
    ours = wilcoxon_signed_rank(d)
    assert ours.method.startswith("normal")
    assert ours.p == pytest.approx(stats.wilcoxon(d, method="approx", zero_method="wilcox").pvalue, rel=1e-9)


def test_wilcoxon_without_nonzero_differences_gives_no_p():
    # 1e-17 next to values of magnitude 8 is a rounding error, not a difference
    w = wilcoxon_signed_rank([0.0, 0.0, 1e-17], scale=8.0)
    assert w.p is None and w.n == 0 and w.zeros == 3 and "no nonzero" in w.reason
    # the same two runs compared: no test, and every pair a tie
    same = [
        Observation(f, m, s, 0.1 * (s + 1) + 8.09 - 6.05)
        for f in ("03", "07")
        for s in range(3)
        for m in ("wganvo_L_beta", "only_vo_L_beta")
    ]
    c = paired_comparison(same, "wganvo_L_beta", "only_vo_L_beta", seed=0)
    assert c.wilcoxon.p is None and c.p_improvement == 0.5 and c.difference.mean == 0.0


def _coverage(n: int, trials: int, expand: bool) -> float:
    rng = np.random.default_rng(n)
    hits = 0
    for k in range(trials):
        est = mean_interval(rng.normal(3.0, 2.0, n), seed=k, n_boot=2000, expand=expand)
        hits += est.low <= 3.0 <= est.high
    return hits / trials


def test_the_interval_covers_the_true_mean_about_95_percent_of_the_time():
    # 400 samples of n from N(3, 2^2); a 68 % or a 99.9 % interval would fail these bounds
    # (binomial sd of a 95 % coverage over 400 trials: 1.1 points).
    assert 0.92 <= _coverage(10, 400, expand=True) <= 0.98
    assert 0.90 <= _coverage(20, 400, expand=False) <= 0.975  # plain percentile, a little narrow
    # with the seeds a claim will have (5), the plain percentile interval is clearly too narrow (~83 %)
    assert _coverage(5, 400, expand=False) < 0.88 < _coverage(5, 400, expand=True)


def test_student_t_quantiles_and_the_expanded_level():
    # tables: t_0.975 with 1, 4, 9 degrees of freedom; t_0.95 with 2
    assert student_t_quantile(0.975, 1) == pytest.approx(12.7062, abs=1e-4)
    assert student_t_quantile(0.975, 4) == pytest.approx(2.7764, abs=1e-4)
    assert student_t_quantile(0.975, 9) == pytest.approx(2.2622, abs=1e-4)
    assert student_t_quantile(0.95, 2) == pytest.approx(2.9200, abs=1e-4)
    assert 0.95 < expanded_level(0.95, 20) < expanded_level(0.95, 5) < 1.0


def test_few_values_get_an_interval_with_a_note():
    est = mean_interval([5.0, 6.0, 9.0], seed=0)
    assert est.low >= 5.0 and est.high <= 9.0 and "at most 75.0%" in est.note
    assert "at most 93.8%" in mean_interval([5.0, 6.0, 9.0, 7.0, 6.5], seed=0).note  # 5 seeds: 1 - 2^-4
    assert mean_interval([5.0, 6.0, 9.0, 7.0, 6.5, 8.0], seed=0).note is None


def test_the_interval_is_seeded_and_ordered():
    x = [4.0, 7.5, 5.1, 6.2, 9.0]
    a, b = mean_interval(x, seed=7), mean_interval(x, seed=7)
    assert a == b and a.low < a.mean < a.high and a.mean == pytest.approx(np.mean(x))
    assert np.array_equal(bootstrap_means(np.array(x), 1, 50), bootstrap_means(np.array(x), 1, 50))
    assert not np.array_equal(bootstrap_means(np.array(x), 1, 50), bootstrap_means(np.array(x), 2, 50))


def test_one_seed_says_that_no_interval_exists():
    est = mean_interval([6.05], seed=0)
    assert est.mean == 6.05 and est.low is None and est.high is None and est.n == 1
    assert "no interval" in est.reason
    none = mean_interval([float("nan")], seed=0)
    assert none.mean is None and none.excluded == 1 and none.reason == "no finite values"


def test_probability_of_improvement_counts_ties_half():
    assert probability_of_improvement([1, 2, 3, 4], [2, 2, 1, 5]) == pytest.approx((2 + 0.5) / 4)
    assert probability_of_improvement([1, 2, 3, 4], [2, 2, 1, 5], lower_is_better=False) == pytest.approx(1.5 / 4)
    assert probability_of_improvement([], []) is None


def _obs(table):
    return [Observation(f, m, s, v) for (f, m, s), v in table.items()]


def test_paired_comparison_pairs_by_fold_and_seed():
    table = {
        ("03", "wganvo_L_beta", 0): 8.0,
        ("03", "only_vo_L_beta", 0): 6.0,
        ("03", "wganvo_L_beta", 1): 7.0,
        ("03", "only_vo_L_beta", 1): 7.5,
        ("07", "wganvo_L_beta", 0): 12.0,
        ("07", "only_vo_L_beta", 0): 9.0,
        ("07", "wganvo_L_beta", 1): 10.0,
        ("07", "only_vo_L_beta", 1): 11.0,
        ("07", "wganvo_L_beta", 2): 5.0,  # no Only-VO partner
    }
    c = paired_comparison(_obs(table), "wganvo_L_beta", "only_vo_L_beta", seed=0)
    # d = 2, -0.5, 3, -1 (fold 03 seeds 0, 1; fold 07 seeds 0, 1)
    assert c.n_pairs == 4 and c.unpaired == 1
    assert c.difference.mean == pytest.approx(0.875)
    assert c.difference.low < 0.875 < c.difference.high
    assert c.p_improvement == 0.5
    # exact: |d| ranks 0.5->1, 1->2, 2->3, 3->4; W+ = 3 + 4 = 7; of the 16 subsets of {1, 2, 3, 4},
    # 5 sum to >= 7 ({3,4}, {1,2,4}, {1,3,4}, {2,3,4}, {1,2,3,4}): p = 2 * 5 / 16
    assert c.wilcoxon.method == "exact" and c.wilcoxon.statistic == 7.0
    assert c.wilcoxon.p == pytest.approx(2 * 5 / 16)


def test_one_pair_gives_no_interval():
    table = {("03", "wganvo_L_beta", 0): 8.0, ("03", "only_vo_L_beta", 0): 6.0}
    c = paired_comparison(_obs(table), "wganvo_L_beta", "only_vo_L_beta", seed=0)
    assert c.n_pairs == 1 and c.difference.mean == 2.0 and c.difference.low is None
    assert "no interval" in c.difference.reason
    assert c.wilcoxon.p == 1.0  # n = 1: both signs equally likely


def test_a_duplicate_run_is_refused():
    table = [
        Observation("03", "wganvo_L_beta", 0, 1.0),
        Observation("03", "wganvo_L_beta", 0, 2.0),
        Observation("03", "only_vo_L_beta", 0, 1.0),
    ]
    with pytest.raises(ValueError, match="two values for wganvo_L_beta on fold 03 with seed 0"):
        paired_comparison(table, "wganvo_L_beta", "only_vo_L_beta", seed=0)


def test_the_papers_table_gives_the_issues_figures():
    # Issue 22: over the paper's 11 folds WGANVO wins 8, Wilcoxon p = 0.18, interval of the gain [-0.2, 4.7].
    obs = [Observation(s, m, 0, v[0]) for s, row in TRAINING_TYPES.items() for m, v in row.items()]
    c = paired_comparison(obs, "wganvo_L_beta", "only_vo_L_beta", seed=0, expand=False)
    assert c.n_pairs == 11 and c.p_improvement == pytest.approx(8 / 11)
    assert c.wilcoxon.method == "exact" and c.wilcoxon.p == pytest.approx(0.1748, abs=1e-4)
    assert c.difference.low == pytest.approx(-4.7, abs=0.15) and c.difference.high == pytest.approx(0.2, abs=0.15)
    wide = paired_comparison(obs, "wganvo_L_beta", "only_vo_L_beta", seed=0).difference  # expanded: wider
    assert wide.low < c.difference.low and wide.high > c.difference.high and wide.interval.startswith("expanded")


def test_claim_summary_is_json_and_groups_per_fold_and_method():
    table = {
        (f, m, s): 5.0 + s + (m == "wganvo_L_beta")
        for f in ("03", "07")
        for s in range(3)
        for m in ("wganvo_L_beta", "only_vo_L_beta")
    }
    out = json.loads(json.dumps(claim_summary(_obs(table), seed=0, n_boot=500)))
    assert len(out["groups"]) == 4
    g = next(g for g in out["groups"] if g["fold"] == "03" and g["method"] == "wganvo_L_beta")
    assert g["seeds"] == [0, 1, 2] and g["mean"] == pytest.approx(7.0) and g["n"] == 3 and g["note"]
    [c] = out["comparisons"]  # only the pair whose methods are present
    assert (c["a"], c["b"], c["n_pairs"]) == ("wganvo_L_beta", "only_vo_L_beta", 6)
    assert c["difference"]["mean"] == pytest.approx(1.0) and c["p_improvement"] == 0.0
    assert c["difference"]["low"] == c["difference"]["high"] == pytest.approx(1.0)  # every d is 1
    assert group_estimates(_obs(table), seed=0, n_boot=500)[("07", "only_vo_L_beta")].mean == pytest.approx(6.0)
