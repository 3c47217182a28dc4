"""The three baselines on one KITTI-layout sequence, at native resolution.

`run_baselines` takes the SIFT features of the sequence's left and right frames, read from the
features stage's tables (`read_features`; the baselines stage detects nothing) or detected here
(`detect_features`, for a sequence without tables: a cross evaluation, the benchmarks), reads
calib.txt, runs both classical VOs (the monocular and the stereo baseline share the left features
and the temporal matches), and applies the constant motion of the training set. Where the right camera holds
fewer frames than the left (a partial folder), the stereo baseline runs on the frames both have,
0..M-1, and its trajectory has M poses; `counts["frames"]` says how many frames each method covered.
Per-frame times are what a method spends on a frame: its feature detection (as timed when it ran,
stored in the features tables) plus its pair estimation (the paper's timing boxplot); constant
motion costs nothing and has no timings.
"""

from __future__ import annotations

import os
import time
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from wganvo.data.features import DetectOptions, Features, detect, match_ratio
from wganvo.data.images import read_grey
from wganvo.data.keypoints import features_path, open_features
from wganvo.data.kitti import MIN_STEREO_FRAMES, KittiSequence
from wganvo.errors import DataError
from wganvo.evaluation.baselines.constant_motion import constant_motion_trajectory
from wganvo.evaluation.baselines.mono import MonoOptions, VOResult, run_mono_vo
from wganvo.evaluation.baselines.stereo import StereoOptions, run_stereo_vo
from wganvo.geometry.se3 import accumulate
from wganvo.progress import ProgressFn

METHODS: tuple[str, ...] = ("constant_motion", "classical_mono", "classical_stereo")
# The alignment each method is reported with: monocular VO has no scale (paper, Sec. 4.5).
REPORTED_ALIGNMENT = {"constant_motion": "none", "classical_mono": "sim3", "classical_stereo": "none"}


@dataclass(frozen=True)
class BaselineResult:
    method: str
    poses: np.ndarray  # (N, 4, 4) T_w_c, the first the identity
    seconds: np.ndarray  # (N - 1,) per-frame processing time; empty for constant motion
    counts: dict[str, int]  # pairs, failures, ...


@dataclass(frozen=True)
class SequenceFeatures:
    """SIFT features of a sequence's left frames (N) and right frames (M), and each detection's seconds."""

    left: Sequence[Features]
    right: Sequence[Features]
    left_seconds: np.ndarray  # (N,)
    right_seconds: np.ndarray  # (M,)


def _detect_all(
    paths: Sequence, opts: DetectOptions, progress: ProgressFn | None = None
) -> tuple[list[Features], np.ndarray]:
    """SIFT features of every image and the seconds each detection took."""
    features, seconds = [], np.zeros(len(paths))
    size = None
    for k, path in enumerate(paths):
        image = read_grey(path)
        if size is None:
            size = image.shape
        elif image.shape != size:
            raise DataError(f"{path}: image is {image.shape[1]}x{image.shape[0]}, earlier frames {size[1]}x{size[0]}")
        t0 = time.perf_counter()
        features.append(detect(image, opts))
        seconds[k] = time.perf_counter() - t0
        if progress is not None:
            progress(1)
    return features, seconds


def detect_features(
    sequence: KittiSequence, opts: DetectOptions | None = None, progress: ProgressFn | None = None
) -> SequenceFeatures:
    """Detect SIFT on every left frame and on the right frames 0..M-1 (progress: one unit per image)."""
    opts = opts or DetectOptions()
    left, t_left = _detect_all(sequence.images["image_0"], opts, progress)
    right, t_right = _detect_all(sequence.images["image_1"][: sequence.stereo_frames], opts, progress)
    return SequenceFeatures(left, right, t_left, t_right)


