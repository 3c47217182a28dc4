"""Stereo triangulation: 3-D points per frame from the rectified stereo pair (for L_p, paper eq. 7-9).

For each frame, at native resolution: SIFT keypoints in the left and right images, nearest-neighbour
descriptor matching with Lowe's ratio test, then the rectified-stereo checks (same row within
`max_dy` px, positive disparity), linear triangulation with `cv2.triangulatePoints` and the projection
matrices P0, P1 of calib.txt, a depth range, and, given the crop box, only points that project
inside it (those the 128x96 frames see). At most `max_points` are kept, a seeded random subset of the
points sorted by pixel position, so the choice depends on neither thread timing nor keypoint order.

Points are in camera-0 coordinates (the frame of P0 = K [I | 0]), metres. The mirrored table holds
the same points with x -> -x (geometry/mirror.py), as the flipped frames see them.

Given a box, SIFT looks only where a kept point can come from: the box (plus a margin) in the left
image, and in the right image the box widened leftwards by the largest disparity the depth range
allows. That keeps the result and cuts the work by about half on KITTI.
"""

from __future__ import annotations

import os
from collections.abc import Sequence
from dataclasses import dataclass

import cv2
import numpy as np

from wganvo.config import TriangulateConfig
from wganvo.data.frames import open_frames
from wganvo.cores import resolve_workers
from wganvo.data.images import map_ordered, read_grey
from wganvo.data.kitti import read_sequence
from wganvo.data.points import PointTable, open_points, write_points
from wganvo.errors import ConfigError, DataError
from wganvo.geometry.mirror import mirror_points
from wganvo.progress import ProgressFn

SEARCH_MARGIN = 16  # px around a search region, so that SIFT's border does not eat keypoints near the box


@dataclass(frozen=True)
class StereoPoints:
    """Triangulated points and the stereo matches they came from, sorted by left pixel (v, u)."""

    points: np.ndarray  # (N, 3) float64, camera-0 coordinates, metres
    left: np.ndarray  # (N, 2) float32 pixel (u, v) in the left image
    right: np.ndarray  # (N, 2) float32 pixel (u, v) in the right image
    descriptors: np.ndarray  # (N, 128) float32 SIFT descriptors of the left keypoints


def _sift(image: np.ndarray, features: int, x_range: tuple[int, int]) -> tuple[np.ndarray, np.ndarray]:
    """SIFT keypoint positions (n, 2) float32 and descriptors (n, 128) float32 in columns x_range."""
    a, b = x_range
    sift = cv2.SIFT_create(nfeatures=features)
    keypoints, desc = sift.detectAndCompute(image[:, a:b], None)
    if desc is None or not keypoints:
        return np.zeros((0, 2), np.float32), np.zeros((0, 128), np.float32)
    uv = cv2.KeyPoint_convert(keypoints).astype(np.float32).reshape(-1, 2)
    uv[:, 0] += a
    return uv, desc.astype(np.float32, copy=False)


def ratio_matches(desc_a: np.ndarray, desc_b: np.ndarray, ratio: float) -> tuple[np.ndarray, np.ndarray]:
    """Nearest neighbours a -> b passing Lowe's ratio test: (ia, ib) index arrays.

    Exact squared L2 distances through one matrix product (|a|^2 + |b|^2 - 2 a.b), then the best and
    second-best per row by two reductions (cheaper than a partial sort).
    """
    if len(desc_a) == 0 or len(desc_b) < 2:
        return np.zeros(0, np.int64), np.zeros(0, np.int64)
    a = np.asarray(desc_a, dtype=np.float32)
    b = np.asarray(desc_b, dtype=np.float32)
    d2 = a @ b.T  # (na, nb), built in place below to avoid temporaries
    d2 *= -2.0
    d2 += np.einsum("ij,ij->i", a, a)[:, None]
    d2 += np.einsum("ij,ij->i", b, b)[None, :]
    rows = np.arange(len(a))
    best = d2.argmin(axis=1)
    d_best = d2[rows, best]
    d2[rows, best] = np.inf
    d_second = d2.min(axis=1)
    keep = np.maximum(d_best, 0.0) < (ratio * ratio) * np.maximum(d_second, 0.0)  # squared distances
    ia = np.flatnonzero(keep)
    return ia, best[ia]


