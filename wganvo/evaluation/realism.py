"""How much a set of frames looks like KITTI to visual odometry: image and feature statistics, side by side.

A `FrameSet` is a run of consecutive grey frames with ground truth (the left camera, and the right
partners of its first frames). `measure` computes, at native resolution:

- the intensity histogram (256 bins) and its mean and standard deviation;
- the distribution of the gradient magnitude (Sobel, grey levels per pixel);
- the noise level: Donoho's estimator, median |HH| / 0.6745 of the finest diagonal Haar band of
  non-overlapping 2x2 blocks (HH has the noise's standard deviation for white noise; texture only
  inflates a minority of the coefficients, which the median ignores);
- SIFT keypoints per frame, every keypoint OpenCV finds (no cap: how much texture there is);
- with the classical baselines' features (SIFT capped at `n_features`, data/features.py): the
  ratio-test match rate between consecutive left frames (matches / keypoints), the inlier ratio of
  the essential matrix (recoverPose inliers / matches, baselines/mono.py), the stereo matches per
  frame and the depths they triangulate to (baselines/stereo.py);
- the classical mono and stereo baselines run on the frames (the same code as the baselines stage),
  scored with the project's KITTI metric (evaluation/kitti_metric.py): t_rel where the frames span
  100 m; the same metric over 20..80 m segments, which the real slice's 84 m of stereo frames still
  give; and the relative pose error per frame (its translation part relative to the true step, %).
  The per-frame RPE is shown but not judged: on KITTI it measures mostly the GPS/IMU ground truth's
  own frame-to-frame noise (on the slice's first 100 frames published ORB-SLAM2 stereo and a LiDAR
  odometry of 0.5 % t_rel score 3.5 % and 0.06 deg per frame, as the classical stereo baseline
  does), while the synthetic ground truth is exact; drift over segments is what the images decide.

`realism_table` puts two measurements side by side as rows with a target each (image statistics
within 25 % of the reference, distances between distributions at most a quarter of the reference's
spread, baseline errors over segments within a factor of 2), `format_table` prints them and `draw_realism_figure`
draws both sets' histograms and sample frames side by side.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path

import cv2
import numpy as np

from wganvo.data import kitti
from wganvo.data.features import DetectOptions, detect, match_ratio
from wganvo.data.images import read_grey
from wganvo.errors import DataError
from wganvo.evaluation.baselines.mono import MonoOptions, estimate_pair, run_mono_vo
from wganvo.evaluation.baselines.stereo import StereoOptions, run_stereo_vo, triangulate_frame
from wganvo.evaluation.kitti_metric import score_trajectory, segment_errors, trajectory_distances
from wganvo.fsutil import atomic_path
from wganvo.geometry.se3 import accumulate

GRAD_BINS = np.linspace(0.0, 128.0, 257)  # grey levels per pixel; larger gradients go to the last bin
DEPTH_BINS = np.linspace(np.log(1.0), np.log(80.0), 65)  # log metres, the stereo baseline's depth range
RELATIVE_TOLERANCE = 0.25  # image statistics: within 25 % of the reference
ERROR_FACTOR = 2.0  # baseline errors: within a factor of 2 of the reference's


@dataclass(frozen=True)
class FrameSet:
    """Consecutive frames of one camera rig with their ground truth."""

    name: str
    left: Sequence[np.ndarray]  # (H, W) uint8 grey, consecutive
    right: Sequence[np.ndarray]  # the right partners of left[: len(right)]
    poses: np.ndarray  # (len(left), 4, 4) T_w_c0
    P0: np.ndarray  # (3, 4) rectified projections (calib.txt)
    P1: np.ndarray


def kitti_frames(root: str | Path, sequence: str, frames: int | None = None, name: str = "") -> FrameSet:
    """The left frames of a KITTI-layout sequence (the first `frames`, default all present), the right
    frames present for a prefix of them, and their ground truth (listed by `kitti.read_sequence`)."""
    seq = kitti.read_sequence(
        root, sequence, cameras=("image_0", "image_1"), require_poses=True, max_frames=frames or 0
    )
    if len(seq) < 2:
        raise DataError(f"{seq.path / 'image_0'}: need at least 2 frames, found {len(seq)}")
    poses = seq.poses()
    assert poses is not None  # read with require_poses
    calib = seq.calib()
    return FrameSet(
        name=name or f"KITTI {sequence}",
        left=[read_grey(p) for p in seq.images["image_0"]],
        right=[read_grey(p) for p in seq.images["image_1"]],
        poses=poses,
        P0=calib["P0"],
        P1=calib["P1"],
    )


def synthetic_frames(cfg, sequence: str, frames: int, stereo_frames: int, name: str = "") -> FrameSet:
    """`frames` left frames of a synthetic sequence rendered in memory (data.synthetic config `cfg`),
    the first `stereo_frames` with their right frame: the synthetic counterpart of a real slice."""
    from wganvo.config import replace
    from wganvo.data.synthetic import make_sequence, render_frame, rig

    cfg = replace(cfg, frames=frames)
    seq = make_sequence(sequence, cfg)
    left, right = [], []
    for i in range(frames):
        images = render_frame(seq, i, ["image_0", "image_1"] if i < stereo_frames else ["image_0"], cfg)
        left.append(images["image_0"])
        if i < stereo_frames:
            right.append(images["image_1"])
    P = rig.calibration()
    return FrameSet(name or f"synthetic {sequence}", left, right, seq.trajectory.poses, P["P0"], P["P1"])


# --------------------------------------------------------------------------------------------
# Image statistics


def noise_sigma(image: np.ndarray) -> float:
    """Noise standard deviation (grey levels) of one grey uint8 image: median |HH| / 0.6745 of 2x2
    Haar blocks. |HH| of integer grey levels takes the values k / 2, so the median is interpolated
    within its quantisation bin [k / 2 - 1/4, k / 2 + 1/4) (a plain median would move in steps of
    0.74 grey levels of sigma)."""
    h, w = (image.shape[0] // 2) * 2, (image.shape[1] // 2) * 2
    x = image[:h, :w].astype(np.int32)
    twice = np.abs(x[0::2, 0::2] - x[0::2, 1::2] - x[1::2, 0::2] + x[1::2, 1::2])  # 2 |HH|, integers
    counts = np.bincount(twice.ravel())
    cdf = np.cumsum(counts) / twice.size
    k = int(np.searchsorted(cdf, 0.5))
    below = cdf[k - 1] if k else 0.0
    frac = (0.5 - below) / max(cdf[k] - below, 1e-12)
    median = (k - 0.5 + frac) / 2 if k else frac / 4  # bin of value 0 is [0, 1/4)
    return float(median / 0.6745)


def gradient_magnitude(image: np.ndarray) -> np.ndarray:
    """(H, W) float32 Sobel gradient magnitude in grey levels per pixel (the 3x3 kernels sum to 8)."""
    gx = cv2.Sobel(image, cv2.CV_32F, 1, 0, ksize=3, scale=1 / 8)
    gy = cv2.Sobel(image, cv2.CV_32F, 0, 1, ksize=3, scale=1 / 8)
    return cv2.magnitude(gx, gy)


def _wasserstein(p: np.ndarray, q: np.ndarray, edges: np.ndarray) -> float:
    """Earth mover's distance between two histograms on the same bins, in the bins' unit."""
    cdf = np.cumsum(p / p.sum()) - np.cumsum(q / q.sum())
    return float(np.sum(np.abs(cdf[:-1]) * np.diff(edges)[:-1]))


def _hist_std(p: np.ndarray, edges: np.ndarray) -> float:
    centre = 0.5 * (edges[1:] + edges[:-1])
    p = p / p.sum()
    mean = float(p @ centre)
    return float(np.sqrt(p @ (centre - mean) ** 2))


@dataclass(frozen=True)
class Measurement:
    """Everything `measure` finds on one FrameSet (per-frame arrays and pooled distributions)."""

    name: str
    intensity_hist: np.ndarray  # (256,) pixel counts
    gradient_hist: np.ndarray  # (len(GRAD_BINS) - 1,) counts
    depth_hist: np.ndarray  # (len(DEPTH_BINS) - 1,) stereo points by log depth
    mean: float  # grey level
    std: float
    noise: np.ndarray  # (N,) sigma per frame
    keypoints: np.ndarray  # (n,) uncapped SIFT keypoints of the sampled frames
    match_rate: np.ndarray  # (N - 1,) ratio-test matches / keypoints
    inlier_ratio: np.ndarray  # (k,) essential-matrix inliers / matches, pairs with an estimate
    stereo_matches: np.ndarray  # (S,) triangulated stereo points per frame
    depths: np.ndarray  # (P,) depths of every stereo point, m
    mono: dict[str, float]  # after Sim(3): t_rel, r_rel (nan under 100 m), t_rel_short, r_rel_short, rpe_t_rel, rpe_r
    stereo: dict[str, float]  # the same, unaligned
    path_length: float  # m, left frames
    stereo_path_length: float  # m, frames with a right partner


SHORT_LENGTHS = (20.0, 40.0, 60.0, 80.0)  # m: KITTI-metric segments that fit the real stereo slice (84 m)


def _vo_scores(gt: np.ndarray, motions: np.ndarray, align: str) -> dict[str, float]:
    """KITTI metric (100..800 m), the same over 20..80 m segments, and the per-frame RPE."""
    est = accumulate(motions)
    score = score_trajectory(gt, est, align=align)
    short = segment_errors(score.gt_anchored, score.est_aligned, lengths=SHORT_LENGTHS)
    steps = np.linalg.norm(np.diff(gt[:, :3, 3], axis=0), axis=1)
    return {
        "t_rel": score.t_rel if score.segments else float("nan"),  # already in %
        "r_rel": score.r_rel if score.segments else float("nan"),
        "t_rel_short": short.t_rel(),
        "r_rel_short": short.r_rel(),
        "rpe_t_rel": 100.0 * score.rpe_t / max(float(steps.mean()), 1e-9),
        "rpe_r": score.rpe_r,
    }


def measure(
    frames: FrameSet,
    n_features: int = 2000,
    keypoint_every: int = 5,
    progress: Callable[[str], None] | None = None,
) -> Measurement:
    """Measure one FrameSet (see the module docstring). `keypoint_every`: the uncapped SIFT count
    is taken on every k-th frame (a full detection per frame costs as much as the baselines')."""
    say = progress or (lambda _msg: None)
    n = len(frames.left)
    hist = np.zeros(256)
    ghist = np.zeros(len(GRAD_BINS) - 1)
    noise = np.zeros(n)
    for i, img in enumerate(frames.left):
        hist += np.bincount(img.ravel(), minlength=256)
        g = np.minimum(gradient_magnitude(img), GRAD_BINS[-1] - 1e-3)
        ghist += np.histogram(g, GRAD_BINS)[0]
        noise[i] = noise_sigma(img)
    levels = np.arange(256)
    mean = float(hist @ levels / hist.sum())
    std = float(np.sqrt(hist @ (levels - mean) ** 2 / hist.sum()))
    say(f"{frames.name}: image statistics of {n} frames")

    sift = cv2.SIFT_create()  # type: ignore[attr-defined]  # missing from OpenCV's stubs
    keypoints = np.array([len(sift.detect(img, None)) for img in frames.left[::keypoint_every]], float)
    opts = DetectOptions(features=n_features)  # as the features stage detects them
    left = [detect(img, opts) for img in frames.left]
    right = [detect(img, opts) for img in frames.right]
    say(f"{frames.name}: SIFT on {len(left)} left and {len(right)} right frames")

    mono_opts, stereo_opts = MonoOptions(), StereoOptions()
    matches = [match_ratio(left[i], left[i + 1], mono_opts.policy) for i in range(n - 1)]
    match_rate = np.array([len(m) / max(min(len(left[i]), len(left[i + 1])), 1) for i, m in enumerate(matches)])
    K = frames.P0[:, :3].copy()
    ratios = []
    for i, m in enumerate(matches):
        status, _, inliers, _ = estimate_pair(left[i], left[i + 1], K, mono_opts, m)
        if status == "ok":
            ratios.append(len(inliers) / len(m))
    points = [triangulate_frame(a, b, frames.P0, frames.P1, stereo_opts) for a, b in zip(left, right, strict=False)]
    depths = np.concatenate([p.points[:, 2] for p in points]) if points else np.zeros(0)
    dhist = np.histogram(np.log(np.clip(depths, 1.0, 80.0)), DEPTH_BINS)[0].astype(float)

    mono = run_mono_vo(left, K, mono_opts, matches=matches)
    mono_scores = _vo_scores(frames.poses, mono.motions, "sim3")
    s = len(right)
    if s >= 2:
        stereo = run_stereo_vo(left[:s], right, frames.P0, frames.P1, stereo_opts, matches=matches[: s - 1])
        stereo_scores = _vo_scores(frames.poses[:s], stereo.motions, "none")
    else:
        stereo_scores = dict.fromkeys(("t_rel", "r_rel", "t_rel_short", "r_rel_short", "rpe_t_rel", "rpe_r"), np.nan)
    say(f"{frames.name}: classical mono ({n} frames) and stereo ({s} frames) baselines")
    dist = trajectory_distances(frames.poses)
    return Measurement(
        name=frames.name,
        intensity_hist=hist,
        gradient_hist=ghist,
        depth_hist=dhist,
        mean=mean,
        std=std,
        noise=noise,
        keypoints=keypoints,
        match_rate=match_rate,
        inlier_ratio=np.array(ratios),
        stereo_matches=np.array([len(p.index) for p in points], float),
        depths=depths,
        mono=mono_scores,
        stereo=stereo_scores,
        path_length=float(dist[-1]),
        stereo_path_length=float(dist[max(s - 1, 0)]),
    )


# --------------------------------------------------------------------------------------------
# The table


@dataclass(frozen=True)
class RealismRow:
    """One statistic of two measurements: `value` of the one judged against `reference`."""

    name: str
    unit: str
    reference: float
    value: float
    target: str  # what passes, in words
    ok: bool | None  # None: no target (informational)


def _relative(name: str, unit: str, ref: float, val: float) -> RealismRow:
    ok = bool(abs(val - ref) <= RELATIVE_TOLERANCE * abs(ref)) if np.isfinite(ref) and np.isfinite(val) else None
    return RealismRow(name, unit, ref, val, f"within {RELATIVE_TOLERANCE:.0%}", ok)


def _factor(name: str, unit: str, ref: float, val: float) -> RealismRow:
    fine = np.isfinite(ref) and np.isfinite(val) and ref > 0
    ok = bool(ref / ERROR_FACTOR <= val <= ref * ERROR_FACTOR) if fine else None
    return RealismRow(name, unit, ref, val, f"x1/{ERROR_FACTOR:g}..x{ERROR_FACTOR:g}", ok)


def _info(name: str, unit: str, ref: float, val: float) -> RealismRow:
    return RealismRow(name, unit, ref, val, "shown only", None)


def _distance(name: str, unit: str, spread: float, dist: float) -> RealismRow:
    """A distance between the two distributions; the reference column holds the reference's spread."""
    ok = bool(dist <= RELATIVE_TOLERANCE * spread)
    return RealismRow(name, unit, spread, dist, f"<= {RELATIVE_TOLERANCE:g} x reference spread", ok)


def realism_table(reference: Measurement, candidate: Measurement) -> list[RealismRow]:
    """The candidate (the synthetic world) against the reference (real KITTI), statistic by statistic."""
    r, c = reference, candidate
    med = lambda x: float(np.median(x)) if len(x) else float("nan")  # noqa: E731
    mean = lambda x: float(np.mean(x)) if len(x) else float("nan")  # noqa: E731
    grad_ref = float(r.gradient_hist @ (0.5 * (GRAD_BINS[1:] + GRAD_BINS[:-1])) / r.gradient_hist.sum())
    grad_val = float(c.gradient_hist @ (0.5 * (GRAD_BINS[1:] + GRAD_BINS[:-1])) / c.gradient_hist.sum())
    w_int = _wasserstein(r.intensity_hist, c.intensity_hist, np.arange(257.0))
    w_grad = _wasserstein(r.gradient_hist, c.gradient_hist, GRAD_BINS)
    w_depth = _wasserstein(r.depth_hist, c.depth_hist, DEPTH_BINS)
    g_ref, g_val = _hist_median(r.gradient_hist), _hist_median(c.gradient_hist)
    rows = [
        _relative("intensity mean", "grey", r.mean, c.mean),
        _relative("intensity std", "grey", r.std, c.std),
        _distance("intensity histogram W1", "grey", r.std, w_int),
        _relative("gradient magnitude mean", "grey/px", grad_ref, grad_val),
        _relative("gradient magnitude median", "grey/px", g_ref, g_val),
        _distance("gradient distribution W1", "grey/px", _hist_std(r.gradient_hist, GRAD_BINS), w_grad),
        _relative("noise sigma (median)", "grey", med(r.noise), med(c.noise)),
        _relative("SIFT keypoints / frame", "", mean(r.keypoints), mean(c.keypoints)),
        _relative("ratio-test match rate", "", mean(r.match_rate), mean(c.match_rate)),
        _relative("essential-matrix inlier ratio", "", mean(r.inlier_ratio), mean(c.inlier_ratio)),
        _relative("stereo matches / frame", "", mean(r.stereo_matches), mean(c.stereo_matches)),
        _relative("stereo depth median", "m", med(r.depths), med(c.depths)),
        _distance("stereo log-depth W1", "log m", _hist_std(r.depth_hist, DEPTH_BINS), w_depth),
        _factor("mono t_rel (Sim3)", "%", r.mono["t_rel"], c.mono["t_rel"]),
        _factor("mono t_rel 20-80 m (Sim3)", "%", r.mono["t_rel_short"], c.mono["t_rel_short"]),
        _factor("mono r_rel 20-80 m (Sim3)", "deg/100m", r.mono["r_rel_short"], c.mono["r_rel_short"]),
        _factor("stereo t_rel", "%", r.stereo["t_rel"], c.stereo["t_rel"]),
        _factor("stereo t_rel 20-80 m", "%", r.stereo["t_rel_short"], c.stereo["t_rel_short"]),
        _factor("stereo r_rel 20-80 m", "deg/100m", r.stereo["r_rel_short"], c.stereo["r_rel_short"]),
        # Per-frame RPE on KITTI is mostly its ground truth's own frame-to-frame noise (published
        # stereo SLAM and LiDAR odometry score the same on these frames), while the synthetic
        # ground truth is exact: shown, not judged.
        _info("mono RPE t / step", "%", r.mono["rpe_t_rel"], c.mono["rpe_t_rel"]),
        _info("mono RPE r", "deg/frame", r.mono["rpe_r"], c.mono["rpe_r"]),
        _info("stereo RPE t / step", "%", r.stereo["rpe_t_rel"], c.stereo["rpe_t_rel"]),
        _info("stereo RPE r", "deg/frame", r.stereo["rpe_r"], c.stereo["rpe_r"]),
    ]
    return rows


def _hist_median(p: np.ndarray) -> float:
    cdf = np.cumsum(p) / p.sum()
    k = int(np.searchsorted(cdf, 0.5))
    lo, hi = GRAD_BINS[k], GRAD_BINS[k + 1]
    below = cdf[k - 1] if k else 0.0
    return float(lo + (0.5 - below) / max(cdf[k] - below, 1e-12) * (hi - lo))


def table_records(rows: Sequence[RealismRow]) -> list[dict[str, object]]:
    """The table as plain data (for a report or JSON): one dict per row."""
    keys = ("name", "unit", "reference", "value", "target", "ok")
    return [{k: getattr(r, k) for k in keys} for r in rows]


def format_table(rows: Sequence[RealismRow], reference: str = "real", candidate: str = "synthetic") -> str:
    """A fixed-width text table of the rows (distance rows: the reference column is its spread)."""
    head = f"{'statistic':32s} {'unit':>9s} {reference:>10s} {candidate:>10s}  {'target':28s} ok"
    lines = [head, "-" * len(head)]
    for r in rows:
        mark = {True: "yes", False: "NO", None: "-"}[r.ok]
        lines.append(f"{r.name:32s} {r.unit:>9s} {_num(r.reference):>10s} {_num(r.value):>10s}  {r.target:28s} {mark}")
    return "\n".join(lines)


def _num(x: float) -> str:
    if not np.isfinite(x):
        return "n/a"
    return f"{x:.3g}" if abs(x) < 1000 else f"{x:.0f}"


# --------------------------------------------------------------------------------------------
# The figure


def draw_realism_figure(
    path: str | Path,
    sets: Sequence[FrameSet],
    measurements: Sequence[Measurement],
    samples: int = 3,
) -> Path:
    """A PNG: the intensity histograms, gradient and stereo-depth distributions of every set on
    top, then `samples` frames of each set side by side (same frame positions in each set)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig = plt.figure(figsize=(8 * len(sets), 3.4 + 2.7 * samples))
    grid = fig.add_gridspec(1 + samples, len(sets) * 3, height_ratios=[1.3] + [1.0] * samples)
    panels = [
        ("intensity histogram", np.arange(257.0), lambda m: m.intensity_hist, "grey level", False),
        ("gradient magnitude", GRAD_BINS, lambda m: m.gradient_hist, "grey levels / px", True),
        ("stereo depth", np.exp(DEPTH_BINS), lambda m: m.depth_hist, "depth, m", False),
    ]
    width = len(sets) * 3 // len(panels)
    for k, (title, edges, get, xlabel, logy) in enumerate(panels):
        ax = fig.add_subplot(grid[0, k * width : (k + 1) * width])
        for m in measurements:
            h = get(m)
            ax.stairs(h / max(h.sum(), 1e-12), edges, label=m.name)
        ax.set_title(title)
        ax.set_xlabel(xlabel)
        if logy:
            ax.set_yscale("log")
            ax.set_xlim(0, 64)
        if title == "stereo depth":
            ax.set_xscale("log")
        ax.legend(fontsize=8)
    for col, fs in enumerate(sets):
        picks = np.linspace(0, len(fs.left) - 1, samples + 2)[1:-1].astype(int)
        for row, i in enumerate(picks):
            ax = fig.add_subplot(grid[1 + row, col * 3 : (col + 1) * 3])
            ax.imshow(fs.left[i], cmap="gray", vmin=0, vmax=255, interpolation="nearest")
            ax.set_title(f"{fs.name}, frame {i}", fontsize=9)
            ax.axis("off")
    fig.tight_layout()
    path = Path(path)
    with atomic_path(path) as tmp:
        fig.savefig(tmp, dpi=80, format="png")
    plt.close(fig)
    return path


__all__ = [
    "FrameSet",
    "Measurement",
    "RealismRow",
    "draw_realism_figure",
    "format_table",
    "gradient_magnitude",
    "kitti_frames",
    "measure",
    "noise_sigma",
    "synthetic_frames",
    "realism_table",
    "table_records",
]
