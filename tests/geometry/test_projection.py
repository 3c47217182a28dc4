"""Intrinsics follow crop and resize (pixel centres at integers)."""

import cv2
import numpy as np

from wganvo.geometry.projection import crop_intrinsics, project, scale_intrinsics

K = np.array([[718.856, 0, 607.1928], [0, 718.856, 185.2157], [0, 0, 1]])


def test_project_pinhole():
    uv = project(K, np.array([[0.0, 0.0, 10.0], [1.0, -0.5, 10.0]]))
    np.testing.assert_allclose(uv[0], [607.1928, 185.2157])
    np.testing.assert_allclose(uv[1], [607.1928 + 71.8856, 185.2157 - 35.9428])


def test_crop_then_resize_moves_a_bright_dot_where_the_new_K_projects_it():
    """Render a dot, crop and resize the image with OpenCV, find the dot's centroid."""
    w, h = 1241, 376
    X = np.array([[1.3, 0.4, 12.0]])
    u, v = project(K, X)[0]
    yy, xx = np.mgrid[0:h, 0:w]
    img = np.exp(-((xx - u) ** 2 + (yy - v) ** 2) / (2 * 4.0**2))
    x0, y0, cw, ch = (w - 500) // 2, (h - 375) // 2, 500, 375
    small = cv2.resize(img[y0 : y0 + ch, x0 : x0 + cw], (128, 96), interpolation=cv2.INTER_AREA)
    ys, xs = np.mgrid[0:96, 0:128]
    centroid = np.array([(xs * small).sum(), (ys * small).sum()]) / small.sum()
    K2 = scale_intrinsics(crop_intrinsics(K, x0, y0), 128 / cw, 96 / ch)
    np.testing.assert_allclose(project(K2, X)[0], centroid, atol=0.02)
    # Counter-example: scaling c without the half-pixel shift is off by ~0.37 px.
    naive = crop_intrinsics(K, x0, y0)
    naive[0] *= 128 / cw
    naive[1] *= 96 / ch
    assert np.abs(project(naive, X)[0] - centroid).max() > 0.3