def _disparity_scale(P0: np.ndarray, P1: np.ndarray) -> float:
    """f * b of a rectified pair (disparity = f b / z): P0 and P1 share K and differ in P[0, 3] only."""
    if not np.allclose(P0[:, :3], P1[:, :3], rtol=1e-6, atol=1e-6) or not np.allclose(P0[1:, 3], P1[1:, 3]):
        raise DataError("P0 and P1 are not a rectified stereo pair (they must differ in P[0, 3] only)")
    return float(P0[0, 3] - P1[0, 3])


def stereo_points(
    left: np.ndarray,
    right: np.ndarray,
    P0: np.ndarray,
    P1: np.ndarray,
    *,
    features: int = 2000,
    ratio: float = 0.8,
    max_dy: float = 1.0,
    min_depth: float = 1.0,
    max_depth: float = 80.0,
    box: tuple[int, int, int, int] | None = None,
    max_points: int | None = None,
    seed: int | Sequence[int] = 0,
) -> StereoPoints:
    """Triangulate a rectified grey stereo pair (H, W) uint8 with its 3x4 projections P0 (left), P1.

    box (x0, y0, w, h): keep only points that project inside it (with P0); None keeps every point.
    max_points: keep a seeded random subset of at most this many (None keeps all).
    """
    if left.shape != right.shape or left.ndim != 2:
        raise DataError(f"stereo images must be two grey images of one size, got {left.shape} and {right.shape}")
    P0 = np.asarray(P0, dtype=np.float64)
    P1 = np.asarray(P1, dtype=np.float64)
    fb = _disparity_scale(P0, P1)
    if fb <= 0:
        raise DataError(f"P1 is not to the right of P0 (f*b = {fb:g}; expected > 0)")
    H, W = left.shape
    x0, y0, bw, bh = box if box is not None else (0, 0, W, H)
    lo = max(0, x0 - SEARCH_MARGIN)
    hi = min(W, x0 + bw + SEARCH_MARGIN)
    d_max = fb / min_depth  # the largest disparity a kept point can have
    uv_l, desc_l = _sift(left, features, (lo, hi))
    uv_r, desc_r = _sift(right, features, (max(0, int(np.floor(lo - d_max))), hi))

    il, ir = ratio_matches(desc_l, desc_r, ratio)
    pl, pr = uv_l[il], uv_r[ir]
    disparity = pl[:, 0] - pr[:, 0]
    ok = (np.abs(pl[:, 1] - pr[:, 1]) <= max_dy) & (disparity > 0)
    il, pl, pr = il[ok], pl[ok], pr[ok]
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


def triangulate_stereo(left: np.ndarray, right: np.ndarray, P0: np.ndarray, P1: np.ndarray, **opts) -> np.ndarray:
    """(N, 3) float64 points in camera-0 coordinates (metres) of a rectified stereo pair.

    Options as `stereo_points`: features, ratio, max_dy, min_depth, max_depth, box, max_points, seed.
    """
    return stereo_points(left, right, P0, P1, **opts).points


