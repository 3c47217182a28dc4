"""Stereo triangulation: 3-D points per frame from the rectified stereo pair (for L_p, paper eq. 7-9).

For each frame, at native resolution: the SIFT keypoints of the left and right images (detected once
per frame by the features stage, data/keypoints.py: whole frames, or only the windows data/windows.py
gives); each left keypoint that can project into the crop box is matched only against the right
keypoints of its rectified row band (|dy| <= `max_dy`, positive disparity) with the `TRIANGULATION`
policy of data/features.py: Lowe's ratio test inside the band, lone candidates dropped, a mutual-best
check (a band holds fewer distractors than the whole image, so the ratio test alone passes more wrong
matches whose true partner went undetected);
then linear triangulation with `cv2.triangulatePoints` and the projection matrices P0, P1 of
calib.txt, a depth range, and, given the crop box, only points that project inside it (those the
128x96 frames see). At most `max_points` are kept, a seeded random subset of the points sorted by
pixel position, so the choice depends on neither thread timing nor keypoint order.

Points are in camera-0 coordinates (the frame of P0 = K [I | 0]), metres. The mirrored table holds
the same points with x -> -x (geometry/mirror.py), as the flipped frames see them. A frame without
its right image (a partial folder: 00 of ../shared/kitti has right frames 0-99 of 300) has no points.
The depth range is applied to the triangulated points, not to the band: a true partner can lie
outside it, and the ratio test must see it there. The one exception is a windowed right table
(data/windows.py): right keypoints left of the box by more than f b / min_depth + 1 px were never
detected, so only its region's keypoints are candidates (and a whole-frame table's are all, as
before the windows). A left keypoint near the box's left edge so sees fewer candidates there: a
partner alone in the window is dropped as lone where the whole row held a second (real KITTI 00
frames 6, 10, 14, restricted to the region: 269, 300, 350 points before the max_points cap, against
280, 308, 360 with every right keypoint of the row).
"""

from __future__ import annotations

import dataclasses
import os
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import cv2
import numpy as np

from wganvo.config import TriangulateConfig, validate
from wganvo.data.features import TRIANGULATION, DetectOptions, Features, detect, match_band
from wganvo.data.frames import open_frames
from wganvo.data.images import map_ordered
from wganvo.data.keypoints import features_path, open_features
from wganvo.data.kitti import read_sequence, stereo_scale
from wganvo.data.points import PointTable, open_points, write_point_pair
from wganvo.data.windows import in_region, stereo_regions, stereo_windows
from wganvo.errors import DataError
from wganvo.fsutil import check_outputs
from wganvo.geometry.mirror import mirror_points
from wganvo.progress import ProgressFn
from wganvo.runtime import resolve_workers


@dataclass(frozen=True)
class StereoPoints:
    """Triangulated points and the stereo matches they came from, sorted by left pixel (v, u)."""

    points: np.ndarray  # (N, 3) float64, camera-0 coordinates, metres
    left: np.ndarray  # (N, 2) float32 pixel (u, v) in the left image
    right: np.ndarray  # (N, 2) float32 pixel (u, v) in the right image
    descriptors: np.ndarray  # (N, 128) float32 SIFT descriptors of the left keypoints


def stereo_points(
    left: np.ndarray,
    right: np.ndarray,
    P0: np.ndarray,
    P1: np.ndarray,
    *,
    features: int = 2000,
    precise_upscale: bool = True,
    **opts,
) -> StereoPoints:
    """Triangulate a rectified grey stereo pair (H, W) uint8 with its 3x4 projections P0 (left), P1:
    SIFT on both images (`detect`), then `features_points` with the other options."""
    if left.shape != right.shape or left.ndim != 2:
        raise DataError(f"stereo images must be two grey images of one size, got {left.shape} and {right.shape}")
    det = DetectOptions(features=features, precise_upscale=precise_upscale)
    return features_points(detect(left, det), detect(right, det), left.shape, P0, P1, **opts)


