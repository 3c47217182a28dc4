"""Rasterise a synthetic scene from a camera pose: an exact pinhole projection with a z-buffer.

Pixel centres are at integer coordinates (OpenCV's convention, geometry/projection.py). With the
camera-to-world pose T_w_c = [R | C], a pixel p = (u, v, 1) looks along the world direction
r(p) = R K^-1 p, scaled so that a step of r is a step of one metre in camera depth.

- Sky: directions at infinity, so only R matters. The sky is painted on the plane one unit above
  the camera, reached along r at (r_x, r_z) / (-r_y): a homography of the pixel.
- Ground, the plane y = h: the pixel's ray reaches it at depth z = (h - C_y) / r_y(p) where
  r_y > 0, every pixel on its own. The point's road coordinates come from a world-fixed table,
  its texture from the road texture (in s, d), the grass (in x, z) and a world-fixed light layer.
- Quads X = O + a e1 + b e2: in camera coordinates X_c = M (a, b, 1) with M = [R^T e1, R^T e2,
  R^T (O - C)]. A pixel sees the quad's plane at depth z where z p = K M (a, b, 1), so
  G = (K M)^-1 gives G p = (a / z, b / z, 1 / z): (a, b) is a homography of the pixel and 1/z an
  affine function of it. The pixel is on the quad iff 0 <= a, b < 1 (the nearest texel of a 2x2
  mask warped by that homography) and 1/z > 0, and the quad is nearest iff 1/z beats the z-buffer
  (which stores inverse depth, 0 for the sky). Texture coordinates, affine in (a, b), are then a
  homography of the pixel too, which cv2.warpPerspective samples (bilinear) over the quad's
  bounding box only, from the mip level whose texels are about a pixel in size. Opaque quads are
  drawn front to back (hidden ones cost one comparison); quads with alpha (leaves, fences, rails,
  signs) then back to front, their alpha blended as coverage so that their outlines are smooth.

Nothing is approximated in the geometry: every pixel shows the surface point its ray meets first
(blended with what lies behind where an alpha texture covers it partly).
"""

from __future__ import annotations

import cv2
import numpy as np

from wganvo.data.synthetic.rig import HEIGHT, WIDTH, K, T_c0_camera
from wganvo.data.synthetic.road import STRIP_PERIOD, STRIP_TEXEL
from wganvo.data.synthetic.scene import Scene

NEAR = 0.05  # m: quads are clipped to z >= NEAR for their bounding boxes
K_INV = np.linalg.inv(K)
_XS = np.arange(WIDTH, dtype=np.float32)
_YS = np.arange(HEIGHT, dtype=np.float32)[:, None]
_WARP = cv2.INTER_LINEAR | cv2.WARP_INVERSE_MAP
_NEAREST = cv2.INTER_NEAREST | cv2.WARP_INVERSE_MAP
_MASK = np.ones((2, 2), np.uint8)
_TO_MASK = np.array([[2.0, 0, -0.5], [0, 2.0, -0.5], [0, 0, 1]])


def _level(texels_per_pixel: np.ndarray, levels: int) -> np.ndarray:
    """Mip level whose texels cover about one pixel: round(log2(texels per pixel)), clipped."""
    lv = np.floor(np.log2(np.maximum(texels_per_pixel, 1e-9)) + 0.5)
    return np.clip(lv, 0, levels - 1).astype(int)


def _draw_sky(scene: Scene, ray: np.ndarray, rows: int, img: np.ndarray) -> None:
    tex = scene.sky.levels[0]
    n, e = tex.shape[0], scene.sky_extent
    to_texel = np.array([[n / (2 * e), 0, n / 2 - 0.5], [0, n / (2 * e), n / 2 - 0.5], [0, 0, 1]])
    pick = np.array([[1.0, 0, 0], [0, 0, 1.0], [0, -1.0, 0]])  # (r_x, r_z, -r_y)
    haze = int(tex[0, 0])
    img[:rows] = cv2.warpPerspective(
        tex, to_texel @ pick @ ray, (WIDTH, rows), flags=_WARP, borderMode=cv2.BORDER_CONSTANT, borderValue=haze
    )


