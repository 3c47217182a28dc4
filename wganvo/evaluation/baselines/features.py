"""SIFT features and matching for the classical baselines, at native resolution.

Features are kept as plain arrays (`Features`: pixel positions and descriptors), so that they can
cross process boundaries and be shared between the monocular and the stereo baseline (both match
the left image of frame i to the left image of frame i+1).

Two kinds of matching:
- temporal (frame i -> frame i+1, same camera): nearest neighbour with Lowe's ratio test;
- stereo (left -> right of one rectified pair): only candidates on the same row (|dy| <= max_dy)
  with positive disparity are considered, then the ratio test among those candidates.
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np

from wganvo.geometry.projection import band_candidates


@dataclass(frozen=True)
class Features:
    """Keypoints of one image: `points` (n, 2) float32 pixel (x, y), `descriptors` (n, 128) float32."""

    points: np.ndarray
    descriptors: np.ndarray

    def __len__(self) -> int:
        return len(self.points)


def detect(image: np.ndarray, n_features: int) -> Features:
    """SIFT keypoints and descriptors of one grey uint8 image (H, W)."""
    sift = cv2.SIFT_create(nfeatures=n_features)
    keypoints, descriptors = sift.detectAndCompute(image, None)
    if descriptors is None or not keypoints:
        return Features(np.zeros((0, 2), np.float32), np.zeros((0, 128), np.float32))
    points = np.array([kp.pt for kp in keypoints], dtype=np.float32)
    return Features(points, descriptors.astype(np.float32, copy=False))


def _ratio_test(distances: np.ndarray, ratio: float) -> np.ndarray:
    """(n, 2) nearest and second-nearest distances -> (n,) bool accepted by Lowe's ratio test."""
    return distances[:, 0] < ratio * distances[:, 1]


def _two_nearest(a: np.ndarray, b: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Two nearest descriptors of b for every row of a: (n, 2) indices and (n, 2) L2 distances.

    Brute force on squared distances (||a||^2 + ||b||^2 - 2 a.b, one matrix product): exact and
    deterministic, and for a few thousand SIFT descriptors as fast as a k-d tree. The second
    nearest is found by masking the first (two argmin passes; argpartition is several times
    slower). With a single candidate the second distance is inf, so the ratio test accepts it.
    """
    d2 = (a * a).sum(1)[:, None] + (b * b).sum(1)[None, :] - 2.0 * (a @ b.T)
    rows = np.arange(len(a))
    first = d2.argmin(axis=1)
    d_first = d2[rows, first]
    if d2.shape[1] == 1:
        second, d_second = np.zeros_like(first), np.full(len(a), np.inf, d2.dtype)
    else:
        d2[rows, first] = np.inf
        second = d2.argmin(axis=1)
        d_second = d2[rows, second]
    idx = np.stack([first, second], axis=1)
    dist = np.sqrt(np.maximum(np.stack([d_first, d_second], axis=1), 0.0))
    return idx, dist


def match_temporal(a: Features, b: Features, ratio: float) -> np.ndarray:
    """(k, 2) int index pairs (into a, into b) passing the ratio test, each b used at most once."""
    if len(a) < 2 or len(b) < 2:
        return np.zeros((0, 2), np.int64)
    idx, dist = _two_nearest(a.descriptors, b.descriptors)
    keep = _ratio_test(dist, ratio)
    pairs = np.stack([np.flatnonzero(keep), idx[keep, 0]], axis=1)
    return _unique_targets(pairs, dist[keep, 0])


def match_stereo(left: Features, right: Features, ratio: float, max_dy: float) -> np.ndarray:
    """(k, 2) index pairs (left, right) on the same rectified row with positive disparity."""
    if len(left) == 0 or len(right) == 0:
        return np.zeros((0, 2), np.int64)
    li, ri = band_candidates(left.points, right.points, max_dy)
    if len(li) == 0:
        return np.zeros((0, 2), np.int64)
    d = np.sqrt(np.maximum(((left.descriptors[li] - right.descriptors[ri]) ** 2).sum(1), 0.0))
    # per left point: the best and second-best candidate (sorted by left index, then distance)
    order = np.lexsort((d, li))
    li, ri, d = li[order], ri[order], d[order]
    first = np.ones(len(li), bool)
    first[1:] = li[1:] != li[:-1]
    starts = np.flatnonzero(first)
    has_second = np.zeros(len(starts), bool)
    second_d = np.full(len(starts), np.inf)
    nxt = starts + 1
    ok = nxt < len(li)
    ok[ok] = li[nxt[ok]] == li[starts[ok]]
    has_second[ok] = True
    second_d[has_second] = d[nxt[has_second]]
    keep = d[starts] < ratio * second_d
    pairs = np.stack([li[starts][keep], ri[starts][keep]], axis=1)
    return _unique_targets(pairs, d[starts][keep])


def _unique_targets(pairs: np.ndarray, dist: np.ndarray) -> np.ndarray:
    """Keep, for every target index, only its closest source (one-to-one matches)."""
    if len(pairs) == 0:
        return pairs.reshape(0, 2).astype(np.int64)
    order = np.lexsort((dist, pairs[:, 1]))
    first = np.ones(len(order), bool)
    first[1:] = pairs[order[1:], 1] != pairs[order[:-1], 1]
    kept = order[first]
    return pairs[np.sort(kept)].astype(np.int64)
