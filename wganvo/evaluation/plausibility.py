"""Does a pose model read plausible motion from generated pairs? (issue 22)

A generator that has learned the structure of consecutive frames makes pairs whose content moves
like a car's: mostly forward, by about the training set's step, with little rotation. The pose
head of a finished pose model (an Only-VO or WGANVO `model.pt`) is asked what motion it sees in
generated pairs, and its answers are summarised beside the real training labels (and, when
given, beside what the same model reads from real pairs, which separates the generator's
failings from the model's):

- translation norm |t| (metres per pair): mean, median, 10th and 90th percentile;
- the forward component t_z (camera z is forward, DESIGN.md conventions): mean, and the fraction
  of pairs that move forward (t_z > 0);
- rotation angle 2 acos |w| (degrees): median;
- against the reference: the two-sample Kolmogorov-Smirnov statistic (largest gap of the two
  empirical CDFs, 0 = same distribution, 1 = disjoint) of |t| and of t_z, and the fraction of
  generated |t| inside the reference's 1st..99th percentile.

Pure functions of their inputs: no randomness (the pose model is run in eval mode, without
dropout), numbers only, JSON-able. `sample_quality` measures one GAN checkpoint both ways (KID,
evaluation/kid.py, and this check) and `quality_metrics` flattens that to MLflow metric names.
"""

from __future__ import annotations

from collections.abc import Mapping

import numpy as np
import torch

from wganvo.data.pairs import PairDataset
from wganvo.evaluation.kid import generated_pairs, generator_kid, real_pairs
from wganvo.models.critic import Critic, images_to_input
from wganvo.models.generator import Generator


def predict_motion(critic: Critic, pairs: torch.Tensor | np.ndarray, batch: int = 64) -> tuple[np.ndarray, np.ndarray]:
    """(N, 2, 96, 128) pairs, uint8 or float in [-1, 1] -> (t (N, 3), q (N, 4)) float64 from the pose head
    (eval mode for the call, the model's mode restored; no gradients)."""
    x = torch.as_tensor(pairs)
    if x.ndim != 4 or x.shape[1] != 2:
        raise ValueError(f"predict_motion expects pairs (N, 2, H, W), got {tuple(x.shape)}")
    device = next(critic.parameters()).device
    was_training = critic.training
    critic.eval()
    ts, qs = [], []
    try:
        with torch.inference_mode():
            for start in range(0, len(x), batch):
                chunk = x[start : start + batch]
                chunk = images_to_input(chunk) if chunk.dtype == torch.uint8 else chunk.float()
                _, t, q = critic(chunk.to(device), heads="pose")
                ts.append(t.double().cpu())
                qs.append(q.double().cpu())
    finally:
        critic.train(was_training)
    if not ts:
        return np.zeros((0, 3)), np.zeros((0, 4))
    return torch.cat(ts).numpy(), torch.cat(qs).numpy()


def ks_statistic(a: np.ndarray, b: np.ndarray) -> float:
    """Two-sample Kolmogorov-Smirnov statistic of (n,) and (m,) samples: max |F_a(x) - F_b(x)|."""
    a, b = np.sort(np.asarray(a, np.float64)), np.sort(np.asarray(b, np.float64))
    if a.size == 0 or b.size == 0:
        raise ValueError("ks_statistic needs two non-empty samples")
    grid = np.concatenate([a, b])
    fa = np.searchsorted(a, grid, side="right") / a.size
    fb = np.searchsorted(b, grid, side="right") / b.size
    return float(np.abs(fa - fb).max())


def motion_summary(t: np.ndarray, q: np.ndarray | None = None) -> dict[str, float]:
    """Summary numbers (module docstring) of motions t (N, 3) and, if given, q (N, 4) w-first."""
    t = np.asarray(t, np.float64)
    if t.ndim != 2 or t.shape[1] != 3 or len(t) == 0:
        raise ValueError(f"motion_summary expects translations (N, 3) with N >= 1, got {t.shape}")
    norm = np.linalg.norm(t, axis=1)
    p10, p50, p90 = np.percentile(norm, [10, 50, 90])
    out = {
        "n": float(len(t)),
        "t_norm_mean": float(norm.mean()),
        "t_norm_median": float(p50),
        "t_norm_p10": float(p10),
        "t_norm_p90": float(p90),
        "t_forward_mean": float(t[:, 2].mean()),
        "forward_fraction": float((t[:, 2] > 0).mean()),
    }
    if q is not None:
        q = np.asarray(q, np.float64)
        angle = 2.0 * np.arccos(np.clip(np.abs(q[:, 0]) / np.linalg.norm(q, axis=1), 0.0, 1.0))
        out["rotation_deg_median"] = float(np.degrees(np.median(angle)))
    return out