def _draw_ground(scene: Scene, ray: np.ndarray, centre: np.ndarray, first: int, img, inv_depth) -> None:
    g = scene.ground
    height = g.height - centre[1]
    v = _YS[first:]
    ry = (ray[1, 0] * _XS + ray[1, 2]).astype(np.float32) + np.float32(ray[1, 1]) * v
    w = ry / np.float32(height)  # inverse depth, > 0 where the ray meets the ground ahead
    valid = w > 0
    z = 1.0 / np.maximum(w, np.float32(1e-6))
    x = (ray[0, 0] * _XS + ray[0, 2]).astype(np.float32) + np.float32(ray[0, 1]) * v
    x = x * z + np.float32(centre[0])
    zz = (ray[2, 0] * _XS + ray[2, 2]).astype(np.float32) + np.float32(ray[2, 1]) * v
    zz = zz * z + np.float32(centre[2])
    s, d = cv2.split(
        cv2.remap(
            g.grid.sd,
            (x - g.grid.x0) / g.grid.step,
            (zz - g.grid.z0) / g.grid.step,
            cv2.INTER_LINEAR,
            borderMode=cv2.BORDER_CONSTANT,
            borderValue=(0, 1e4, 0, 0),
        )
    )
    on_strip = (d >= g.profile.lo) & (d <= g.profile.hi)
    # Mip levels by row: on a level camera a row of ground pixels lies at one depth, where a pixel
    # spans z / f across and z^2 / (f h) along the view; their geometric mean picks the level.
    z_row = z[:, int(K[0, 2])].astype(np.float64)
    span = np.sqrt(z_row / K[0, 0] * z_row**2 / (K[0, 0] * height))
    keys = np.stack(
        [
            _level(span / g.strip.texel, len(g.strip.levels)),
            _level(span / g.terrain.texel, len(g.terrain.levels)),
            _level(span / g.overlay.texel, len(g.overlay.levels)),
        ],
        axis=1,
    )
    period = STRIP_PERIOD / STRIP_TEXEL
    starts = np.flatnonzero(np.any(np.diff(keys, axis=0, prepend=-1), axis=1))
    for a, b in zip(starts, np.append(starts[1:], len(keys)), strict=True):
        ls, lt, lo = keys[a]
        band = slice(a, b)
        strip = g.strip.levels[ls]
        f = np.float32(2.0**-ls)
        su = _wrap(s[band] * np.float32(1 / STRIP_TEXEL) - np.float32(0.5), period) * f
        sv = np.clip((d[band] - np.float32(g.profile.lo)) / np.float32(STRIP_TEXEL) - 0.5, 0, None) * f
        sv = np.minimum(sv, np.float32(strip.shape[0] - 1))
        road = cv2.remap(strip, su, sv, cv2.INTER_LINEAR, borderMode=cv2.BORDER_WRAP)
        grass = _world_lookup(g.terrain, lt, x[band], zz[band])
        light = _world_lookup(g.overlay, lo, x[band], zz[band])
        grey = cv2.multiply(np.where(on_strip[band], road, grass), light, scale=1 / 128)
        np.copyto(img[first + a : first + b], grey, where=valid[band])
    inv_depth[first:] = np.where(valid, w, 0)


def _wrap(x: np.ndarray, n: float) -> np.ndarray:
    """x mod n for float32 arrays (np.mod is an order of magnitude slower). cv2.remap needs it:
    it stores coordinates as int16, and wraps much faster inside the texture than outside."""
    y = x * np.float32(1 / n)
    np.floor(y, out=y)
    y *= np.float32(n)
    return np.subtract(x, y, out=y)


def _world_lookup(tex, level: int, x: np.ndarray, z: np.ndarray) -> np.ndarray:
    """Sample a texture tiling the world's x, z plane (texel centres at (i + 0.5) texel)."""
    t = tex.levels[level]
    f = np.float32(2.0**-level / tex.texel)
    half = np.float32(0.5 * 2.0**-level)
    u = _wrap(x * f - half, t.shape[1])
    v = _wrap(z * f - half, t.shape[0])
    return cv2.remap(t, u, v, cv2.INTER_LINEAR, borderMode=cv2.BORDER_WRAP)


def _clip_near(M: np.ndarray) -> np.ndarray | None:
    """The part z >= NEAR of the unit square in (a, b), for camera coordinates X_c = M (a, b, 1)."""
    poly = [(0.0, 0.0), (1.0, 0.0), (1.0, 1.0), (0.0, 1.0)]
    zf = lambda p: M[2, 0] * p[0] + M[2, 1] * p[1] + M[2, 2] - NEAR  # noqa: E731
    out = []
    for i, p in enumerate(poly):
        q = poly[(i + 1) % 4]
        zp, zq = zf(p), zf(q)
        if zp >= 0:
            out.append(p)
        if (zp >= 0) != (zq >= 0):
            t = zp / (zp - zq)
            out.append((p[0] + t * (q[0] - p[0]), p[1] + t * (q[1] - p[1])))
    return np.array(out) if len(out) >= 3 else None


