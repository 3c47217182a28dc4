"""Rasterise a synthetic scene from a camera pose: an exact pinhole projection with a z-buffer.

Pixel centres are at integer coordinates (OpenCV's convention, geometry/projection.py). With the
camera-to-world pose T_w_c = [R | C], a pixel p = (u, v, 1) looks along the world direction
r(p) = R K^-1 p, scaled so that a step of r is a step of one metre in camera depth.

- Sky: directions at infinity, so only R matters (both cameras of the rig share it). The sky is
  painted on the plane one unit above the camera, reached along r at (r_x, r_z) / (-r_y): a
  homography of the pixel.
- Ground, the plane y = h: the pixel's ray reaches it at depth z = (h - C_y) / r_y(p) where
  r_y > 0, at the world point (x, z) = C + (h - C_y) r / r_y: a homography of the pixel too. So
  the world-fixed road-coordinate table, grass and light layer are each one cv2.warpPerspective
  (per band of rows of one mip level); the road texture, in road coordinates (s, d), is a remap.
- Quads X = O + a e1 + b e2: in camera coordinates X_c = M (a, b, 1) with M = [R^T e1, R^T e2,
  R^T (O - C)]. A pixel sees the quad's plane at depth z where z p = K M (a, b, 1), so
  G = (K M)^-1 gives G p = (a / z, b / z, 1 / z): (a, b) is a homography of the pixel and 1/z an
  affine function of it. The pixel is on the quad iff 0 <= a, b < 1 and 1/z > 0: four linear
  inequalities in the pixel, so on each row an interval of pixel centres (_row_spans); and the
  quad is nearest iff 1/z beats the z-buffer (which stores inverse depth, 0 for the sky).
  Texture coordinates, affine in (a, b), are then a homography of the pixel too, which
  cv2.warpPerspective samples (bilinear) over the rectangle where the quad shows, from the mip
  level whose texels are about a pixel in size (or, with motion blur, about the pixel's motion
  during the exposure: the surface's texture is blurred by it, its outline is not). Quads are
  drawn front to back (hidden ones cost one comparison); textures with alpha (leaves, fences,
  rails, signs) are cut-outs (alpha >= 128). Quads with small boxes are drawn all at once.

Where the time goes: the warps, and per large quad some twenty numpy and cv2 calls over its box
(Python overhead as much as pixels). cv2's warps are several times faster when the bilinear
footprints lie inside the source and on one channel at a time, so quads sample wrap-padded
one-channel levels (Texture.padded; grey and alpha apart), the ground's tiling textures are
repeated around the camera (Texture.tiled), and the road-coordinate table is warped one float
channel at a time.

Nothing is approximated in the geometry: every pixel shows the surface point its ray meets first.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import cv2
import numpy as np

from wganvo.data.synthetic.rig import HEIGHT, WIDTH, K, T_c0_camera
from wganvo.data.synthetic.road import STRIP_PERIOD, STRIP_TEXEL
from wganvo.data.synthetic.scene import Quads, Scene
from wganvo.data.synthetic.textures import PAD

NEAR = 0.05  # m: quads are clipped to z >= NEAR for their bounding boxes
SMALL_BOX = 400  # px: quads with smaller bounding boxes are drawn together (_draw_small)
K_INV = np.linalg.inv(K)
_XS = np.arange(WIDTH, dtype=np.float32)
_YS = np.arange(HEIGHT, dtype=np.float32)[:, None]
_WARP = cv2.INTER_LINEAR | cv2.WARP_INVERSE_MAP
_NEAREST = cv2.INTER_NEAREST | cv2.WARP_INVERSE_MAP
_IX = np.arange(WIDTH, dtype=np.int32)


@dataclass(frozen=True)
class Motion:
    """How the camera moves while the shutter is open: velocity (m/s) and angular velocity (rad/s)
    in camera coordinates, and the exposure time (s). Surfaces are blurred by their image motion."""

    velocity: np.ndarray  # (3,)
    angular: np.ndarray  # (3,)
    exposure: float

    def blur_px(self, X: np.ndarray) -> np.ndarray:
        """Image motion in pixels during the exposure of camera points X (..., 3) (static points:
        dX/dt = -v - w x X; its projection's rate u' = fx (x' z - x z') / z^2, v' alike)."""
        Xd = -self.velocity - np.cross(self.angular, X)
        z = np.maximum(X[..., 2], 0.5)
        du = K[0, 0] * (Xd[..., 0] * z - X[..., 0] * Xd[..., 2]) / z**2
        dv = K[1, 1] * (Xd[..., 1] * z - X[..., 1] * Xd[..., 2]) / z**2
        return np.hypot(du, dv) * self.exposure


def _level(texels_per_pixel: np.ndarray, levels: int) -> np.ndarray:
    """Mip level whose texels cover about one pixel: round(log2(texels per pixel)), clipped."""
    lv = np.floor(np.log2(np.maximum(texels_per_pixel, 1e-9)) + 0.5)
    return np.clip(lv, 0, levels - 1).astype(int)


def _sky(scene: Scene, ray: np.ndarray, rows: int) -> np.ndarray:
    """The first `rows` rows of the sky, (rows, WIDTH) uint8: it depends on the rotation only, so
    both cameras of the rig see the same sky."""
    tex = scene.sky.levels[0]
    n, e = tex.shape[0], scene.sky_extent
    to_texel = np.array([[n / (2 * e), 0, n / 2 - 0.5], [0, n / (2 * e), n / 2 - 0.5], [0, 0, 1]])
    pick = np.array([[1.0, 0, 0], [0, 0, 1.0], [0, -1.0, 0]])  # (r_x, r_z, -r_y)
    haze = int(tex[0, 0])
    return cv2.warpPerspective(
        tex, to_texel @ pick @ ray, (WIDTH, rows), flags=_WARP, borderMode=cv2.BORDER_CONSTANT, borderValue=haze
    )


def _ground_to_world(ray: np.ndarray, centre: np.ndarray, height: float) -> np.ndarray:
    """(3, 3) homography from a pixel (u, v, 1) to the world point (x, z, 1) where its ray meets the
    ground, `height` metres below the camera centre: x = C_x + height r_x / r_y (and z alike)."""
    return np.stack([centre[0] * ray[1] + height * ray[0], centre[2] * ray[1] + height * ray[2], ray[1]])


def _tiling(tex, level: int, centre: np.ndarray) -> np.ndarray:
    """(3, 3) world (x, z, 1) -> texel of Texture.tiled, a texture tiling the x, z plane repeated
    n x n times, at mip `level` (texel centres at (i + 0.5) texel on level 0, pyrDown's alignment
    below), shifted by whole tiles so that the camera is in the middle tile and its surroundings
    map inside the source: cv2 wraps much faster inside than outside."""
    t = tex.levels[level]
    n = tex.tiled[level].shape[0] // t.shape[0]
    f = 2.0**-level / tex.texel
    off = -0.5 * 2.0**-level
    u0, v0 = centre[0] * f + off, centre[2] * f + off
    du = (np.floor(u0 / t.shape[1]) - n // 2) * t.shape[1]
    dv = (np.floor(v0 / t.shape[0]) - n // 2) * t.shape[0]
    return np.array([[f, 0.0, off - du], [0.0, f, off - dv], [0.0, 0.0, 1.0]])


def _draw_ground(scene: Scene, ray: np.ndarray, centre: np.ndarray, first: int, img, inv_depth, motion=None) -> None:
    """The ground from row `first` down. The pixel -> ground point map is a homography (H), so
    the world-fixed tables and textures (road coordinates, grass, light) are each one
    cv2.warpPerspective per band of rows; only the road texture, which lives in road coordinates,
    needs a per-pixel remap."""
    g = scene.ground
    height = g.height - centre[1]
    H = _ground_to_world(ray, centre, height)
    # Inverse depth r_y(p) / height, affine in the pixel; the row's constant part in float64 (near
    # the horizon it is a difference of nearly equal terms).
    rows_c = ((ray[1, 1] * np.arange(first, HEIGHT) + ray[1, 2]) / height).astype(np.float32)[:, None]
    w = np.float32(ray[1, 0] / height) * _XS + rows_c
    # Where the ray meets the ground ahead (inverse depth > 0) and no quad was drawn: every quad
    # stands on or above the ground, so along a ray it comes before the ground (_views draws the
    # quads first, and the ground only where they left the z-buffer at 0).
    valid = cv2.bitwise_and(cv2.compare(w, 0.0, cv2.CMP_GT), cv2.compare(inv_depth[first:], 0.0, cv2.CMP_EQ))
    # Mip levels by row: on a level camera a row of ground pixels lies at one depth, where a pixel
    # spans z / f across and z^2 / (f h) along the view; their geometric mean picks the level.
    z_row = 1.0 / np.maximum(w[:, int(K[0, 2])].astype(np.float64), 1e-6)
    span = np.sqrt(z_row / K[0, 0] * z_row**2 / (K[0, 0] * height))
    if motion is not None:  # motion blur: the footprint grows by the blur along the motion (mean of a row)
        cols = np.array([0.0, K[0, 2], WIDTH - 1.0])  # the row's ends and middle
        x_n, y_n = np.meshgrid((cols - K[0, 2]) / K[0, 0], (np.arange(first, HEIGHT) - K[1, 2]) / K[1, 1])
        X = np.stack([x_n, y_n, np.ones_like(x_n)], axis=-1) * z_row[:, None, None]  # (rows, 3, 3) on the ground
        span *= np.sqrt(np.maximum(motion.blur_px(X).mean(axis=1), 1.0))
    keys = np.stack(
        [
            _level(span / g.strip.texel, len(g.strip.levels)),
            _level(span / g.terrain.texel, len(g.terrain.levels)),
            _level(span / g.overlay.texel, len(g.overlay.levels)),
        ],
        axis=1,
    )
    to_grid = np.array(
        [[1 / g.grid.step, 0, -g.grid.x0 / g.grid.step], [0, 1 / g.grid.step, -g.grid.z0 / g.grid.step], [0, 0, 1]]
    )
    rows = HEIGHT - first
    Hf = H @ np.array([[1.0, 0, 0], [0, 1, first], [0, 0, 1]])  # ground-row pixel -> world (x, z)
    # One channel at a time: cv2 warps two float channels several times slower than one each.
    s, d = (
        cv2.warpPerspective(
            table, to_grid @ Hf, (WIDTH, rows), flags=_WARP, borderMode=cv2.BORDER_CONSTANT, borderValue=far
        )
        for table, far in ((g.grid.s, 0.0), (g.grid.d, 1e4))
    )
    on_strip = cv2.inRange(d, g.profile.lo, g.profile.hi)
    su = _wrap(s * np.float32(1 / STRIP_TEXEL) - np.float32(0.5), STRIP_PERIOD / STRIP_TEXEL)  # level-0 texels
    sv = np.maximum((d - np.float32(g.profile.lo)) * np.float32(1 / STRIP_TEXEL) - np.float32(0.5), 0)
    grey = np.zeros((rows, WIDTH), np.uint8)
    light = np.zeros((rows, WIDTH), np.uint8)
    # Each texture in bands of rows of one mip level, and only over the rectangle where it shows.
    road_px = cv2.bitwise_and(on_strip, valid)
    grass_px = cv2.bitwise_and(cv2.bitwise_not(on_strip), valid)
    for (a, b), (c0, c1), lv in _bands(keys[:, 0], cv2.boundingRect(road_px)):
        strip = g.strip.levels[lv]
        f = np.float32(2.0**-lv)
        u, v = su[a:b, c0:c1] * f, np.minimum(sv[a:b, c0:c1] * f, np.float32(strip.shape[0] - 1))
        road = cv2.remap(strip, u, v, cv2.INTER_LINEAR, borderMode=cv2.BORDER_WRAP)
        cv2.copyTo(road, road_px[a:b, c0:c1], grey[a:b, c0:c1])
    for out, tex, col, where in ((grey, g.terrain, 1, grass_px), (light, g.overlay, 2, valid)):
        for (a, b), (c0, c1), lv in _bands(keys[:, col], cv2.boundingRect(where)):
            Hb = _tiling(tex, lv, centre) @ Hf @ np.array([[1.0, 0, c0], [0, 1, a], [0, 0, 1]])
            part = cv2.warpPerspective(tex.tiled[lv], Hb, (c1 - c0, b - a), flags=_WARP, borderMode=cv2.BORDER_WRAP)
            if out is grey:
                cv2.copyTo(part, where[a:b, c0:c1], out[a:b, c0:c1])
            else:
                out[a:b, c0:c1] = part
    cv2.copyTo(cv2.multiply(grey, light, scale=1 / 128), valid, img[first:])
    cv2.copyTo(w, valid, inv_depth[first:])


def _bands(levels: np.ndarray, rect: Sequence[int]):
    """((first, stop) rows, (first, stop) columns, level) of the runs of rows with one mip level
    (levels: per row) inside a rectangle (x, y, w, h), as cv2.boundingRect gives it."""
    x, y, w, h = rect
    if w == 0:
        return []
    lv = levels[y : y + h]
    starts = np.flatnonzero(np.diff(lv, prepend=-1))
    stops = np.append(starts[1:], h)
    return [((y + int(a), y + int(b)), (x, x + w), int(lv[a])) for a, b in zip(starts, stops, strict=True)]


def _wrap(x: np.ndarray, n: float) -> np.ndarray:
    """x mod n for float32 arrays (np.mod is an order of magnitude slower). cv2.remap needs it:
    it stores coordinates as int16, and wraps much faster inside the texture than outside."""
    y = x * np.float32(1 / n)
    np.floor(y, out=y)
    y *= np.float32(n)
    return np.subtract(x, y, out=y)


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


def _draw_quads(scene: Scene, q: Quads, R_c_w, t_c_w, centre, img, inv_depth, motion: Motion | None = None):
    """Draw the quads `q` into `img` and its z-buffer `inv_depth` (1/z, 0 for the sky), for a camera
    at world-to-camera rotation R_c_w, translation t_c_w and centre `centre` (world), in four steps:

    1. `_screen_extents`: which quads can show (in front of the near plane, facing the camera where
       one-sided), their pixel bounding boxes and on-screen areas (clipped at the near plane);
    2. the quads that show are ordered front to back, so that a hidden one costs one comparison;
    3. `_texel_maps`: per quad the mip level and the homography from its box's pixels to texels,
       and the four lines that bound it in the box;
    4. quads with large boxes one by one (`_draw_large`), the small ones all at once (`_draw_small`).
    """
    if not len(q):
        return
    # M = [R e1, R e2, R O + t] per quad: camera coordinates are M (a, b, 1).
    M = np.stack([q.e1 @ R_c_w.T, q.e2 @ R_c_w.T, q.origin @ R_c_w.T + t_c_w], axis=2)
    keep, z, (x0, y0, x1, y1), screen, visible_uv = _screen_extents(q, M, centre)
    idx = np.flatnonzero(keep)
    if not idx.size:
        return
    # Front to back, so that hidden quads are rejected by one comparison (1/z is affine in the
    # pixel, so its largest value on a quad is at a corner, or on the near plane where clipped).
    nearest = np.maximum(z[idx].min(axis=1), NEAR)
    order = np.argsort(nearest, kind="stable")
    idx, nearest = idx[order], nearest[order]
    box = np.stack([x0[idx], y0[idx], x1[idx], y1[idx]], axis=1).astype(int)
    levels, G, Gb, warp, lines = _texel_maps(scene, q, idx, M, box, screen[idx], visible_uv[idx], motion)
    # Quads with small boxes (far away, thin) cost more in Python than in pixels: they are drawn
    # together, pixel by pixel (_draw_small), after the large ones (a z-buffer does not mind the order).
    area = (box[:, 2] - box[:, 0]) * (box[:, 3] - box[:, 1])
    small = area <= SMALL_BOX
    large = ~small
    w_max = (1.0 / nearest).astype(np.float32)
    _draw_large(
        scene,
        q,
        idx[large],
        box[large],
        G.astype(np.float32)[large],
        warp[large],
        lines[large],
        levels[large],
        w_max[large],
        img,
        inv_depth,
    )
    if small.any():
        _draw_small(scene, q, idx[small], box[small], Gb[small], warp[small], levels[small], img, inv_depth)


def _screen_extents(q: Quads, M: np.ndarray, centre: np.ndarray):
    """Which quads may show and where: (N,) keep (in front of the near plane, facing the camera or
    two-sided, not edge-on, with a pixel box on screen), (N, 4) the corners' depths z, the pixel
    boxes (x0, y0, x1, y1) of the pixel centres they may cover (each (N,), stop exclusive), (N,) their
    on-screen areas in px and (N,) the fraction of their (a, b) square in front of the near plane."""
    normal = q.normal  # view-independent: computed once per set of quads
    side = np.einsum("nj,nj->n", q.origin - centre, normal)  # > 0: the camera sees the front
    front = side > 0
    edge_on = np.abs(side) <= 1e-6 * q.normal_length  # the camera in the plane: no area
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
    return keep, z, (x0, y0, x1, y1), screen, visible_uv


def _texel_maps(scene: Scene, q: Quads, idx, M, box, screen, visible_uv, motion: Motion | None):
    """For the quads `idx` (their boxes, on-screen areas and visible fractions): (n,) the mip level
    whose texels are about a pixel in size (or the pixel's motion during the exposure), (n, 3, 3) G:
    pixel -> (a/z, b/z, 1/z), Gb: the same from the box's pixels, warp: box pixel -> texel of the
    level (padded by PAD, Texture.padded: every quad pixel samples inside it), and (n, 4, 3) the
    four lines l(x, y) >= 0 (or > 0) in box pixels that bound the quad."""
    G = np.linalg.inv(K @ M[idx])  # pixel -> (a/z, b/z, 1/z)
    uv = q.uv[idx]
    du, dv = uv[:, 2] - uv[:, 0], uv[:, 3] - uv[:, 1]
    texels = np.abs(du * dv) * visible_uv / np.maximum(screen, 1e-9)
    if motion is not None:  # motion blur: a pixel sees `blur` pixels' worth of the surface along the motion
        texels *= np.maximum(motion.blur_px(M[idx] @ np.array([0.5, 0.5, 1.0])), 1.0)
    n_levels = scene.texture_levels[q.texture[idx]]
    levels = np.minimum(_level(np.sqrt(texels), 99), n_levels - 1)
    f = 2.0**-levels
    to_texel = np.zeros((len(idx), 3, 3))
    to_texel[:, 0, 0], to_texel[:, 0, 2] = du * f, uv[:, 0] * f + PAD
    to_texel[:, 1, 1], to_texel[:, 1, 2] = dv * f, uv[:, 1] * f + PAD
    to_texel[:, 2, 2] = 1
    shift = np.zeros((len(idx), 3, 3))
    shift[:, 0, 0] = shift[:, 1, 1] = shift[:, 2, 2] = 1
    shift[:, 0, 2], shift[:, 1, 2] = box[:, 0], box[:, 1]
    Gb = G @ shift  # bounding-box pixel -> (a/z, b/z, 1/z)
    warp = to_texel @ Gb  # bounding-box pixel -> texel of the chosen level
    # On the quad iff 0 <= a < 1 and 0 <= b < 1 where 1/z > 0 (which the depth test checks, the
    # z-buffer being >= 0). With 1/z > 0 these are four linear inequalities in the pixel,
    # l(x, y) = G_0 p >= 0, (G_2 - G_0) p > 0, G_1 p >= 0, (G_2 - G_1) p > 0: on each row an
    # interval of x, exactly the pixel centres inside the quad's outline.
    lines = np.stack([Gb[:, 0], Gb[:, 2] - Gb[:, 0], Gb[:, 1], Gb[:, 2] - Gb[:, 1]], axis=1)  # (n, 4, 3)
    return levels, G, Gb, warp, lines


def _draw_large(scene: Scene, q: Quads, idx, box, G32, warp, lines, levels, w_max, img, inv_depth) -> None:
    """Quads with large boxes, front to back, one warp each: a pixel of a quad's box is drawn where
    it is inside the outline (_row_spans of `lines`), nearer than the z-buffer (1/z from G32, float32,
    beats `inv_depth`) and, for cut-out textures, where alpha >= 128 (an opaque surface there; the
    sensor's optical blur then softens the outlines). A quad whose nearest 1/z (`w_max`) cannot beat
    any pixel of its box is skipped. Only the rectangle the quad shows in is textured."""
    cutout = scene.texture_alpha[q.texture[idx]]
    row_start, has_rows, first_row, last_row, span_lo, span_hi = _row_spans(lines, box)
    for k, i in enumerate(idx):
        ax, ay, bx, by = box[k]
        zbuf = inv_depth[ay:by, ax:bx]
        if w_max[k] <= zbuf.min():
            continue  # everything in its box is nearer: hidden
        if not has_rows[k]:
            continue
        first = int(first_row[k])
        r0, r1 = row_start[k] + first, row_start[k] + last_row[k] + 1
        lo, hi = span_lo[r0:r1, None], span_hi[r0:r1, None]
        g = G32[k]
        W = (g[2, 0] * _XS[ax:bx] + g[2, 2]) + g[2, 1] * _YS[ay + first : ay + first + len(lo)]  # 1/z
        zb = zbuf[first : first + len(lo)]
        mask = (_IX[: bx - ax] >= lo) & (_IX[: bx - ax] <= hi) & (W > zb)
        rx, ry, rw, rh = cv2.boundingRect(mask.view(np.uint8))
        if rw == 0:
            continue
        mask, W = mask[ry : ry + rh, rx : rx + rw].view(np.uint8), W[ry : ry + rh, rx : rx + rw]
        y0 = ay + first + ry
        x0 = ax + rx
        under = img[y0 : y0 + rh, x0 : x0 + rw]
        zb = inv_depth[y0 : y0 + rh, x0 : x0 + rw]
        grey, alpha = scene.textures[q.texture[i]].padded[levels[k]]
        sub = warp[k] @ np.array([[1.0, 0, rx], [0, 1, first + ry], [0, 0, 1]])
        # The padding wraps (walls, rails and barriers tile along u); outside it, only pixels off
        # the quad, which the mask drops.
        patch = cv2.warpPerspective(grey, sub, (rw, rh), flags=_WARP, borderMode=cv2.BORDER_CONSTANT)
        if cutout[k]:
            alpha = cv2.warpPerspective(alpha, sub, (rw, rh), flags=_WARP, borderMode=cv2.BORDER_CONSTANT)
            # (cv2.threshold, not cv2.compare with a number: that reads a 1x1 array as a scalar)
            mask = cv2.bitwise_and(mask, cv2.threshold(alpha, 127, 1, cv2.THRESH_BINARY)[1])
        if q.shade[i] != 1.0:
            patch = cv2.convertScaleAbs(patch, alpha=float(q.shade[i]))
        cv2.copyTo(patch, mask, under)
        cv2.copyTo(W, mask, zb)


def _draw_small(scene: Scene, q: Quads, idx, box, Gb, warp, levels, img, inv_depth) -> None:
    """Quads with small boxes, all at once and pixel by pixel: the same tests as the large ones
    (inside the outline, alpha >= 128 for cut-outs, nearer than the z-buffer), bilinear texels of
    the same mip levels; where several cover a pixel the nearest wins."""
    w, h = box[:, 2] - box[:, 0], box[:, 3] - box[:, 1]
    area = w * h
    owner = np.repeat(np.arange(len(idx)), area)
    local = np.arange(owner.size) - np.repeat(np.cumsum(area) - area, area)
    lx = (local % w[owner]).astype(np.float64)
    ly = (local // w[owner]).astype(np.float64)
    px = box[owner, 0] + lx.astype(np.int64)
    py = box[owner, 1] + ly.astype(np.int64)
    g = Gb[owner]  # (P, 3, 3)
    A = g[:, 0, 0] * lx + g[:, 0, 1] * ly + g[:, 0, 2]  # a / z
    B = g[:, 1, 0] * lx + g[:, 1, 1] * ly + g[:, 1, 2]  # b / z
    W = g[:, 2, 0] * lx + g[:, 2, 1] * ly + g[:, 2, 2]  # 1 / z
    # 0 <= a < 1, 0 <= b < 1 with 1/z > 0 (the z-buffer is >= 0); W in float32, as the large quads'.
    W32 = W.astype(np.float32)
    hit = (A >= 0) & (A < W) & (B >= 0) & (B < W) & (W32 > inv_depth[py, px])
    if not hit.any():
        return
    owner, px, py, W32, lx, ly = owner[hit], px[hit], py[hit], W32[hit], lx[hit], ly[hit]
    t = warp[owner]  # box pixel -> texel (homogeneous)
    tw = t[:, 2, 0] * lx + t[:, 2, 1] * ly + t[:, 2, 2]
    u = ((t[:, 0, 0] * lx + t[:, 0, 1] * ly + t[:, 0, 2]) / tw).astype(np.float32)
    v = ((t[:, 1, 0] * lx + t[:, 1, 1] * ly + t[:, 1, 2]) / tw).astype(np.float32)
    tex_id = q.texture[idx][owner]
    level = levels[owner]
    grey = np.empty(owner.size, np.float32)
    solid = np.ones(owner.size, bool)
    key = tex_id.astype(np.int64) * 64 + level
    order = np.argsort(key, kind="stable")
    bounds = np.flatnonzero(np.diff(key[order], prepend=-1))
    for a, b in zip(bounds, np.append(bounds[1:], order.size), strict=True):
        sel = order[a:b]
        tex_grey, tex_alpha = scene.textures[int(tex_id[sel[0]])].padded[int(level[sel[0]])]
        grey[sel] = _remap_points(tex_grey, u[sel], v[sel])
        if tex_alpha is not None:
            solid[sel] = _remap_points(tex_alpha, u[sel], v[sel]) >= 128
    value = np.clip(np.rint(grey * q.shade[idx][owner]), 0, 255)  # as cv2.convertScaleAbs: rounded, saturated
    pid = (py * WIDTH + px)[solid]
    W32, value, px, py = W32[solid], value[solid], px[solid], py[solid]
    first = np.lexsort((-W32, pid))  # per pixel the nearest first
    keep = first[np.flatnonzero(np.diff(pid[first], prepend=-1))]
    img[py[keep], px[keep]] = value[keep]
    inv_depth[py[keep], px[keep]] = W32[keep]


def _remap_points(src: np.ndarray, u: np.ndarray, v: np.ndarray, border: int = cv2.BORDER_CONSTANT) -> np.ndarray:
    """Bilinear texels of src at n points (u, v) float32: (n,) or (n, channels). cv2.remap wants
    maps under 32767 wide, so the points go in rows of at most 4096. (The renderer's sources are
    padded, Texture.padded: the border is never reached on a quad.)"""
    n = len(u)
    cols = min(n, 4096)
    rows = -(-n // cols)
    pad = rows * cols - n
    mu = np.pad(u, (0, pad)).reshape(rows, cols)
    mv = np.pad(v, (0, pad)).reshape(rows, cols)
    out = cv2.remap(src, mu, mv, cv2.INTER_LINEAR, borderMode=border)
    return out.reshape(rows * cols, *out.shape[2:])[:n]


def _row_spans(lines: np.ndarray, box: np.ndarray):
    """Per box row y, the pixel centres x with l(x, y) = a x + b y + c >= 0 for all four lines of
    each quad, (n, 4, 3) in box coordinates. Rows of all quads are laid end to end: returns (n,)
    the offset of each quad's first row, (n,) any row, (n,) its first and last such row, and
    (rows,) lowest and highest x (lowest > highest on rows without any)."""
    h, w = box[:, 3] - box[:, 1], box[:, 2] - box[:, 0]
    start = np.cumsum(h) - h
    owner = np.repeat(np.arange(len(lines)), h)
    y = (np.arange(owner.size) - start[owner]).astype(np.float64)
    L = lines[owner]  # (rows, 4, 3)
    a = L[:, :, 0]
    rest = L[:, :, 1] * y[:, None] + L[:, :, 2]  # l = a x + rest
    with np.errstate(divide="ignore", invalid="ignore"):
        bound = -rest / a  # x where l = 0
    lo = np.max(np.where(a > 0, bound, -np.inf), axis=1)
    hi = np.min(np.where(a < 0, bound, np.inf), axis=1)
    flat = np.any((a == 0) & (rest < 0), axis=1)  # a line parallel to the rows, the row outside it
    lo = np.maximum(np.ceil(lo), 0)
    hi = np.minimum(np.floor(hi), w[owner] - 1)
    ok = (lo <= hi) & ~flat
    has = np.add.reduceat(ok, start) > 0 if len(start) else np.zeros(0, bool)
    idx_ok = np.flatnonzero(ok)
    first = np.zeros(len(lines), np.int64)
    last = np.zeros(len(lines), np.int64)
    if idx_ok.size:
        q_ok = owner[idx_ok]
        first_pos = np.flatnonzero(np.diff(q_ok, prepend=-1))
        last_pos = np.append(first_pos[1:], idx_ok.size) - 1
        first[q_ok[first_pos]] = idx_ok[first_pos] - start[q_ok[first_pos]]
        last[q_ok[last_pos]] = idx_ok[last_pos] - start[q_ok[last_pos]]
    lo = np.where(ok, lo, 1).astype(np.int32)
    hi = np.where(ok, hi, 0).astype(np.int32)
    return start, has, first, last, lo, hi


def _views(scene: Scene, poses: dict[str, np.ndarray], quads: Quads | None, with_depth: bool, motion=None):
    """Render cameras that share one rotation (a rectified rig): {camera: image or (image, 1/z)}."""
    R_w_c = next(iter(poses.values()))[:3, :3]
    ray = R_w_c @ K_INV  # pixel (u, v, 1) -> world direction at unit camera depth
    # Rows with some sky (ray pointing up or level) and rows with some ground (ray pointing down).
    ends = np.array([0.0, WIDTH - 1.0])
    ry = ray[1, 0] * ends[None, :] + ray[1, 1] * np.arange(HEIGHT)[:, None] + ray[1, 2]
    sky_rows = np.flatnonzero(ry.min(axis=1) <= 0)
    ground_rows = np.flatnonzero(ry.max(axis=1) > 0)
    sky = _sky(scene, ray, int(sky_rows.max()) + 1) if sky_rows.size else None
    quads = scene.quads if quads is None else quads
    out = {}
    for cam, T_w_c in poses.items():
        centre = T_w_c[:3, 3]
        img = np.zeros((HEIGHT, WIDTH), np.uint8)
        inv_depth = np.zeros((HEIGHT, WIDTH), np.float32)
        if sky is not None:
            img[: len(sky)] = sky
        _draw_quads(scene, quads, R_w_c.T, -R_w_c.T @ centre, centre, img, inv_depth, motion)
        if ground_rows.size:  # after the quads: only the ground they leave uncovered is textured
            _draw_ground(scene, ray, centre, int(ground_rows.min()), img, inv_depth, motion)
        out[cam] = (img, inv_depth) if with_depth else img
    return out


def render_view(
    scene: Scene, T_w_c: np.ndarray, with_depth: bool = False, quads: Quads | None = None, motion: Motion | None = None
):
    """The grey image (HEIGHT, WIDTH) uint8 of a camera with intrinsics K at pose T_w_c (4, 4).

    with_depth: also return the inverse depth 1/z (HEIGHT, WIDTH) float32 of every pixel (0: sky).
    quads: what stands on the ground (default the scene's own; dataset.py adds the moving traffic).
    motion: the camera's motion during the exposure, for motion blur (None: a still frame).
    """
    return _views(scene, {"view": np.asarray(T_w_c, dtype=np.float64)}, quads, with_depth, motion)["view"]


def render_stereo(
    scene: Scene,
    T_w_c0: np.ndarray,
    cameras=("image_0", "image_1"),
    quads: Quads | None = None,
    with_depth: bool = False,
    motion: Motion | None = None,
) -> dict:
    """The images of the rig's cameras at the camera-0 pose T_w_c0: {camera: (HEIGHT, WIDTH) uint8}
    (or (image, inverse depth) with_depth). The cameras share the rotation, hence the sky."""
    T_w_c0 = np.asarray(T_w_c0, dtype=np.float64)
    return _views(scene, {cam: T_w_c0 @ T_c0_camera(cam) for cam in cameras}, quads, with_depth, motion)
