"""Stereo triangulation: 3-D points per frame from the rectified stereo pair (for L_p, paper eq. 7-9).

For each frame, at native resolution: SIFT keypoints in the left and right images; each left
keypoint is matched only against the right keypoints of its rectified row band (|dy| <= `max_dy`,
positive disparity) with Lowe's ratio test inside the band and a mutual-best check
(`band_matches`); then linear triangulation with `cv2.triangulatePoints` and the projection matrices
P0, P1 of calib.txt, a depth range, and, given the crop box, only points that project inside it
(those the 128x96 frames see). At most `max_points` are kept, a seeded random subset of the points
sorted by pixel position, so the choice depends on neither thread timing nor keypoint order.

Points are in camera-0 coordinates (the frame of P0 = K [I | 0]), metres. The mirrored table holds
the same points with x -> -x (geometry/mirror.py), as the flipped frames see them. A frame without
its right image (a partial folder: 00 of ../shared/kitti has right frames 0-99 of 300) has no points.

Where the work goes (bench/bench_triangulate.py, profiled on KITTI 00): OpenCV's SIFT is about 90 %
of a frame, and most of it is the pyramid of the image doubled before detection (Lowe's first
octave) and the descriptors. So SIFT looks only where a kept point can come from: the box (plus a
margin) in the left image, and in the right image the box shifted left by the disparities the depth
range allows. Describing only the keypoints that could survive would need a second SIFT pass
(`compute` rebuilds the pyramid), which costs more than it saves; the matching, once a 2000 x 2000
product, is a few candidates per keypoint. Frames run on a thread pool (OpenCV releases the GIL)
with OpenCV's own pool limited to one thread, and no BLAS product in a worker, so the workers,
OpenCV's threads and BLAS's threads do not multiply.
"""

from __future__ import annotations

import os
from collections.abc import Sequence
from dataclasses import dataclass

import cv2
import numpy as np

from wganvo.config import TriangulateConfig, validate
from wganvo.data.frames import open_frames
from wganvo.data.images import map_ordered, read_grey
from wganvo.data.kitti import read_sequence, stereo_scale
from wganvo.data.points import PointTable, open_points, write_point_pair
from wganvo.errors import DataError
from wganvo.geometry.mirror import mirror_points
from wganvo.geometry.projection import band_candidates
from wganvo.progress import ProgressFn
from wganvo.runtime import resolve_workers

SEARCH_MARGIN = 16  # px around a search region, so that SIFT's border does not eat keypoints near the box
# SIFT doubles the image before detection; by default OpenCV maps the doubled pixel X back to X / 2,
# which puts every keypoint 0.25 px right of and below where it is in this project's convention
# (pixel centres at integers): a flipped image's keypoints, flipped back, land 0.5 px off the
# original's (measured on KITTI 00). The precise upscale maps x to 2x and has no such bias, at the
# same cost.
PRECISE_UPSCALE = True


@dataclass(frozen=True)
class StereoPoints:
    """Triangulated points and the stereo matches they came from, sorted by left pixel (v, u)."""

    points: np.ndarray  # (N, 3) float64, camera-0 coordinates, metres
    left: np.ndarray  # (N, 2) float32 pixel (u, v) in the left image
    right: np.ndarray  # (N, 2) float32 pixel (u, v) in the right image
    descriptors: np.ndarray  # (N, 128) float32 SIFT descriptors of the left keypoints


def _sift(
    image: np.ndarray, features: int, x_range: tuple[int, int], y_range: tuple[int, int]
) -> tuple[np.ndarray, np.ndarray]:
    """SIFT keypoint positions (n, 2) float32 and descriptors (n, 128) float32 in the window
    x_range x y_range of `image` (positions in the whole image's pixels)."""
    (a, b), (c, d) = x_range, y_range
    if b - a < 2 or d - c < 2:
        return np.zeros((0, 2), np.float32), np.zeros((0, 128), np.float32)
    sift = cv2.SIFT_create(nfeatures=features, enable_precise_upscale=PRECISE_UPSCALE)
    keypoints, desc = sift.detectAndCompute(image[c:d, a:b], None)
    if desc is None or not keypoints:
        return np.zeros((0, 2), np.float32), np.zeros((0, 128), np.float32)
    uv = cv2.KeyPoint_convert(keypoints).astype(np.float32).reshape(-1, 2)
    uv += np.float32([a, c])
    return uv, desc.astype(np.float32, copy=False)