def _shoelace(p: np.ndarray) -> np.ndarray:
    """Area of polygons (..., n, 2)."""
    x, y = p[..., 0], p[..., 1]
    return 0.5 * np.abs(np.sum(x * np.roll(y, -1, axis=-1) - np.roll(x, -1, axis=-1) * y, axis=-1))


def _draw_quads(scene: Scene, R_c_w: np.ndarray, t_c_w: np.ndarray, centre: np.ndarray, img, inv_depth) -> None:
    q = scene.quads
    if not len(q):
        return
    # M = [R e1, R e2, R O + t] per quad: camera coordinates are M (a, b, 1).
    M = np.stack([q.e1 @ R_c_w.T, q.e2 @ R_c_w.T, q.origin @ R_c_w.T + t_c_w], axis=2)
    normal = np.cross(q.e1, q.e2)
    side = np.einsum("nj,nj->n", q.origin - centre, normal)  # > 0: the camera sees the front
    front = side > 0
    edge_on = np.abs(side) <= 1e-6 * np.linalg.norm(normal, axis=1)  # the camera in the plane: no area
    square = np.array([[0.0, 0, 1], [1, 0, 1], [1, 1, 1], [0, 1, 1]])
    cam = np.einsum("nij,kj->nki", M, square)  # (N, 4, 3) corners
    z = cam[..., 2]
    keep = (z.max(axis=1) > NEAR) & (front | ~q.one_sided) & ~edge_on
    whole = keep & (z.min(axis=1) > NEAR)
    pix = np.full((len(q), 4, 2), np.nan)
    pix[whole] = (cam[whole] @ K.T)[..., :2] / z[whole][..., None]
    screen = np.zeros(len(q))
    visible_uv = np.ones(len(q))  # fraction of the quad's (a, b) square in front of the near plane
    screen[whole] = _shoelace(pix[whole])
    lo = np.full((len(q), 2), np.inf)
    hi = np.full((len(q), 2), -np.inf)
    lo[whole], hi[whole] = pix[whole].min(axis=1), pix[whole].max(axis=1)
    for i in np.flatnonzero(keep & ~whole):  # crosses the near plane: clip, then project
        ab = _clip_near(M[i])
        if ab is None:
            keep[i] = False
            continue
        c = np.c_[ab, np.ones(len(ab))] @ M[i].T
        p = (c @ K.T)[:, :2] / c[:, 2:3]
        lo[i], hi[i] = p.min(axis=0), p.max(axis=0)
        screen[i], visible_uv[i] = _shoelace(p), _shoelace(ab)
    x0 = np.maximum(np.ceil(lo[:, 0] - 0.5), 0)
    y0 = np.maximum(np.ceil(lo[:, 1] - 0.5), 0)
    x1 = np.minimum(np.floor(hi[:, 0] + 0.5) + 1, WIDTH)
    y1 = np.minimum(np.floor(hi[:, 1] + 0.5) + 1, HEIGHT)
    keep &= (x1 > x0) & (y1 > y0)
    idx = np.flatnonzero(keep)
    if not idx.size:
        return
    # Opaque quads front to back, so that hidden ones are rejected by one comparison (1/z is affine
    # in the pixel, so its largest value on a quad is at a corner, or on the near plane where
    # clipped); then quads with alpha back to front, blended over what they cover.
    nearest = np.maximum(z[idx].min(axis=1), NEAR)
    blended = np.array([scene.textures[t].alpha for t in q.texture[idx]], dtype=bool)
    order = np.lexsort((np.where(blended, -nearest, nearest), blended))
    idx, nearest, blended = idx[order], nearest[order], blended[order]
    G = np.linalg.inv(K @ M[idx])  # pixel -> (a/z, b/z, 1/z)
    G32 = G.astype(np.float32)
    uv = q.uv[idx]
    du, dv = uv[:, 2] - uv[:, 0], uv[:, 3] - uv[:, 1]
    texels = np.abs(du * dv) * visible_uv[idx] / np.maximum(screen[idx], 1e-9)
    n_levels = np.array([len(scene.textures[t].levels) for t in q.texture[idx]])
    levels = np.minimum(_level(np.sqrt(texels), 99), n_levels - 1)
    f = 2.0**-levels
    to_texel = np.zeros((len(idx), 3, 3))
    to_texel[:, 0, 0], to_texel[:, 0, 2] = du * f, uv[:, 0] * f
    to_texel[:, 1, 1], to_texel[:, 1, 2] = dv * f, uv[:, 1] * f
    to_texel[:, 2, 2] = 1
    box = np.stack([x0[idx], y0[idx], x1[idx], y1[idx]], axis=1).astype(int)
    shift = np.zeros((len(idx), 3, 3))
    shift[:, 0, 0] = shift[:, 1, 1] = shift[:, 2, 2] = 1
    shift[:, 0, 2], shift[:, 1, 2] = box[:, 0], box[:, 1]
    warp = to_texel @ G @ shift  # bounding-box pixel -> texel of the chosen level
    mask_warp = _TO_MASK @ G @ shift  # bounding-box pixel -> (2a - 0.5, 2b - 0.5)
    w_max = (1.0 / nearest).astype(np.float32)
    for k, i in enumerate(idx):
        ax, ay, bx, by = box[k]
        zbuf = inv_depth[ay:by, ax:bx]
        if w_max[k] <= zbuf.min():
            continue  # everything in its box is nearer: hidden
        g = G32[k]
        W = (g[2, 0] * _XS[ax:bx] + g[2, 2]) + g[2, 1] * _YS[ay:by]  # 1/z on the quad's plane
        # On the quad iff 0 <= a, b < 1: the nearest texel of a 2x2 mask spanning [-0.5, 1.5]^2 in
        # (2a - 0.5, 2b - 0.5) is one of its own. Pixels whose ray meets the plane behind the
        # camera have W < 0 and fail the depth test.
        inside = cv2.warpPerspective(_MASK, mask_warp[k], (bx - ax, by - ay), flags=_NEAREST,
                                     borderMode=cv2.BORDER_CONSTANT, borderValue=0)  # fmt: skip
        mask = (W > zbuf) & inside.view(bool)
        if not mask.any():
            continue
        tex = scene.textures[q.texture[i]]
        # BORDER_WRAP: walls, rails and barriers tile along u; elsewhere it only touches edge texels.
        patch = cv2.warpPerspective(
            tex.levels[levels[k]], warp[k], (bx - ax, by - ay), flags=_WARP, borderMode=cv2.BORDER_WRAP
        )
        if blended[k]:
            patch, alpha = cv2.split(patch)
        if q.shade[i] != 1.0:
            patch = cv2.convertScaleAbs(patch, alpha=float(q.shade[i]))
        if not blended[k]:
            np.copyto(img[ay:by, ax:bx], patch, where=mask)
            np.copyto(zbuf, W, where=mask)
            continue
        # Alpha as coverage: leaves, boards and posts get smooth (anti-aliased) outlines; the
        # surface takes over the depth where it covers more than half the pixel.
        cover = np.where(mask, alpha, 0).astype(np.float32) * np.float32(1 / 255)
        under = img[ay:by, ax:bx]
        under[...] = cv2.blendLinear(patch, under, cover, 1 - cover)
        np.copyto(zbuf, W, where=cover >= 0.5)


