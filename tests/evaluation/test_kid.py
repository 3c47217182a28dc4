"""KID on a frozen pose-model trunk, and the pose plausibility of generated pairs, on the tiny world."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
import torch

from tests.training.tiny_world import make_world
from wganvo.config import ModelConfig
from wganvo.data.pairs import training_split
from wganvo.errors import ConfigError
from wganvo.evaluation.kid import (
    frozen_trunk,
    generated_pairs,
    generator_kid,
    kid,
    kid_subsets,
    load_yardstick,
    pair_features,
    polynomial_kernel,
    real_pairs,
    standardize_features,
)
from wganvo.evaluation.plausibility import (
    compare_motions,
    ks_statistic,
    motion_summary,
    pose_plausibility,
    quality_metrics,
    sample_quality,
)
from wganvo.models import Critic, Generator, images_to_input, load_pose_model, save_pose_model
from wganvo.training.losses import pose_loss

MODEL = ModelConfig(width=0.125, dropout=0.0)


@pytest.fixture(scope="module")
def fold(tmp_path_factory):
    """(training pairs of fold 03 of the tiny world, the held-out sequence's pairs)."""
    frames, _ = make_world(tmp_path_factory.mktemp("kid_world"), frames=40)
    train = training_split(frames, None, ("00", "01", "02", "03"), "03")
    held = training_split(frames, None, ("03",), None, mirrored=False)
    return train, held


@pytest.fixture(scope="module")
def only_vo_model(fold, tmp_path_factory) -> Path:
    """A pose model trained on the fold's real pairs only (Only-VO's recipe, shortened), as model.pt."""
    train, _ = fold
    torch.manual_seed(0)
    critic = Critic(MODEL)
    with torch.no_grad():
        critic.pose_head[-1].bias[:3] = torch.from_numpy(train.t.mean(0))
    opt = torch.optim.Adam(critic.pose_parameters(), lr=1e-3, betas=(0.9, 0.999))
    rng = np.random.default_rng(0)
    for _ in range(12):  # a few steps: the trunk only has to be fixed and to have seen real pairs
        b = train.batch(rng.choice(len(train), 8, replace=False))
        _, t, q = critic(images_to_input(torch.from_numpy(b.images)), heads="pose")
        loss = pose_loss(t, q, torch.from_numpy(b.t), torch.from_numpy(b.q), beta=10.0)
        opt.zero_grad()
        loss.backward()
        opt.step()
    path = tmp_path_factory.mktemp("only_vo") / "model.pt"
    save_pose_model(path, critic, MODEL, {"run": "only_vo_L_beta", "variant": "only_vo", "fold": "03"})
    return path


@pytest.fixture(scope="module")
def trunk(only_vo_model):
    trunk, critic, meta = load_yardstick(only_vo_model, fold="03")
    assert meta["run"] == "only_vo_L_beta" and not critic.training
    return trunk


def test_the_yardstick_is_an_only_vo_model_of_the_fold(only_vo_model, tmp_path):
    critic, _ = load_pose_model(only_vo_model)
    with pytest.raises(ConfigError, match="fold '03', expected fold '07'"):
        load_yardstick(only_vo_model, fold="07")
    save_pose_model(tmp_path / "w.pt", critic, MODEL, {"run": "wganvo_L_beta", "variant": "wganvo", "fold": "03"})
    with pytest.raises(ConfigError, match="Only-VO pose model .* run 'wganvo_L_beta'"):
        load_yardstick(tmp_path / "w.pt")


def test_kid_is_the_unbiased_mmd_of_the_cubic_kernel():
    rng = np.random.default_rng(0)
    x, y = rng.normal(size=(5, 3)), rng.normal(size=(4, 3))

    def k(a, b):
        return (a @ b / 3 + 1) ** 3

    xx = sum(k(x[i], x[j]) for i in range(5) for j in range(5) if i != j) / 20
    yy = sum(k(y[i], y[j]) for i in range(4) for j in range(4) if i != j) / 12
    xy = sum(k(x[i], y[j]) for i in range(5) for j in range(4)) / 20
    assert kid(x, y) == pytest.approx(xx + yy - 2 * xy, rel=1e-12)
    assert polynomial_kernel(x, y).shape == (5, 4)
    with pytest.raises(ValueError, match="at least 2 samples"):
        kid(x[:1], y)


def test_kid_is_about_zero_for_one_distribution_and_positive_for_two():
    rng = np.random.default_rng(1)
    same = [kid(rng.normal(size=(200, 16)), rng.normal(size=(200, 16))) for _ in range(20)]
    shifted = kid(rng.normal(size=(200, 16)), rng.normal(0.5, 1.0, size=(200, 16)))
    # unbiased: the mean over draws is 0 within its standard error; a shift of 0.5 sd per feature
    # gives about 3 * 16 * 0.25 / 16 = 0.75 (the kernel's linear term) and more
    assert abs(np.mean(same)) < 3 * np.std(same) / np.sqrt(len(same)) + 1e-3
    assert shifted > 0.5 and shifted > 20 * max(abs(v) for v in same)


def test_the_feature_network_is_frozen_and_deterministic(only_vo_model, trunk, fold):
    train, _ = fold
    assert not trunk.training and all(not p.requires_grad for p in trunk.parameters())
    pairs = real_pairs(train, 24, seed=0)
    f1 = pair_features(trunk, pairs)
    # the trunk is a copy: training the critic it came from does not move it
    critic, _ = load_pose_model(only_vo_model)
    with torch.no_grad():
        for p in critic.parameters():
            p.add_(0.1)
    f2 = pair_features(trunk, pairs, batch=5)
    assert f1.shape == (24, 64 * 3 * 4) and f1.dtype == np.float64
    np.testing.assert_array_equal(f1, f2)  # batching changes nothing either
    # uint8 and the same pairs in [-1, 1] are the same input
    np.testing.assert_allclose(pair_features(trunk, pairs.astype(np.float32) / 127.5 - 1.0), f1, rtol=1e-5, atol=1e-6)
    with pytest.raises(ValueError, match="eval mode"):
        pair_features(frozen_trunk(critic).train(), pairs)


def test_kid_of_identical_sets_is_its_small_known_bias():
    rng = np.random.default_rng(2)
    x = rng.normal(size=(150, 8))
    k = polynomial_kernel(x, x)
    off = (k.sum() - np.trace(k)) / (150 * 149)
    # KID(X, X) = 2 (off - mean k) = -2 (mean diag - off) / n exactly: about 0, slightly negative
    assert kid(x, x) == pytest.approx(-2 * (np.trace(k) / 150 - off) / 150, rel=1e-9)
    assert -0.2 < kid(x, x) < 0


def test_kid_of_real_pairs_is_about_zero_and_of_noise_and_generated_pairs_not(trunk, fold):
    train, held = fold
    real = pair_features(trunk, real_pairs(train, 200, seed=0))
    noise = np.random.default_rng(0).integers(0, 256, size=(100, 2, 96, 128), dtype=np.uint8)
    torch.manual_seed(0)
    fake = pair_features(trunk, generated_pairs(Generator(MODEL), 100, seed=3))
    a, b, fn, fg = standardize_features(real[:100], real[100:], pair_features(trunk, noise), fake)
    same, to_noise, to_fake = kid(a, b), kid(a, fn), kid(a, fg)
    # two disjoint samples of the fold's training pairs: about 0 next to noise and untrained pairs
    assert abs(same) < 0.1 * to_noise and to_noise < to_fake
    mean, std = kid_subsets(a, fn, seed=0, n_subsets=5, subset_size=50)
    assert mean > 3 * std > 0
    # raw features tell the same story at a smaller scale (module docstring)
    assert abs(kid(real[:100], real[100:])) < kid(real[:100], pair_features(trunk, noise)) < kid(real[:100], fake)


def test_generator_kid_is_seeded_and_leaves_the_generator_as_it_was(trunk, fold):
    train, _ = fold
    torch.manual_seed(0)
    generator = Generator(MODEL).train()
    a = generator_kid(generator, trunk, train, n=64, seed=3, n_subsets=4, subset_size=32)
    b = generator_kid(generator, trunk, train, n=64, seed=3, n_subsets=4, subset_size=32)
    assert a == b and generator.training
    assert a.n_generated == a.n_real == 64 and a.features == 768 and "pose head" in a.layer and a.standardized
    assert a.kid > 0.5  # an untrained generator's pairs are not the world's
    raw = generator_kid(generator, trunk, train, n=64, seed=3, n_subsets=2, subset_size=32, standardize=False)
    assert not raw.standardized and 0 < raw.kid < a.kid
    pairs = generated_pairs(generator, 5, seed=3)
    assert pairs.shape == (5, 2, 96, 128) and pairs.abs().max() <= 1.0
    assert a.to_dict()["kid"] == a.kid


def test_ks_statistic_by_hand():
    # F_a - F_b at 2: 2/3 - 0; the largest gap
    assert ks_statistic(np.array([1.0, 2.0, 3.0]), np.array([2.5, 3.5])) == pytest.approx(2 / 3)
    assert ks_statistic(np.array([1.0, 2.0]), np.array([2.0, 1.0])) == 0.0
    assert ks_statistic(np.array([0.0]), np.array([5.0])) == 1.0


def test_a_pose_model_that_always_reads_1_2_m_forward(fold):
    train, _ = fold
    critic = Critic(MODEL)
    with torch.no_grad():
        critic.pose_head[-1].weight.zero_()
        critic.pose_head[-1].bias.copy_(torch.tensor([0.0, 0.0, 1.2, 1.0, 0.0, 0.0, 0.0]))
    noise = torch.rand(10, 2, 96, 128) * 2 - 1
    out = pose_plausibility(critic.train(), noise, train.t, train.q)
    assert critic.training  # its mode is restored
    g = out["generated"]
    assert g["n"] == 10 and g["t_norm_median"] == pytest.approx(1.2, abs=1e-6)
    assert g["forward_fraction"] == 1.0 and g["rotation_deg_median"] == pytest.approx(0.0, abs=1e-3)
    labels = out["labels"]
    norms = np.linalg.norm(train.t, axis=1)
    assert labels["t_norm_median"] == pytest.approx(np.median(norms), rel=1e-6)
    assert labels["forward_fraction"] == pytest.approx((train.t[:, 2] > 0).mean())
    # every generated |t| is 1.2: the KS gap is the larger of F_ref(1.2-) and 1 - F_ref(1.2)
    below = (norms < 1.2).mean()
    assert out["generated_vs_labels"]["ks_t_norm"] == pytest.approx(max(below, 1 - (norms <= 1.2).mean()), abs=1e-6)


def test_plausibility_of_real_pairs_under_the_only_vo_model(only_vo_model, fold):
    train, _ = fold
    critic, _ = load_pose_model(only_vo_model)
    pairs = real_pairs(train, 64, seed=1)
    out = pose_plausibility(critic, pairs, train.t, train.q, real_pairs=pairs)
    assert out["generated"] == out["predicted_real"]
    assert out["generated_vs_predicted_real"]["ks_t_norm"] == 0.0
    assert out["generated"]["forward_fraction"] > 0.9  # the tiny world drives forward
    summary = motion_summary(np.array([[0.0, 0.0, 1.0], [0.0, 0.0, -2.0], [3.0, 4.0, 0.0]]))
    assert summary["t_norm_median"] == 2.0 and summary["forward_fraction"] == pytest.approx(1 / 3)
    assert summary["t_forward_mean"] == pytest.approx(-1 / 3) and "rotation_deg_median" not in summary
    assert compare_motions(train.t, train.t)["ks_t_forward"] == 0.0


def test_sample_quality_of_a_checkpoint(only_vo_model, fold):
    train, _ = fold
    trunk, critic, _ = load_yardstick(only_vo_model)
    torch.manual_seed(0)
    generator = Generator(MODEL)
    q = sample_quality(generator, trunk, critic, train, n=32, seed=5, n_subsets=2, subset_size=16)
    assert q["kid"]["n_generated"] == 32 and q["plausibility"]["generated"]["n"] == 32
    assert q["plausibility"]["labels"]["n"] == len(train)
    m = quality_metrics(q)
    assert m["kid"] == q["kid"]["kid"] and set(m) >= {"kid_std", "gen_forward_fraction", "vs_labels_ks_t_norm"}
    assert all(isinstance(v, float) and np.isfinite(v) for v in m.values())
