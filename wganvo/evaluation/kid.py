"""Kernel Inception Distance of generated vs real pairs, on the features of a fixed pose network (issue 22).

KID (Binkowski et al., "Demystifying MMD GANs", ICLR 2018) is the unbiased estimate of the squared
maximum mean discrepancy between two feature sets X (m, d) and Y (n, d) under the cubic
polynomial kernel k(x, y) = (x . y / d + 1)^3:

    KID = sum_{i != j} k(x_i, x_j) / (m (m - 1)) + sum_{i != j} k(y_i, y_j) / (n (n - 1))
          - 2 sum_{i, j} k(x_i, y j) / (m n)

Its expectation is 0 when X and Y come from one distribution (it can be slightly negative), and
it has no bias in the sample size, unlike FID. `kid_subsets` averages it over seeded subsets and
gives their spread, as the paper's reference code does.

Features: no Inception weights can be downloaded here, and the GAN's own critic is the network
being trained (a moving, adversarial yardstick). The fixed network is the critic trunk of a
finished Only-VO run (`models/finetune/XX/only_vo_L_beta/model.pt`, loaded with
`load_yardstick`, which refuses any other variant): trained on real pairs to read motion, never
adversarially. The features are the trunk's output, after its last LeakyReLU, flattened: (512 w)
x 3 x 4 values per pair (768 in the CPU profile, 6144 at width 1), exactly what the pose head
reads. `frozen_trunk` copies the trunk out, in eval mode, with no gradients, so no training step
can move it.

Standardised features (`generator_kid(standardize=True)`, the default): before the kernel, every
feature is shifted and scaled by the mean and standard deviation of the real sample's features.
Pose training makes the trunk's output nearly constant across pairs (on the tests' tiny world the
per-feature spread fell from 0.49 to 0.04 in 24 Only-VO steps, while the mean |feature| stayed
0.46), so on raw features the cubic kernel, which assumes features of unit scale, sees mostly that
constant and every KID shrinks with how long the yardstick was trained (there 80-fold for
untrained generated pairs). The real sample is fixed by the seed, so the transform is the same at
every checkpoint and the KIDs of a run stay comparable. Binkowski et al. use raw Inception
features; `standardize=False` gives that.

With the very same set on both sides the unbiased estimate is not 0 but slightly negative, about
-2 (mean k(x, x) - mean k(x, x')) / n (the diagonal is left out of one term only); two independent
samples of one distribution give 0 in expectation.

Why here and not in training/: KID is a measurement, like the report's other metrics; this module
imports only torch, numpy, wganvo.models and wganvo.data.pairs (which training/ imports anyway),
so a training loop that logs it per checkpoint pulls in nothing else of evaluation/.
"""

from __future__ import annotations

import copy
import os
from dataclasses import asdict, dataclass
from typing import Any

import numpy as np
import torch

from wganvo.data.pairs import PairDataset
from wganvo.errors import ConfigError
from wganvo.models.critic import Critic, images_to_input
from wganvo.models.export import load_pose_model
from wganvo.models.generator import Generator

FEATURE_LAYER = "critic trunk output (after the last LeakyReLU), flattened: the pose head's input"


def load_yardstick(
    path: str | os.PathLike[str], fold: str | None = None
) -> tuple[torch.nn.Module, Critic, dict[str, Any]]:
    """(frozen trunk, pose model in eval mode, meta) of an Only-VO `model.pt`: the fixed network of KID
    and of the plausibility check. Refuses a model of another variant (a WGANVO or simultaneous
    critic started from, or trained with, a GAN's critic: no independent yardstick) and, with
    `fold`, a model of another fold."""
    critic, meta = load_pose_model(path)
    if meta.get("variant") != "only_vo":
        raise ConfigError(
            f"{path}: the KID features come from an Only-VO pose model (never trained adversarially); this one is "
            f"run {meta.get('run')!r} (variant {meta.get('variant')!r})"
        )
    if fold is not None and meta.get("fold") != fold:
        raise ConfigError(f"{path}: an Only-VO model of fold {meta.get('fold')!r}, expected fold {fold!r}")
    return frozen_trunk(critic), critic, meta


def frozen_trunk(critic: Critic, device: str | torch.device = "cpu") -> torch.nn.Module:
    """A copy of `critic.trunk` on `device`, in eval mode, requires_grad off: the fixed feature network."""
    trunk = copy.deepcopy(critic.trunk).to(device).float().eval()
    for p in trunk.parameters():
        p.requires_grad_(False)
    return trunk


def pair_features(trunk: torch.nn.Module, pairs: torch.Tensor | np.ndarray, batch: int = 64) -> np.ndarray:
    """(N, 2, 96, 128) pairs, uint8 or float in [-1, 1] -> (N, D) float64 features of `trunk`, in batches."""
    x = torch.as_tensor(pairs)
    if x.ndim != 4 or x.shape[1] != 2:
        raise ValueError(f"pair_features expects pairs (N, 2, H, W), got {tuple(x.shape)}")
    if trunk.training:
        raise ValueError("pair_features needs the trunk in eval mode (frozen_trunk)")
    device = next(trunk.parameters()).device
    out = []
    with torch.inference_mode():
        for start in range(0, len(x), batch):
            chunk = x[start : start + batch]
            chunk = images_to_input(chunk) if chunk.dtype == torch.uint8 else chunk.float()
            out.append(trunk(chunk.to(device)).flatten(1).double().cpu())  # (b, 512w * 3 * 4)
    if not out:
        return np.zeros((0, 0))
    return torch.cat(out).numpy()