def render_view(scene: Scene, T_w_c: np.ndarray, with_depth: bool = False):
    """The grey image (HEIGHT, WIDTH) uint8 of a camera with intrinsics K at pose T_w_c (4, 4).

    with_depth: also return the inverse depth 1/z (HEIGHT, WIDTH) float32 of every pixel (0: sky).
    """
    T_w_c = np.asarray(T_w_c, dtype=np.float64)
    R_w_c, centre = T_w_c[:3, :3], T_w_c[:3, 3]
    R_c_w = R_w_c.T
    ray = R_w_c @ K_INV  # pixel (u, v, 1) -> world direction at unit camera depth
    img = np.zeros((HEIGHT, WIDTH), np.uint8)
    inv_depth = np.zeros((HEIGHT, WIDTH), np.float32)
    # Rows with some sky (ray pointing up or level) and rows with some ground (ray pointing down).
    ends = np.array([0.0, WIDTH - 1.0])
    ry = ray[1, 0] * ends[None, :] + ray[1, 1] * np.arange(HEIGHT)[:, None] + ray[1, 2]
    sky_rows = np.flatnonzero(ry.min(axis=1) <= 0)
    ground_rows = np.flatnonzero(ry.max(axis=1) > 0)
    if sky_rows.size:
        _draw_sky(scene, ray, int(sky_rows.max()) + 1, img)
    if ground_rows.size:
        _draw_ground(scene, ray, centre, int(ground_rows.min()), img, inv_depth)
    _draw_quads(scene, R_c_w, -R_c_w @ centre, centre, img, inv_depth)
    return (img, inv_depth) if with_depth else img


def render_stereo(scene: Scene, T_w_c0: np.ndarray, cameras=("image_0", "image_1")) -> dict[str, np.ndarray]:
    """The images of the rig's cameras at the camera-0 pose T_w_c0: {camera: (HEIGHT, WIDTH) uint8}."""
    return {cam: render_view(scene, np.asarray(T_w_c0) @ T_c0_camera(cam)) for cam in cameras}