def features_points(
    left: Features,
    right: Features,
    shape: tuple[int, int],
    P0: np.ndarray,
    P1: np.ndarray,
    *,
    ratio: float = 0.8,
    max_dy: float = 1.0,
    min_depth: float = 1.0,
    max_depth: float = 80.0,
    box: tuple[int, int, int, int] | None = None,
    max_points: int | None = None,
    seed: int | Sequence[int] = 0,
    windowed: bool = False,
) -> StereoPoints:
    """Triangulate the keypoints of a rectified stereo pair of images of `shape` (H, W) with its 3x4
    projections P0 (left), P1.

    box (x0, y0, w, h): keep only points that project inside it (with P0); None keeps every point.
    max_points: keep a seeded random subset of at most this many (None keeps all).
    windowed: the right keypoints come from triangulation's window (data/windows.py): only those of
    its region are candidates (False: every right keypoint of the row band, as on a whole image).
    """
    P0 = np.asarray(P0, dtype=np.float64)
    P1 = np.asarray(P1, dtype=np.float64)
    fb = stereo_scale(P0, P1)  # refuses a pair that is not rectified
    H, W = shape
    x0, y0, bw, bh = box if box is not None else (0, 0, W, H)
    uv_l, desc_l, uv_r = left.points, left.descriptors, right.points
    # The left keypoints whose point can project into the box (data/windows.py: within max_dy / 2 of
    # it); from a window, the right ones of its region only (a window's edge cuts what lies beyond).
    region_l, region_r = stereo_regions((x0, y0, bw, bh), fb, min_depth, max_dy)
    cand = np.flatnonzero(in_region(uv_l, region_l))
    cand_r = np.flatnonzero(in_region(uv_r, region_r)) if windowed else np.arange(len(uv_r))
    policy = dataclasses.replace(TRIANGULATION, ratio=ratio)
    pairs = match_band(left.subset(cand), right.subset(cand_r), policy, max_dy)
    il, ir = cand[pairs[:, 0]], cand_r[pairs[:, 1]]
    pl, pr = uv_l[il], uv_r[ir]
    if len(il):
        X = cv2.triangulatePoints(P0, P1, pl.T.astype(np.float64), pr.T.astype(np.float64))
        with np.errstate(divide="ignore", invalid="ignore"):
            X = (X[:3] / X[3]).T
    else:
        X = np.zeros((0, 3))
    z = X[:, 2]
    ok = np.isfinite(X).all(axis=1) & (z >= min_depth) & (z <= max_depth)
    with np.errstate(divide="ignore", invalid="ignore"):
        uvw = X @ P0[:, :3].T + P0[:, 3]
        uv = uvw[:, :2] / uvw[:, 2:3]
    # Inside the box: pixel centres at integers, pixel k covers [k - 0.5, k + 0.5).
    ok &= (uv[:, 0] >= x0 - 0.5) & (uv[:, 0] < x0 + bw - 0.5) & (uv[:, 1] >= y0 - 0.5) & (uv[:, 1] < y0 + bh - 0.5)
    il, pl, pr, X = il[ok], pl[ok], pr[ok], X[ok]

    # A canonical order (SIFT repeats a keypoint once per dominant orientation: drop such twins).
    order = np.lexsort((pr[:, 0], pl[:, 0], pl[:, 1]))
    il, pl, pr, X = il[order], pl[order], pr[order], X[order]
    if len(il):
        twin = np.zeros(len(il), dtype=bool)
        twin[1:] = (pl[1:] == pl[:-1]).all(axis=1) & (pr[1:] == pr[:-1]).all(axis=1)
        il, pl, pr, X = il[~twin], pl[~twin], pr[~twin], X[~twin]
    if max_points is not None and len(il) > max_points:
        pick = np.sort(np.random.default_rng(seed).choice(len(il), size=max_points, replace=False))
        il, pl, pr, X = il[pick], pl[pick], pr[pick], X[pick]
    return StereoPoints(points=X, left=pl, right=pr, descriptors=desc_l[il])


def _fmt(window: tuple[tuple[int, int], tuple[int, int]]) -> str:
    (a, b), (c, d) = window
    return f"x {a}..{b}, y {c}..{d}"


def triangulate_stereo(left: np.ndarray, right: np.ndarray, P0: np.ndarray, P1: np.ndarray, **opts) -> np.ndarray:
    """(N, 3) float64 points in camera-0 coordinates (metres) of a rectified stereo pair.

    Options as `stereo_points` and `features_points`: features, precise_upscale, ratio, max_dy, min_depth,
    max_depth, box, max_points, seed.
    """
    return stereo_points(left, right, P0, P1, **opts).points