def polynomial_kernel(x: np.ndarray, y: np.ndarray) -> np.ndarray:
    """(m, d), (n, d) -> (m, n) kernel matrix (x . y / d + 1)^3."""
    d = x.shape[1]
    return (x @ y.T / d + 1.0) ** 3


def kid(fx: np.ndarray, fy: np.ndarray) -> float:
    """Unbiased MMD^2 (module docstring) of features (m, d) and (n, d), m, n >= 2."""
    fx, fy = np.asarray(fx, np.float64), np.asarray(fy, np.float64)
    if fx.ndim != 2 or fy.ndim != 2 or fx.shape[1] != fy.shape[1]:
        raise ValueError(f"kid expects feature sets (m, d) and (n, d), got {fx.shape} and {fy.shape}")
    m, n = len(fx), len(fy)
    if m < 2 or n < 2:
        raise ValueError(f"kid needs at least 2 samples a set, got {m} and {n}")
    kxx, kyy, kxy = polynomial_kernel(fx, fx), polynomial_kernel(fy, fy), polynomial_kernel(fx, fy)
    xx = (kxx.sum() - np.trace(kxx)) / (m * (m - 1))
    yy = (kyy.sum() - np.trace(kyy)) / (n * (n - 1))
    return float(xx + yy - 2.0 * kxy.mean())


def standardize_features(reference: np.ndarray, *others: np.ndarray) -> tuple[np.ndarray, ...]:
    """(reference (n, d), others (m_k, d) ...) shifted and scaled by the reference's per-feature mean and
    standard deviation (a feature constant in the reference is only shifted)."""
    mean, std = reference.mean(0), reference.std(0)
    std = np.where(std > 0, std, 1.0)
    return tuple((f - mean) / std for f in (reference, *others))


def kid_subsets(
    fx: np.ndarray, fy: np.ndarray, seed: int, n_subsets: int = 10, subset_size: int = 100
) -> tuple[float, float]:
    """(mean, std) of `kid` over `n_subsets` seeded random subsets of both sets ((m, d), (n, d)),
    each of min(subset_size, m, n) samples drawn without replacement."""
    size = min(subset_size, len(fx), len(fy))
    rng = np.random.default_rng(seed)
    values = [
        kid(fx[rng.choice(len(fx), size, replace=False)], fy[rng.choice(len(fy), size, replace=False)])
        for _ in range(n_subsets)
    ]
    return float(np.mean(values)), (float(np.std(values, ddof=1)) if n_subsets > 1 else 0.0)


@dataclass(frozen=True)
class KIDResult:
    """KID of generated vs real pairs: over all samples (`kid`) and over subsets (mean, std)."""

    kid: float
    subset_mean: float
    subset_std: float
    n_generated: int
    n_real: int
    features: int  # D
    standardized: bool
    layer: str = FEATURE_LAYER

    def to_dict(self) -> dict[str, Any]:
        return asdict(self)


def generated_pairs(generator: Generator, n: int, seed: int, batch: int = 64) -> torch.Tensor:
    """(n, 2, 96, 128) float pairs in [-1, 1] from `n` noise vectors drawn with `seed` (the training
    RNG untouched), the generator in eval mode (as the sample grids draw them), its mode restored."""
    z = torch.randn(n, generator.cfg.z_dim, generator=torch.Generator().manual_seed(seed))
    device = next(generator.parameters()).device
    was_training = generator.training
    generator.eval()
    try:
        with torch.inference_mode():
            return torch.cat([generator(z[s : s + batch].to(device)).float().cpu() for s in range(0, n, batch)])
    finally:
        generator.train(was_training)


def real_pairs(dataset: PairDataset, n: int, seed: int) -> np.ndarray:
    """(min(n, P), 2, H, W) uint8: `n` of the dataset's P pairs, drawn with `seed` without replacement."""
    idx = np.sort(np.random.default_rng(seed).permutation(len(dataset))[: min(n, len(dataset))])
    return dataset.batch(idx).images


def generator_kid(
    generator: Generator,
    trunk: torch.nn.Module,
    real: PairDataset,
    n: int,
    seed: int,
    n_subsets: int = 10,
    subset_size: int = 100,
    standardize: bool = True,
) -> KIDResult:
    """KID between `n` generated pairs and `n` pairs of `real` (the fold's training pairs, the GAN's
    own data), on `trunk` features (`frozen_trunk`). Seeded: the same generator, trunk, data and
    seed give the same numbers. `standardize`: features in units of the real sample's spread
    (module docstring)."""
    fake = pair_features(trunk, generated_pairs(generator, n, seed))
    true = pair_features(trunk, real_pairs(real, n, seed + 1))
    if standardize:
        true, fake = standardize_features(true, fake)
    mean, std = kid_subsets(fake, true, seed, n_subsets, subset_size)
    return KIDResult(kid(fake, true), mean, std, len(fake), len(true), fake.shape[1], standardize)
