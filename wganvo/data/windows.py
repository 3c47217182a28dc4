"""Where triangulation needs SIFT: the regions of a rectified stereo pair its points can come from,
and the detection windows that hold them (data/keypoints.py, data/triangulate.py).

Triangulation keeps only points that project inside the crop box (x0, y0, w, h) of the frames table,
with pixel centres at integers. A left keypoint is a candidate if it lies within `near` = max_dy / 2
+ 0.5 px of the box (a row mismatch of up to max_dy is split between the two views); its right partner
lies on its rectified row band (|dy| <= max_dy) at a positive disparity of at most f b / min_depth
(the nearest depth kept; f b from calib.txt, kitti.stereo_scale). So:

    left   x in [x0 - near, x0 + w - 1 + near)                  y in [y0 - near, y0 + h - 1 + near)
    right  x in [x0 - near - f b / min_depth - 1, x0 + w - 1 + near) y in the left rows widened by max_dy

(`stereo_regions`; the right region is the left box widened toward smaller x by the largest
disparity). Triangulation takes the left keypoints of the left region from any table, and from a
windowed right table the keypoints of the right region only (data/triangulate.py).

A detection window (`stereo_windows`) is a region widened by `SIFT_MARGIN` px on every side (SIFT
drops keypoints within 5 px of the border in every octave's pixels, and a keypoint's orientation and
descriptor see a neighbourhood several times its scale), its start rounded down to a multiple of
`ALIGN` px (its end up to a whole pixel), clipped to the image. The aligned start keeps the window's
scale-space grid on the whole image's (each octave keeps every second pixel of the one below): inside
a region, windowed detection finds the whole image's keypoints at the same positions (to float32
rounding: the window's offset is added after detection) with the same descriptors, bar the odd
large-scale one and the cap (`DetectOptions.features` holds per window). Measured uncapped on two
rendered frames and one real KITTI 00 frame: 98.1-99.6 % of the whole image's keypoints inside a
region found so (tests/data/test_windows.py pins > 97 %); 82-90 % with the same margin unaligned.
"""

from __future__ import annotations

import math

import numpy as np

Region = tuple[float, float, float, float]  # x_lo, x_hi, y_lo, y_hi: x_lo <= x < x_hi, y_lo <= y < y_hi
Window = tuple[tuple[int, int], tuple[int, int]]  # ((x0, x1), (y0, y1)), as data/features.py `detect` takes it

SIFT_MARGIN = 16  # px around a region (SIFT's border exclusion and descriptor support)
ALIGN = 16  # px: window starts on the whole image's grid down to octave 5 (16 px steps)


def stereo_regions(box: tuple[int, int, int, int], fb: float, min_depth: float, max_dy: float) -> tuple[Region, Region]:
    """(left, right) regions of the keypoints triangulation can use (module docstring).

    box (x0, y0, w, h): the crop box in the native image; fb: f * baseline (px m); min_depth (m) > 0."""
    if not (min_depth > 0 and fb >= 0 and max_dy >= 0 and math.isfinite(fb) and math.isfinite(max_dy)):
        raise ValueError(f"stereo_regions: min_depth {min_depth} must be > 0, fb {fb} and max_dy {max_dy} finite >= 0")
    x0, y0, w, h = box
    near = max_dy / 2 + 0.5
    left = (x0 - near, x0 + w - 1 + near, y0 - near, y0 + h - 1 + near)
    # A pixel of slack below the largest disparity: linear triangulation splits a row mismatch between
    # the views, so a point kept at min_depth may sit a hair beyond f b / min_depth.
    right = (left[0] - fb / min_depth - 1.0, left[1], left[2] - max_dy, left[3] + max_dy)
    return left, right


def region_window(region: Region, image_size: tuple[int, int]) -> Window:
    """The detection window of a region in an image of `image_size` (w, h): module docstring."""
    x_lo, x_hi, y_lo, y_hi = region
    W, H = image_size

    def span(lo: float, hi: float, n: int) -> tuple[int, int]:
        a = math.floor((lo - SIFT_MARGIN) / ALIGN) * ALIGN  # the start sets the grid; the end need not
        b = math.ceil(hi + SIFT_MARGIN)
        return max(0, min(a, n)), max(0, min(b, n))

    return span(x_lo, x_hi, W), span(y_lo, y_hi, H)


def stereo_windows(
    box: tuple[int, int, int, int], image_size: tuple[int, int], fb: float, min_depth: float, max_dy: float
) -> tuple[Window, Window]:
    """(left, right) detection windows of a stereo pair of `image_size` (w, h): module docstring."""
    left, right = stereo_regions(box, fb, min_depth, max_dy)
    return region_window(left, image_size), region_window(right, image_size)


def in_region(points: np.ndarray, region: Region) -> np.ndarray:
    """(n,) bool: which of the (n, 2) pixel positions (x, y) lie inside the region."""
    x_lo, x_hi, y_lo, y_hi = region
    x, y = points[:, 0], points[:, 1]
    return (x >= x_lo) & (x < x_hi) & (y >= y_lo) & (y < y_hi)
