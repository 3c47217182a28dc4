"""The synthetic renderer: an exact pinhole projection with a z-buffer, on a rectified stereo rig."""

from __future__ import annotations

import dataclasses
import functools

import cv2
import numpy as np
import pytest

from wganvo.config import SyntheticConfig
from wganvo.data.synthetic import make_sequence, render_stereo, render_view, rig
from wganvo.data.synthetic.motion import camera_rotation
from wganvo.data.synthetic.render import Motion
from wganvo.data.synthetic.scene import Quads
from wganvo.data.synthetic.textures import make_texture
from wganvo.geometry.projection import project
from wganvo.geometry.se3 import inverse, transform_points

CELLS, CELL = 8, 64  # the checkerboard: 8 x 8 squares of 64 texels


@functools.lru_cache(maxsize=1)
def _town():
    return make_sequence("00", SyntheticConfig(frames=20))


def _quads(origin, e1, e2, texture, uv, one_sided=False) -> Quads:
    n = len(origin)
    return Quads(
        origin=np.asarray(origin, float),
        e1=np.asarray(e1, float),
        e2=np.asarray(e2, float),
        texture=np.asarray(texture, np.int32),
        uv=np.asarray(uv, float),
        shade=np.ones(n, np.float32),
        one_sided=np.full(n, one_sided),
    )


def _scene_with(quads: Quads, textures):
    scene = _town().scene
    return dataclasses.replace(scene, textures=tuple(textures), quads=quads)