def read_features(
    folder: str | os.PathLike[str], sequence: KittiSequence, progress: ProgressFn | None = None
) -> SequenceFeatures:
    """The features tables of `sequence` in `folder` (data/features/XX), checked against its frames."""
    parts = []
    for camera, n in (("image_0", len(sequence)), ("image_1", sequence.stereo_frames)):
        table = open_features(features_path(folder, camera), sequence.id, camera)
        if len(table) != n:
            raise DataError(f"{table.path}: {len(table)} frames but {n} in {sequence.path} (run features again)")
        if table.window is not None:  # triangulation's windows (data/keypoints.py): the VOs see whole frames
            (a, b), (c, d) = table.window
            raise DataError(
                f"{table.path}: detected in x {a}..{b}, y {c}..{d} only (triangulation's window); the baselines "
                f"need whole frames: list {sequence.id} in folds, or run `wganvo features` without --frames"
            )
        feats = []
        for k in range(n):
            feats.append(table.features(k))
            if progress is not None:
                progress(1)
        parts.append((feats, np.array(table.seconds)))
    (left, t_left), (right, t_right) = parts
    return SequenceFeatures(left, right, t_left, t_right)


def _timed(fn, *args, **kwargs):
    """Run a VO and measure the time of every pair through its progress callback."""
    stamps = [time.perf_counter()]
    result: VOResult = fn(*args, progress=lambda _n: stamps.append(time.perf_counter()), **kwargs)
    return result, np.diff(np.asarray(stamps))


def run_baselines(
    sequence: KittiSequence,
    training_motion: np.ndarray,
    features: SequenceFeatures | None = None,
    mono: MonoOptions | None = None,
    stereo: StereoOptions | None = None,
    progress: ProgressFn | None = None,
) -> dict[str, BaselineResult]:
    """Every baseline on `sequence` (needs image_0 and image_1); `training_motion` (4, 4) is the
    constant-motion baseline's mean relative motion; `features` those of `sequence` (None: detected
    here with the default `DetectOptions`). Progress: one unit per image detected, then per pair of
    each VO (2 N + 2 M - 2 in all, M the stereo frames)."""
    for cam in ("image_0", "image_1"):
        if cam not in sequence.images:
            raise DataError(f"{sequence.path}: the stereo baseline needs {cam} (read the sequence with it)")
    n, m = len(sequence), sequence.stereo_frames
    if m < MIN_STEREO_FRAMES:
        raise DataError(
            f"{sequence.path / 'image_1'}: {m} right frames; the classical stereo baseline needs at least "
            f"{MIN_STEREO_FRAMES} frames with both images (its score needs 3 positions)"
        )
    mono, stereo = mono or MonoOptions(), stereo or StereoOptions()
    calib = sequence.calib()
    P0, P1 = calib["P0"], calib["P1"]
    calib.stereo_scale("P0", "P1")
    K = P0[:, :3].copy()
    if features is None:
        features = detect_features(sequence, progress=progress)
    left, right, t_left, t_right = features.left, features.right, features.left_seconds, features.right_seconds
    if len(left) != n or len(right) != m:
        raise DataError(f"{sequence.path}: features of {len(left)} + {len(right)} frames for {n} + {m}")

    # Both VOs match frame i's left features to frame i+1's: match once (mono's ratio test).
    matches, t_match = [], np.zeros(max(n - 1, 0))
    for i in range(n - 1):
        t0 = time.perf_counter()
        matches.append(match_ratio(left[i], left[i + 1], mono.policy))
        t_match[i] = time.perf_counter() - t0
    mono_result, t_mono = _timed(run_mono_vo, left, K, mono, matches=matches)
    if progress is not None:
        progress(max(n - 1, 0))
    stereo_result, t_stereo = _timed(run_stereo_vo, left[:m], right, P0, P1, stereo, matches=matches[: m - 1])
    if progress is not None:
        progress(m - 1)

    # A frame's time: detecting its features (left; and right for stereo) and estimating its pair.
    return {
        "constant_motion": BaselineResult(
            "constant_motion",
            constant_motion_trajectory(training_motion, n),
            np.zeros(0),
            {"pairs": n - 1, "frames": n},
        ),
        "classical_mono": BaselineResult(
            "classical_mono",
            accumulate(mono_result.motions),
            t_left[1:] + t_match + t_mono,
            {**mono_result.counts(), "frames": n},
        ),
        "classical_stereo": BaselineResult(
            "classical_stereo",
            accumulate(stereo_result.motions),
            t_left[1:m] + t_right[:-1] + t_match[: m - 1] + t_stereo,
            {**stereo_result.counts(), "frames": m},
        ),
    }