def ratio_matches(desc_a: np.ndarray, desc_b: np.ndarray, ratio: float) -> tuple[np.ndarray, np.ndarray]:
    """Nearest neighbours a -> b passing Lowe's ratio test: (ia, ib) index arrays.

    Exact squared L2 distances through one matrix product (|a|^2 + |b|^2 - 2 a.b), then the best and
    second-best per row by two reductions (cheaper than a partial sort). For matching a whole image
    against another (stereo pairs use `band_matches`).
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


def band_matches(
    uv_l: np.ndarray, desc_l: np.ndarray, uv_r: np.ndarray, desc_r: np.ndarray, ratio: float, max_dy: float
) -> tuple[np.ndarray, np.ndarray]:
    """Stereo matches of a rectified pair: each left keypoint against the right keypoints of its row
    band only (`band_candidates`), Lowe's ratio test between the nearest and the second-nearest of
    them. A keypoint with a single candidate has no second to compare with: it is dropped (where the
    true partner was not detected, a lone candidate is a wrong one). A match is kept only if the
    left keypoint is also the nearest of the right keypoint's own candidates (a mutual best): a
    band holds fewer distractors than the whole image, so the ratio test alone passes more wrong
    matches whose true partner went undetected. Returns (il, ir), sorted by il.

    The band is the rectified rows with any positive disparity, not only the disparities a depth
    range allows: a true partner can lie outside that range (a nearer or farther object), and the
    ratio test must see it there, or the best wrong candidate inside the range would pass for it.
    The depth range is applied to the triangulated points afterwards."""
    li, ri = band_candidates(uv_l, uv_r, max_dy)
    if len(li) == 0:
        return li, ri
    diff = desc_l[li] - desc_r[ri]
    d2 = np.einsum("ij,ij->i", diff, diff)  # squared descriptor distances of the candidates only
    order = np.lexsort((d2, li))  # by left keypoint, nearest first
    li, ri, d2 = li[order], ri[order], d2[order]
    first = np.ones(len(li), bool)
    first[1:] = li[1:] != li[:-1]
    starts = np.flatnonzero(first)
    nxt = starts + 1
    has_second = nxt < len(li)
    has_second[has_second] = li[nxt[has_second]] == li[starts[has_second]]
    ok = np.zeros(len(starts), bool)
    ok[has_second] = d2[starts[has_second]] < (ratio * ratio) * d2[nxt[has_second]]
    il, ir = li[starts[ok]], ri[starts[ok]]
    # The nearest left keypoint of every right keypoint, over the same candidate pairs.
    order = np.lexsort((d2, ri))
    lead = np.ones(len(order), bool)
    lead[1:] = ri[order[1:]] != ri[order[:-1]]
    nearest_left = np.full(len(uv_r), -1, np.int64)
    nearest_left[ri[order[lead]]] = li[order[lead]]
    mutual = nearest_left[ir] == il
    return il[mutual], ir[mutual]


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
    fb = stereo_scale(P0, P1)
    H, W = left.shape
    x0, y0, bw, bh = box if box is not None else (0, 0, W, H)
    d_min, d_max = fb / max_depth, fb / min_depth  # the disparities the depth range allows
    # Where a kept point can come from: a left pixel in the box (its projection lies within max_dy / 2
    # of it), and a right pixel d_min..d_max to its left, on the same rows within max_dy.
    m = SEARCH_MARGIN + int(np.ceil(max_dy))
    rows = (max(0, y0 - m), min(H, y0 + bh + m))
    uv_l, desc_l = _sift(left, features, (max(0, x0 - m), min(W, x0 + bw + m)), rows)
    right_cols = (max(0, int(np.floor(x0 - d_max)) - m), min(W, int(np.ceil(x0 + bw - d_min)) + m))
    uv_r, desc_r = _sift(right, features, right_cols, rows)
    near = max_dy / 2 + 0.5
    inside = ((uv_l[:, 0] >= x0 - near) & (uv_l[:, 0] < x0 + bw - 1 + near)
              & (uv_l[:, 1] >= y0 - near) & (uv_l[:, 1] < y0 + bh - 1 + near))  # fmt: skip
    cand = np.flatnonzero(inside)
    il, ir = band_matches(uv_l[cand], desc_l[cand], uv_r, desc_r, ratio, max_dy)
    il = cand[il]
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


def triangulate_stereo(left: np.ndarray, right: np.ndarray, P0: np.ndarray, P1: np.ndarray, **opts) -> np.ndarray:
    """(N, 3) float64 points in camera-0 coordinates (metres) of a rectified stereo pair.

    Options as `stereo_points`: features, ratio, max_dy, min_depth, max_depth, box, max_points, seed.
    """
    return stereo_points(left, right, P0, P1, **opts).points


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
    validate(cfg, "triangulate")
    seq = read_sequence(raw, sequence, cameras=("image_0", "image_1"))
    table = open_frames(frames_path)
    if table.sequence != sequence or table.mirrored:
        raise DataError(f"{frames_path}: holds sequence {table.name}, expected {sequence}")
    if len(table) != len(seq):
        raise DataError(f"{frames_path}: {len(table)} frames but {len(seq)} in {seq.path} (preprocess again)")
    lefts, rights = seq.images["image_0"], seq.images["image_1"]
    stereo = seq.stereo_frames  # frames 0..stereo-1 have a right image; the others get no points
    if stereo:
        calib = seq.calib()
        P0, P1 = calib["P0"], calib["P1"]
        calib.stereo_scale("P0", "P1")  # once, naming calib.txt and P1's line, before any work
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
    results: list[np.ndarray] = [np.zeros((0, 3), np.float32)] * len(seq)

    def one(k: int) -> None:
        left, right = read_grey(lefts[k]), read_grey(rights[k])
        for path, image in ((lefts[k], left), (rights[k], right)):
            if (image.shape[1], image.shape[0]) != native:
                raise DataError(
                    f"{path}: image is {image.shape[1]}x{image.shape[0]}, but the sequence's frames are "
                    f"{native[0]}x{native[1]} ({frames_path})"
                )
        pts = stereo_points(left, right, P0, P1, seed=(cfg.seed, int(table.frames[k])), **opts).points
        results[k] = pts.astype(np.float32)

    # With a pool, one OpenCV thread per worker: the pool already keeps every core busy, and
    # OpenCV's own threads on top cost ~20% (bench/bench_triangulate.py).
    workers = max(1, min(resolve_workers(cfg.workers), stereo))
    threads = cv2.getNumThreads()
    if workers > 1:
        cv2.setNumThreads(1)
    try:
        map_ordered(one, stereo, workers, progress)
    finally:
        cv2.setNumThreads(threads)
    if progress is not None and len(seq) > stereo:
        progress(len(seq) - stereo)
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
    mirrored = [mirror_points(p) for p in results]
    write_point_pair(out, out_mirrored, sequence=sequence, points=results, points_mirrored=mirrored,
                     frames=table.frames, extra=extra)  # fmt: skip
    return open_points(out), open_points(out_mirrored)