def check_config(cfg: TriangulateConfig) -> None:
    """ConfigError naming the key of the first out-of-range `triangulate` value."""
    checks = [
        ("features", cfg.features >= 1, "at least 1"),
        ("ratio", 0 < cfg.ratio <= 1, "in (0, 1]"),
        ("max_dy", cfg.max_dy >= 0, ">= 0"),
        ("min_depth", cfg.min_depth > 0, "> 0 metres"),
        ("max_depth", cfg.max_depth > cfg.min_depth, f"> min_depth ({cfg.min_depth:g})"),
        ("max_points", cfg.max_points >= 1, "at least 1"),
        ("seed", cfg.seed >= 0, ">= 0"),
        ("workers", cfg.workers >= 0, ">= 0 (0 = one per core)"),
    ]
    for key, ok, wanted in checks:
        if not ok:
            raise ConfigError(f"triangulate.{key}: expected {wanted}, got {getattr(cfg, key)!r}")


def triangulate_sequence(
    raw: str | os.PathLike[str],
    sequence: str,
    frames_path: str | os.PathLike[str],
    out: str | os.PathLike[str],
    out_mirrored: str | os.PathLike[str],
    cfg: TriangulateConfig,
    progress: ProgressFn | None = None,
) -> tuple[PointTable, PointTable]:
    """Triangulate every frame of a raw sequence; write the points table and its mirror atomically.

    The crop box comes from the sequence's frames table (`frames_path`), so the points are those its
    128x96 frames see. Frame k is subsampled with the seed (cfg.seed, k).
    """
    check_config(cfg)
    seq = read_sequence(raw, sequence, cameras=("image_0", "image_1"))
    calib = seq.calib()
    P0, P1 = calib["P0"], calib["P1"]
    table = open_frames(frames_path)
    if table.sequence != sequence or table.mirrored:
        raise DataError(f"{frames_path}: holds sequence {table.name}, expected {sequence}")
    if len(table) != len(seq):
        raise DataError(f"{frames_path}: {len(table)} frames but {len(seq)} in {seq.path} (preprocess again)")
    lefts, rights = seq.images["image_0"], seq.images["image_1"]
    native = table.native_size
    opts = dict(
        features=cfg.features,
        ratio=cfg.ratio,
        max_dy=cfg.max_dy,
        min_depth=cfg.min_depth,
        max_depth=cfg.max_depth,
        box=table.crop_box,
        max_points=cfg.max_points,
    )
    results: list[np.ndarray | None] = [None] * len(seq)

    def one(k: int) -> None:
        left, right = read_grey(lefts[k]), read_grey(rights[k])
        for path, image in ((lefts[k], left), (rights[k], right)):
            if (image.shape[1], image.shape[0]) != native:
                raise DataError(
                    f"{path}: image is {image.shape[1]}x{image.shape[0]}, but the sequence's frames are "
                    f"{native[0]}x{native[1]} ({frames_path})"
                )
        try:
            pts = stereo_points(left, right, P0, P1, seed=(cfg.seed, int(table.frames[k])), **opts).points
        except DataError as e:
            raise DataError(f"{calib.path}: {e}") from None
        results[k] = pts.astype(np.float32)

    # With a pool, one OpenCV thread per worker: the pool already keeps every core busy, and
    # OpenCV's own threads on top cost ~20% (bench/bench_triangulate.py).
    workers = resolve_workers(cfg.workers)
    threads = cv2.getNumThreads()
    if workers > 1:
        cv2.setNumThreads(1)
    try:
        map_ordered(one, len(seq), workers, progress)
    finally:
        cv2.setNumThreads(threads)
    extra = {
        "features": cfg.features,
        "ratio": cfg.ratio,
        "max_dy": cfg.max_dy,
        "min_depth": cfg.min_depth,
        "max_depth": cfg.max_depth,
        "max_points": cfg.max_points,
        "seed": cfg.seed,
        "crop_box": list(table.crop_box),
        "native_size": list(native),
    }
    points = [r for r in results if r is not None]
    write_points(out, sequence=sequence, points=points, frames=table.frames, mirrored=False, extra=extra)
    write_points(
        out_mirrored,
        sequence=sequence,
        points=[mirror_points(p) for p in points],
        frames=table.frames,
        mirrored=True,
        extra=extra,
    )
    return open_points(out), open_points(out_mirrored)