def compare_motions(t: np.ndarray, reference_t: np.ndarray) -> dict[str, float]:
    """How far motions t (N, 3) are from reference motions (M, 3): KS of |t| and of t_z, and the
    fraction of |t| inside the reference's 1st..99th percentile."""
    norm, ref = np.linalg.norm(t, axis=1), np.linalg.norm(reference_t, axis=1)
    lo, hi = np.percentile(ref, [1, 99])
    return {
        "ks_t_norm": ks_statistic(norm, ref),
        "ks_t_forward": ks_statistic(np.asarray(t)[:, 2], np.asarray(reference_t)[:, 2]),
        "in_range_fraction": float(((norm >= lo) & (norm <= hi)).mean()),
    }


def pose_plausibility(
    critic: Critic,
    generated: torch.Tensor | np.ndarray,
    real_t: np.ndarray,
    real_q: np.ndarray | None = None,
    real_pairs: torch.Tensor | np.ndarray | None = None,
    batch: int = 64,
) -> dict[str, dict[str, float]]:
    """What `critic`'s pose head reads from generated pairs (N, 2, 96, 128), beside the real labels
    t (M, 3) (and q (M, 4)) of the training pairs, and, with `real_pairs` (K, 2, 96, 128), beside
    what it reads from real pairs.

    -> {"generated": summary, "labels": summary, "generated_vs_labels": comparison,
        and with real_pairs "predicted_real": summary, "generated_vs_predicted_real": comparison}
    """
    t, q = predict_motion(critic, generated, batch)
    out: dict[str, Mapping[str, float]] = {
        "generated": motion_summary(t, q),
        "labels": motion_summary(real_t, real_q),
        "generated_vs_labels": compare_motions(t, real_t),
    }
    if real_pairs is not None:
        rt, rq = predict_motion(critic, real_pairs, batch)
        out["predicted_real"] = motion_summary(rt, rq)
        out["generated_vs_predicted_real"] = compare_motions(t, rt)
    return {k: dict(v) for k, v in out.items()}


def sample_quality(
    generator: Generator,
    trunk: torch.nn.Module,
    pose_model: Critic,
    dataset: PairDataset,
    n: int,
    seed: int,
    n_subsets: int = 10,
    subset_size: int = 100,
) -> dict[str, dict]:
    """One GAN checkpoint's samples measured: {"kid": KIDResult as a dict, "plausibility": pose_plausibility}.

    `trunk` and `pose_model` come from `kid.load_yardstick` (an Only-VO model); `dataset` is the
    GAN's training set: `n` of its pairs (seeded) are the reference images (unlabelled ones
    included: the GAN's data), its labelled pairs' labels the reference motions. The same `n`
    generated pairs (noise seeded with `seed`) feed both measures.
    """
    result = generator_kid(generator, trunk, dataset, n, seed, n_subsets, subset_size)
    fake = generated_pairs(generator, n, seed)
    real = real_pairs(dataset, n, seed + 1)
    labelled = np.isfinite(dataset.t).all(1)  # unlabelled frames (real.unlabelled) have NaN labels
    plausibility = pose_plausibility(pose_model, fake, dataset.t[labelled], dataset.q[labelled], real)
    return {"kid": result.to_dict(), "plausibility": plausibility}


def quality_metrics(quality: Mapping[str, Mapping]) -> dict[str, float]:
    """`sample_quality`'s result as flat MLflow metrics: kid, kid_std, and gen_*/vs_* of the plausibility."""
    k, p = quality["kid"], quality["plausibility"]
    out = {"kid": float(k["kid"]), "kid_std": float(k["subset_std"])}
    for key in ("t_norm_median", "t_forward_mean", "forward_fraction", "rotation_deg_median"):
        out[f"gen_{key}"] = float(p["generated"][key])
    for key, value in p["generated_vs_labels"].items():
        out[f"vs_labels_{key}"] = float(value)
    return out
