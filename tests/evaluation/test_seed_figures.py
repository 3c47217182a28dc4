"""The seed figures are written as PNGs that decode, with one-seed groups drawn without an interval."""

from __future__ import annotations

import cv2
import numpy as np

from wganvo.evaluation.seed_figures import paired_differences_figure, seed_intervals_figure
from wganvo.evaluation.stats import DEFAULT_PAIRS, Observation, group_estimates, paired_comparison

METHODS = ("wganvo_L_beta", "only_vo_L_beta", "simultaneous_L_beta", "wganvo_L_p")


def _observations(seeds=5) -> list[Observation]:
    rng = np.random.default_rng(0)
    base = {"wganvo_L_beta": 8.0, "only_vo_L_beta": 6.0, "simultaneous_L_beta": 11.0, "wganvo_L_p": 8.5}
    out = [
        Observation(f, m, s, base[m] + (4.0 if f == "07" else 0.0) + rng.normal(0, 1.2))
        for f in ("03", "07")
        for m in METHODS
        for s in range(seeds)
    ]
    out.append(Observation("07", "constant_motion", 0, 25.0))  # one seed: no interval
    return out


def _decoded(path):
    image = cv2.imread(str(path), cv2.IMREAD_COLOR)
    assert image is not None and image.shape[0] > 200 and image.shape[1] > 400
    assert image.std() > 10  # not a blank canvas
    return image


def test_seed_intervals_figure_writes_a_png(tmp_path):
    obs = _observations()
    est = group_estimates(obs, seed=0, n_boot=2000)
    assert est[("07", "constant_motion")].low is None
    path = seed_intervals_figure(tmp_path / "seeds.png", obs, est, order=(*METHODS, "constant_motion"))
    assert path == tmp_path / "seeds.png" and list(tmp_path.iterdir()) == [path]  # written atomically
    _decoded(path)


def test_paired_differences_figure_writes_a_png(tmp_path):
    obs = _observations()
    comparisons = [paired_comparison(obs, a, b, seed=0, n_boot=2000) for a, b in DEFAULT_PAIRS]
    one = [o for o in obs if o.seed == 0]  # one seed a fold: intervals exist over 2 folds only
    comparisons.append(paired_comparison([o for o in one if o.fold == "03"], *DEFAULT_PAIRS[0], seed=0))
    assert comparisons[-1].keys == (("03", 0),) and len(comparisons[0].differences) == 10
    _decoded(paired_differences_figure(tmp_path / "paired.png", comparisons))
    _decoded(paired_differences_figure(tmp_path / "empty.png", []))