def triangulate_sequence(
    raw: str | os.PathLike[str],
    sequence: str,
    frames_path: str | os.PathLike[str],
    features_dir: str | os.PathLike[str],
    out: str | os.PathLike[str],
    out_mirrored: str | os.PathLike[str],
    cfg: TriangulateConfig,
    progress: ProgressFn | None = None,
) -> tuple[PointTable, PointTable]:
    """Triangulate every frame of a raw sequence from its features tables (`features_dir`, the
    features stage's data/features/XX); write the points table and its mirror atomically.

    The crop box comes from the sequence's frames table (`frames_path`), so the points are those its
    128x96 frames see. Frame k is subsampled with the seed (cfg.seed, k). Reads calib.txt of `raw`.
    """
    validate(cfg, "triangulate")
    check_outputs([out, out_mirrored])
    seq = read_sequence(raw, sequence, cameras=("image_0", "image_1"))
    table = open_frames(frames_path)
    if table.sequence != sequence or table.mirrored:
        raise DataError(f"{frames_path}: holds sequence {table.name}, expected {sequence}")
    if len(table) != len(seq):
        raise DataError(f"{frames_path}: {len(table)} frames but {len(seq)} in {seq.path} (preprocess again)")
    native = table.native_size
    stereo = seq.stereo_frames  # frames 0..stereo-1 have a right image; the others get no points
    lefts = open_features(features_path(features_dir, "image_0"), sequence, "image_0")
    rights = open_features(features_path(features_dir, "image_1"), sequence, "image_1")
    for feats, want in ((lefts, len(seq)), (rights, stereo)):
        if len(feats) != want:
            raise DataError(f"{feats.path}: {len(feats)} frames but {want} in {seq.path} (run features again)")
        if len(feats) and feats.image_size != native:
            raise DataError(
                f"{feats.path}: images of {feats.image_size[0]}x{feats.image_size[1]}, but the sequence's frames "
                f"are {native[0]}x{native[1]} ({frames_path})"
            )
    fb = 0.0
    if stereo:
        calib = seq.calib()
        P0, P1 = calib["P0"], calib["P1"]
        fb = calib.stereo_scale("P0", "P1")  # once, naming calib.txt and P1's line, before any work
    # A windowed table must hold the windows these inputs need (whole-frame tables hold everything).
    need = stereo_windows(table.crop_box, native, fb, cfg.min_depth, cfg.max_dy)
    for feats, window in zip((lefts, rights), need, strict=True):
        if len(feats) and feats.window is not None and feats.window != window:
            raise DataError(
                f"{feats.path}: detected in the window {_fmt(feats.window)}, but triangulation needs {_fmt(window)} "
                f"(crop box of {frames_path}, calib.txt, min_depth, max_dy): run features again"
            )
    windowed = rights.window is not None
    opts: dict[str, Any] = dict(
        ratio=cfg.ratio,
        max_dy=cfg.max_dy,
        min_depth=cfg.min_depth,
        max_depth=cfg.max_depth,
        box=table.crop_box,
        max_points=cfg.max_points,
    )
    shape = (native[1], native[0])
    results: list[np.ndarray] = [np.zeros((0, 3), np.float32)] * len(seq)

    def one(k: int) -> None:
        seed = (cfg.seed, int(table.frames[k]))
        pts = features_points(
            lefts.features(k), rights.features(k), shape, P0, P1, seed=seed, windowed=windowed, **opts
        ).points
        results[k] = pts.astype(np.float32)

    # Matching is numpy (it releases the GIL in its large operations): a small pool still helps.
    workers = max(1, min(resolve_workers(cfg.workers), stereo))
    map_ordered(one, stereo, workers, progress)
    if progress is not None and len(seq) > stereo:
        progress(len(seq) - stereo)
    det = lefts.detect_options
    extra = {
        "features": det.features,
        "precise_upscale": det.precise_upscale,
        "ratio": cfg.ratio,
        "max_dy": cfg.max_dy,
        "min_depth": cfg.min_depth,
        "max_depth": cfg.max_depth,
        "max_points": cfg.max_points,
        "seed": cfg.seed,
        "crop_box": list(table.crop_box),
        "native_size": list(native),
    }
    mirrored = [mirror_points(p) for p in results]
    write_point_pair(
        out, out_mirrored, sequence=sequence, points=results, points_mirrored=mirrored, frames=table.frames, extra=extra
    )
    return open_points(out), open_points(out_mirrored)