def _checkerboard_scene(angle=0.4, distance=15.0):
    board = ((np.indices((CELLS * CELL, CELLS * CELL)) // CELL).sum(0) % 2 * 200 + 30).astype(np.uint8)
    o = np.array([-1.0, -2.5, distance])
    e1 = 4.0 * np.array([np.cos(angle), 0.0, np.sin(angle)])
    e2 = np.array([0.0, 4.0, 0.0])
    side = CELLS * CELL - 0.5  # texel centres at integers: the board spans [-0.5, side]
    quads = _quads([o], [e1], [e2], [0], [[-0.5, -0.5, side, side]])
    ab = np.array([(i / CELLS, j / CELLS) for i in range(1, CELLS) for j in range(1, CELLS)])
    corners = o + ab[:, :1] * e1 + ab[:, 1:] * e2  # inner corners, world
    return _scene_with(quads, [make_texture(board, 1.0)]), corners


def _refined_corners(image, guess):
    start = np.float32(guess + np.random.default_rng(0).uniform(-1.5, 1.5, guess.shape)).reshape(-1, 1, 2)
    criteria = (cv2.TERM_CRITERIA_EPS + cv2.TERM_CRITERIA_MAX_ITER, 100, 1e-4)
    return cv2.cornerSubPix(image, start, (5, 5), (-1, -1), criteria).reshape(-1, 2)


POSES = {  # (x, y, z) m, (heading, pitch, roll) deg
    "origin": ((0.0, 0.0, 0.0), (0.0, 0.0, 0.0)),
    "ahead": ((0.4, -0.02, 4.0), (3.0, 0.8, -0.6)),
    "turned": ((-1.5, 0.01, 7.0), (14.0, -1.0, 1.5)),
}


@pytest.mark.parametrize("pose", list(POSES))
def test_checkerboard_corners_appear_where_the_pinhole_model_projects_them(pose):
    scene, corners = _checkerboard_scene()
    (x, y, z), angles = POSES[pose]
    T_w_c0 = np.eye(4)
    T_w_c0[:3, :3] = camera_rotation(*np.radians(angles))
    T_w_c0[:3, 3] = x, y, z
    images = render_stereo(scene, T_w_c0)
    expected = {
        cam: project(rig.K, transform_points(inverse(T_w_c0 @ rig.T_c0_camera(cam)), corners)) for cam in images
    }
    inside = np.all([np.all((p > 8) & (p < [rig.WIDTH - 8, rig.HEIGHT - 8]), axis=1) for p in expected.values()], 0)
    assert inside.sum() >= 20
    found = {}
    for cam, image in images.items():
        assert image.dtype == np.uint8 and image.shape == (rig.HEIGHT, rig.WIDTH)
        found[cam] = _refined_corners(image, expected[cam][inside])
        err = np.linalg.norm(found[cam] - expected[cam][inside], axis=1)
        assert np.median(err) < 0.1 and err.max() < 0.25, (cam, np.median(err), err.max())
    # Counter-example: the right camera on the wrong side of the left one.
    wrong = T_w_c0 @ np.linalg.inv(rig.T_c0_camera("image_1"))
    off = project(rig.K, transform_points(inverse(wrong), corners))[inside] - found["image_1"]
    assert np.median(np.linalg.norm(off, axis=1)) > 20
    if pose == "origin":  # rectified: the same row in both images, shifted left in the right one
        assert np.abs(found["image_0"][:, 1] - found["image_1"][:, 1]).max() < 0.15
        assert np.all(found["image_0"][:, 0] - found["image_1"][:, 0] > 20)


def test_ground_depth_is_the_ray_plane_intersection():
    empty = _quads(np.zeros((0, 3)), np.zeros((0, 3)), np.zeros((0, 3)), [], np.zeros((0, 4)))
    scene = _scene_with(empty, [])
    image, inv_depth = render_view(scene, np.eye(4), with_depth=True)
    v = np.arange(rig.HEIGHT)
    expected = (v - rig.CY) / (rig.FY * rig.CAMERA_HEIGHT)  # y = 1.65 at depth z: (v - cy) z / fy = 1.65
    below = expected > 0
    np.testing.assert_allclose(
        inv_depth[below], np.broadcast_to(expected[below, None], inv_depth[below].shape), rtol=1e-5
    )
    assert np.all(inv_depth[~below] == 0)  # sky
    assert image[below].std() > 10 and image[~below].std() > 1  # textured road, sky with some structure


def test_nearer_surface_wins_whatever_the_drawing_order():
    grey = make_texture(np.full((64, 64), 200, np.uint8), 1.0)
    dark = make_texture(np.full((64, 64), 40, np.uint8), 1.0)
    near = ([-1.0, -1.0, 8.0], [2.0, 0, 0], [0, 2.0, 0], 0)
    far = ([-3.0, -3.0, 20.0], [6.0, 0, 0], [0, 6.0, 0], 1)
    uv = [[0, 0, 64, 64]] * 2
    images = []
    for order in ((near, far), (far, near)):
        o, e1, e2, t = zip(*order, strict=True)
        images.append(render_view(_scene_with(_quads(o, e1, e2, t, uv), [grey, dark]), np.eye(4)))
    assert np.array_equal(images[0], images[1])
    u, v = project(rig.K, np.array([[0.0, 0.0, 8.0], [2.8, 0.0, 20.0]])).round().astype(int)
    assert images[0][u[1], u[0]] == 200 and images[0][v[1], v[0]] == 40  # near quad, far quad beside it


def test_one_sided_quads_are_not_drawn_from_behind():
    tex = make_texture(np.full((64, 64), 250, np.uint8), 1.0)
    # e1 x e2 = (1, 0, 0) x (0, 1, 0) = +z, away from a camera at the origin: seen from the front.
    front = _quads([[-1.0, -1.0, 8.0]], [[2.0, 0, 0]], [[0, 2.0, 0]], [0], [[0, 0, 64, 64]], one_sided=True)
    back = _quads([[1.0, -1.0, 8.0]], [[-2.0, 0, 0]], [[0, 2.0, 0]], [0], [[0, 0, 64, 64]], one_sided=True)
    centre = project(rig.K, np.array([[0.0, 0.0, 8.0]]))[0].round().astype(int)
    assert render_view(_scene_with(front, [tex]), np.eye(4))[centre[1], centre[0]] == 250
    assert render_view(_scene_with(back, [tex]), np.eye(4))[centre[1], centre[0]] != 250


def test_motion_blur_softens_what_moves_fast_in_the_image_and_only_that():
    seq = _town()
    T = seq.trajectory.poses[10]
    still = render_view(seq.scene, T)
    assert np.array_equal(render_view(seq.scene, T, motion=Motion(np.zeros(3), np.zeros(3), 0.01)), still)
    fast = render_view(seq.scene, T, motion=Motion(np.array([0.0, 0.0, 15.0]), np.zeros(3), 0.01))
    detail = lambda img: np.abs(cv2.Laplacian(img, cv2.CV_32F))  # noqa: E731
    centre = (slice(150, 220), slice(560, 660))  # near the focus of expansion: little image motion
    corner = (slice(300, 376), slice(0, 200))  # the near road at the edge: several pixels of motion
    assert detail(fast)[corner].mean() < 0.8 * detail(still)[corner].mean()
    assert detail(fast)[centre].mean() > 0.9 * detail(still)[centre].mean()
    # The image motion of a point is its projection's rate times the exposure.
    X = np.array([[2.0, 1.0, 10.0]])
    m = Motion(np.array([0.0, 0.0, 10.0]), np.zeros(3), 0.002)
    u = lambda P: rig.FX * P[..., :2] / P[..., 2:]  # noqa: E731
    expected = np.linalg.norm(u(X - 0.002 * np.array([0.0, 0.0, 10.0])) - u(X), axis=1)
    np.testing.assert_allclose(m.blur_px(X), expected, rtol=0.01)


def test_row_spans_are_exactly_the_pixel_centres_inside_the_quad():
    from wganvo.data.synthetic.render import _row_spans

    rng = np.random.default_rng(3)
    for _ in range(20):
        # A random quad in front of the camera, its box-local G = (K M)^-1 @ shift.
        M = np.column_stack([rng.normal(0, 3, 3), rng.normal(0, 3, 3), [rng.normal(0, 2), rng.normal(0, 1), 12.0]])
        G = np.linalg.inv(rig.K @ M)
        box = np.array([[100, 50, 400, 300]])
        shift = np.array([[1.0, 0, 100], [0, 1, 50], [0, 0, 1]])
        Gb = G @ shift
        lines = np.stack([Gb[0], Gb[2] - Gb[0], Gb[1], Gb[2] - Gb[1]])[None]
        start, has, first, last, lo, hi = _row_spans(lines, box)
        y, x = np.mgrid[0:250, 0:300].astype(float)
        h = np.einsum("ij,jhw->ihw", Gb, np.stack([x, y, np.ones_like(x)]))
        with np.errstate(divide="ignore", invalid="ignore"):
            a, b = h[0] / h[2], h[1] / h[2]
        inside = (h[2] > 0) & (a >= 0) & (a < 1) & (b >= 0) & (b < 1)
        spans = (x >= lo[:, None]) & (x <= hi[:, None])
        # Where the quad's plane is behind the camera (1/z <= 0) the depth test rejects the pixel.
        ahead = h[2] > 0
        assert np.array_equal(spans & ahead, inside)
        assert has[0] == inside.any()
        if inside.any():
            rows = np.flatnonzero(inside.any(axis=1))
            assert (first[0], last[0]) == (rows[0], rows[-1])


def test_many_small_quads_of_one_texture_are_drawn_like_large_ones():
    # Hundreds of small quads sharing a texture: more texels than one cv2.remap row may hold.
    from wganvo.data.synthetic.render import _remap_points

    rng = np.random.default_rng(5)
    tex = (rng.random((64, 64)) * 255).astype(np.uint8)
    u, v = (rng.random(70000) * 63).astype(np.float32), (rng.random(70000) * 63).astype(np.float32)
    expected = cv2.remap(tex, u.reshape(70, 1000), v.reshape(70, 1000), cv2.INTER_LINEAR).ravel()
    assert np.array_equal(_remap_points(tex, u, v), expected)
    board = make_texture((rng.random((64, 64)) * 200 + 30).astype(np.uint8), 1.0)
    xs, ys = np.meshgrid(np.arange(-12.0, 12.0, 0.4), np.arange(-3.0, 1.5, 0.4))
    n = xs.size  # 720 quads of about 8 x 8 pixels: some 50,000 pixels of one texture
    origin = np.stack([xs.ravel(), ys.ravel(), np.full(n, 30.0)], axis=1)
    small = _quads(origin, [[0.35, 0, 0]] * n, [[0, 0.35, 0]] * n, [0] * n, [[0, 0, 64, 64]] * n)
    image, inv_depth = render_view(_scene_with(small, [board]), np.eye(4), with_depth=True)
    centres = project(rig.K, origin + [0.175, 0.175, 0.0]).round().astype(int)
    assert np.allclose(inv_depth[centres[:, 1], centres[:, 0]], 1 / 30.0, rtol=1e-5)  # every one drawn
