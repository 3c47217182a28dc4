"""SIFT features and their matching: the one detector and the one matcher of triangulation and the baselines.

Detection (`detect`, `DetectOptions`): OpenCV's SIFT on a grey uint8 image, capped at `features`
keypoints. SIFT doubles the image before detection; by default OpenCV maps the doubled pixel X back
to X / 2, which puts every keypoint 0.25 px right of and below where it is in this project's
convention (pixel centres at integers): a flipped image's keypoints, flipped back, land 0.5 px off
the original's (measured on KITTI 00). `precise_upscale` (OpenCV's `enable_precise_upscale`) maps x
to 2x and has no such bias, at the same cost: the default. Descriptors are integers 0..255 in
float32 (OpenCV rounds them), so they are stored as uint8 without loss (data/keypoints.py).

Matching, on squared L2 descriptor distances with Lowe's ratio test (nearest < ratio x second):
- `match_ratio`: every keypoint of one image against all of another's (temporal matches);
- `match_band`: a rectified stereo pair, each left keypoint only against the right keypoints of its
  row band (|dy| <= max_dy, positive disparity: `band_candidates`).
Where the rules differ between users they are explicit in `MatchPolicy`:
- `lone`: a keypoint with a single candidate has no second to compare with. True accepts it (the
  ratio test passes against an infinite second), False drops it (where the true partner was not
  detected, a lone candidate is a wrong one);
- `one_to_one`: "mutual" keeps a match only if the source is also the nearest of the target's own
  candidates (over all candidate pairs, before the ratio test); "unique" keeps, for every target,
  the closest of the sources that passed the ratio test; "none" keeps every match that passed.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal

import cv2
import numpy as np

from wganvo.geometry.projection import band_candidates

DESCRIPTOR_SIZE = 128


@dataclass(frozen=True)
class DetectOptions:
    """How SIFT is run: at most `features` keypoints, with the precise upscale (see the module docstring)."""

    features: int = 2000
    precise_upscale: bool = True


@dataclass(frozen=True)
class MatchPolicy:
    """The ratio test and the rules that differ between matchers (see the module docstring)."""

    ratio: float = 0.8
    lone: bool = False
    one_to_one: Literal["mutual", "unique", "none"] = "mutual"


# Triangulation: no outlier rejection after it, so the strict rules (data/triangulate.py).
TRIANGULATION = MatchPolicy(ratio=0.8, lone=False, one_to_one="mutual")


@dataclass(frozen=True)
class Features:
    """Keypoints of one image: `points` (n, 2) float32 pixel (x, y), `descriptors` (n, 128) float32."""

    points: np.ndarray
    descriptors: np.ndarray

    def __len__(self) -> int:
        return len(self.points)

    @staticmethod
    def empty() -> Features:
        return Features(np.zeros((0, 2), np.float32), np.zeros((0, DESCRIPTOR_SIZE), np.float32))

    def subset(self, index: np.ndarray) -> Features:
        return Features(self.points[index], self.descriptors[index])


def detect(
    image: np.ndarray,
    opts: DetectOptions = DetectOptions(),
    window: tuple[tuple[int, int], tuple[int, int]] | None = None,
) -> Features:
    """SIFT keypoints and descriptors of a grey uint8 image (H, W), or of its window
    ((x0, x1), (y0, y1)) only (positions still in the whole image's pixels)."""
    (a, b), (c, d) = window if window is not None else ((0, image.shape[1]), (0, image.shape[0]))
    if b - a < 2 or d - c < 2:
        return Features.empty()
    sift = cv2.SIFT_create(  # type: ignore[attr-defined]  # missing from OpenCV's stubs
        nfeatures=opts.features, enable_precise_upscale=opts.precise_upscale
    )
    keypoints, desc = sift.detectAndCompute(image[c:d, a:b], None)
    if desc is None or not keypoints:
        return Features.empty()
    uv = cv2.KeyPoint_convert(keypoints)  # type: ignore[attr-defined]  # missing from OpenCV's stubs
    uv = uv.astype(np.float32).reshape(-1, 2)
    if a or c:
        uv += np.array([a, c], dtype=np.float32)
    return Features(uv, desc.astype(np.float32, copy=False))


def _unique_targets(src: np.ndarray, dst: np.ndarray, d2: np.ndarray) -> np.ndarray:
    """Indices into the matches (src, dst) that are, for their target, the closest source; sorted."""
    if len(src) == 0:
        return np.zeros(0, np.int64)
    order = np.lexsort((d2, dst))
    first = np.ones(len(order), bool)
    first[1:] = dst[order[1:]] != dst[order[:-1]]
    return np.sort(order[first])


def match_ratio(a: Features, b: Features, policy: MatchPolicy) -> np.ndarray:
    """(k, 2) int64 index pairs (into a, into b), every keypoint of a against all of b's, sorted by a.

    Exact squared distances through one matrix product (|a|^2 + |b|^2 - 2 a.b), then the best and
    second-best per row by two reductions (cheaper than a partial sort)."""
    if len(a) == 0 or len(b) == 0 or (len(b) < 2 and not policy.lone):
        return np.zeros((0, 2), np.int64)
    da = np.asarray(a.descriptors, dtype=np.float32)
    db = np.asarray(b.descriptors, dtype=np.float32)
    d2 = da @ db.T  # (na, nb), built in place below to avoid temporaries
    d2 *= -2.0
    d2 += np.einsum("ij,ij->i", da, da)[:, None]
    d2 += np.einsum("ij,ij->i", db, db)[None, :]
    rows = np.arange(len(da))
    best = d2.argmin(axis=1)
    nearest_a = d2.argmin(axis=0) if policy.one_to_one == "mutual" else None
    d_best = np.maximum(d2[rows, best], 0.0)
    if d2.shape[1] > 1:
        d2[rows, best] = np.inf
        d_second = np.maximum(d2.min(axis=1), 0.0)
    else:
        d_second = np.full(len(da), np.inf, np.float32)
    keep = d_best < (policy.ratio * policy.ratio) * d_second
    ia = np.flatnonzero(keep)
    ib = best[ia]
    if policy.one_to_one == "mutual":
        assert nearest_a is not None
        mutual = nearest_a[ib] == ia
        ia, ib = ia[mutual], ib[mutual]
    elif policy.one_to_one == "unique":
        kept = _unique_targets(ia, ib, d_best[ia])
        ia, ib = ia[kept], ib[kept]
    return np.stack([ia, ib], axis=1).astype(np.int64)


def match_band(left: Features, right: Features, policy: MatchPolicy, max_dy: float) -> np.ndarray:
    """(k, 2) int64 index pairs (left, right) of a rectified stereo pair, each left keypoint against
    the right keypoints of its row band only, sorted by the left index.

    The band is the rectified rows with any positive disparity, not only the disparities a depth
    range allows: a true partner can lie outside that range (a nearer or farther object), and the
    ratio test must see it there, or the best wrong candidate inside the range would pass for it."""
    if len(left) == 0 or len(right) == 0:
        return np.zeros((0, 2), np.int64)
    li, ri = band_candidates(left.points, right.points, max_dy)
    if len(li) == 0:
        return np.zeros((0, 2), np.int64)
    diff = left.descriptors[li] - right.descriptors[ri]
    d2 = np.einsum("ij,ij->i", diff, diff)  # squared descriptor distances of the candidates only
    order = np.lexsort((d2, li))  # by left keypoint, nearest first
    li, ri, d2 = li[order], ri[order], d2[order]
    first = np.ones(len(li), bool)
    first[1:] = li[1:] != li[:-1]
    starts = np.flatnonzero(first)
    nxt = starts + 1
    has_second = nxt < len(li)
    has_second[has_second] = li[nxt[has_second]] == li[starts[has_second]]
    ok = np.full(len(starts), policy.lone)
    ok[has_second] = d2[starts[has_second]] < (policy.ratio * policy.ratio) * d2[nxt[has_second]]
    il, ir, dl = li[starts[ok]], ri[starts[ok]], d2[starts[ok]]
    if policy.one_to_one == "mutual":  # the nearest left keypoint of every right one, over all candidates
        order = np.lexsort((d2, ri))
        lead = np.ones(len(order), bool)
        lead[1:] = ri[order[1:]] != ri[order[:-1]]
        nearest_left = np.full(len(right), -1, np.int64)
        nearest_left[ri[order[lead]]] = li[order[lead]]
        mutual = nearest_left[ir] == il
        il, ir = il[mutual], ir[mutual]
    elif policy.one_to_one == "unique":
        kept = _unique_targets(il, ir, dl)
        il, ir = il[kept], ir[kept]
    return np.stack([il, ir], axis=1).astype(np.int64)
