"""The road surface: its cross-section, its texture in road coordinates, and road coordinates.

Road coordinates of a point on the ground are (s, d): s the arc length of the nearest point of the
camera's lane centre (motion.RoadPath), d the signed distance to it (> 0 to the right, as x). The
cross-section (`RoadProfile`: lanes, markings, kerbs, pavements, verges, in d) is the same all
along a sequence; the road texture is drawn in (s, d), tiling along s every `STRIP_PERIOD` metres.

`RoadGrid` tabulates (s, d) on a world (x, z) grid so that the renderer maps any ground point to
road coordinates with one bilinear lookup. The table is a fixed function of world position, so
whatever small error it has is painted on the world, not on a view: the geometry stays exact.
"""

from __future__ import annotations

import functools
from dataclasses import dataclass

import cv2
import numpy as np

from wganvo.data.synthetic import textures as tx
from wganvo.data.synthetic.motion import PATH_STEP, RoadPath

STRIP_TEXEL = 0.02  # m
STRIP_PERIOD = 36.0  # m: a multiple of every dash pattern below
_CELLS = (1, 2, 4, 10, 50, 300)  # noise cells, texels: they divide STRIP_PERIOD / STRIP_TEXEL = 1800


@dataclass(frozen=True)
class Marking:
    d: float  # centre, m
    width: float
    dash: float = 0.0  # 0: solid
    gap: float = 0.0


@dataclass(frozen=True)
class RoadProfile:
    """A cross-section: (d0, d1, material) bands covering [lo, hi], painted markings, and where the
    paved road ends and the roadside begins on each side."""

    bands: tuple[tuple[float, float, str], ...]
    markings: tuple[Marking, ...]
    kerb: tuple[float, float]  # d of the left and right road edges
    roadside: tuple[float, float]  # d where roadside structure may start, left (< 0) and right (> 0)
    parking: tuple[float, ...] = ()  # d of the centres of parking lanes
    lanes: tuple[tuple[float, int], ...] = ()  # traffic lanes: (d of the centre, +1 along s or -1 oncoming)

    @property
    def lo(self) -> float:
        return self.bands[0][0]

    @property
    def hi(self) -> float:
        return self.bands[-1][1]


def urban_profile(rng: np.random.Generator) -> RoadProfile:
    """A town street: the camera's lane, one or two lanes to its left, parking, kerbs, pavements."""
    lane = rng.uniform(3.0, 3.6)
    park_r = 2.2 if rng.random() < 0.4 else 0.0
    park_l = 2.2 if rng.random() < 0.3 else 0.0
    n_left = int(rng.integers(1, 3))
    right = lane / 2 + park_r
    left = -(lane / 2 + n_left * lane + park_l)
    kerb = rng.uniform(0.2, 0.3)
    walk_r, walk_l = rng.uniform(1.8, 4.0), rng.uniform(1.8, 4.0)
    verge_r, verge_l = rng.uniform(0.5, 6.0), rng.uniform(0.5, 6.0)
    paving = str(rng.choice(["tiles", "slabs"]))
    bands = (
        (left - kerb - walk_l - verge_l, left - kerb - walk_l, "grass"),
        (left - kerb - walk_l, left - kerb, paving),
        (left - kerb, left, "kerb"),
        (left, right, "asphalt"),
        (right, right + kerb, "kerb"),
        (right + kerb, right + kerb + walk_r, paving),
        (right + kerb + walk_r, right + kerb + walk_r + verge_r, "grass"),
    )
    centre = Marking(-lane / 2, 0.12, 3.0, 6.0) if rng.random() < 0.7 else Marking(-lane / 2, 0.12)
    markings = [centre]
    if n_left == 2:
        markings.append(Marking(-lane / 2 - lane, 0.12, 3.0, 6.0))
    if rng.random() < 0.5:
        markings += [Marking(lane / 2 + 0.1, 0.12), Marking(-lane / 2 - n_left * lane - 0.1, 0.12)]
    parking = tuple(d for d, on in ((right - 1.1, park_r), (left + 1.1, park_l)) if on)
    roadside = (left - kerb - walk_l, right + kerb + walk_r)
    lanes = ((0.0, 1),) + tuple((-k * lane, -1) for k in range(1, n_left + 1))
    return RoadProfile(bands, tuple(markings), (left, right), roadside, parking, lanes)


def highway_profile(rng: np.random.Generator) -> RoadProfile:
    """A motorway: three lanes each way, shoulders, a median with a barrier, grass verges."""
    lane = 3.75
    ours = int(rng.integers(0, 2))  # lanes to the camera's right
    right = lane / 2 + ours * lane
    left = -lane / 2 - (2 - ours) * lane
    med0, med1 = left - 0.75 - 3.0, left - 0.75
    far = med0 - 0.75 - 3 * lane
    bands = (
        (far - 2.5 - 12.0, far - 2.5, "grass"),
        (far - 2.5, med0, "asphalt"),
        (med0, med1, "grass"),
        (med1, right + 2.5, "asphalt"),
        (right + 2.5, right + 14.0, "grass"),
    )
    dash = dict(dash=6.0, gap=12.0)
    markings = [Marking(right, 0.25), Marking(left, 0.2), Marking(med0 - 0.75, 0.2), Marking(far, 0.25)]
    markings += [Marking(left + k * lane, 0.15, **dash) for k in (1, 2)]
    markings += [Marking(far + k * lane, 0.15, **dash) for k in (1, 2)]
    lanes = tuple((k * lane, 1) for k in range(ours - 2, ours + 1))
    lanes += tuple((med0 - 0.75 - lane / 2 - k * lane, -1) for k in range(3))
    return RoadProfile(bands, tuple(markings), (left, right), (far - 2.5, right + 2.5), (), lanes)


# --------------------------------------------------------------------------------------------
# The texture in road coordinates


def _material(rng, name: str, shape: tuple[int, int], pn) -> np.ndarray:
    """Grey of one material on a (rows, 1800) block, tiling along s; pn(cell) is periodic noise."""
    h, w = shape
    col = np.arange(w)[None, :] * STRIP_TEXEL
    row = np.arange(h)[:, None] * STRIP_TEXEL
    if name == "asphalt":
        return 88 + 9 * pn(1) + 6 * pn(2) + 5 * pn(4) + 6 * pn(50) + 9 * pn(300)
    if name == "kerb":
        joint = (col % 1.0) < 0.03
        return np.where(joint, 110, 170 + 6 * pn(1) + 6 * pn(4) - 25 * (row > 0.6 * h * STRIP_TEXEL))
    if name in ("tiles", "slabs"):
        size = rng.uniform(0.25, 0.4) if name == "tiles" else 1.0
        size = STRIP_PERIOD / round(STRIP_PERIOD / size)  # whole tiles per period
        ti, tj = np.floor(row / size).astype(int), np.floor(col / size).astype(int)
        tone = rng.normal(0, 12 if name == "tiles" else 7, (ti.max() + 1, tj.max() + 1))
        joint = ((row % size) < 0.025) | ((col % size) < 0.025)
        base = 150 + tone[ti, tj] + 6 * pn(1) + 5 * pn(4) + 8 * pn(300)
        return np.where(joint, base - 45, base)
    if name == "grass":
        return 90 + 13 * pn(1) + 11 * pn(2) + 10 * pn(10) + 12 * pn(50)
    raise ValueError(f"unknown road material {name!r}")


def strip_texture(rng: np.random.Generator, profile: RoadProfile) -> tx.Texture:
    """The road texture: rows are d from profile.lo (row 0) to profile.hi, columns s mod STRIP_PERIOD."""
    w = int(round(STRIP_PERIOD / STRIP_TEXEL))
    h = int(round((profile.hi - profile.lo) / STRIP_TEXEL))
    h += (-h) % 16  # whole mip levels
    noise = {c: tx.value_noise(rng, (h, w), c, periodic=True) for c in _CELLS}  # tiling along s
    img = np.zeros((h, w), np.float32)
    d = profile.lo + (np.arange(h) + 0.5) * STRIP_TEXEL
    for d0, d1, name in profile.bands:
        r = np.flatnonzero((d >= d0) & (d < d1))
        if r.size:
            img[r] = _material(rng, name, (r.size, w), lambda c, r=r: noise[c][r])
    img[d >= profile.bands[-1][1]] = img[np.flatnonzero(d < profile.bands[-1][1])[-1]]
    asphalt = np.zeros(h, bool)
    for d0, d1, name in profile.bands:
        asphalt |= (name == "asphalt") & (d >= d0) & (d < d1)
    # Cracks and repairs on the asphalt, drawn away from the tiling seam.
    canvas = np.zeros((h, w), np.uint8)
    for _ in range(int(rng.integers(40, 80))):
        p = np.array([rng.uniform(100, w - 100), rng.uniform(0, h)])
        pts = [p]
        for _ in range(int(rng.integers(4, 12))):
            p = np.clip(p + rng.normal(0, 25, 2), [10, 0], [w - 10, h - 1])
            pts.append(p)
        cv2.polylines(canvas, [np.int32(pts)], False, 255, int(rng.integers(1, 3)))
    patch = np.zeros((h, w), bool)
    for _ in range(int(rng.integers(4, 10))):
        x0, y0 = rng.uniform(50, w - 400), rng.uniform(0, h)
        patch[int(y0) : int(y0 + rng.uniform(40, 150)), int(x0) : int(x0 + rng.uniform(80, 350))] = True
    img = np.where(asphalt[:, None] & patch, img - 18, img)
    img = np.where(asphalt[:, None] & (canvas > 0), img - 45, img)
    # Paint: worn white lines.
    s = np.arange(w) * STRIP_TEXEL
    wear = noise[4] + 0.5 * noise[1]
    for m in profile.markings:
        r = np.abs(d - m.d) < m.width / 2
        on = np.ones(w, bool) if m.dash == 0 else (s % (m.dash + m.gap)) < m.dash
        paint = r[:, None] & on[None, :] & (wear > -1.2)
        img = np.where(paint, 205 + 10 * noise[1], img)
    return tx.make_texture(tx.to_u8(img), STRIP_TEXEL, wrap="x")


# --------------------------------------------------------------------------------------------
# Road coordinates on a world grid


@dataclass(frozen=True)
class RoadGrid:
    """(s, d) of the world ground points (x0 + j step, z0 + i step): sd[i, j] = (s, d), float32."""

    sd: np.ndarray  # (rows, cols, 2)
    x0: float
    z0: float
    step: float

    @functools.cached_property
    def s(self) -> np.ndarray:
        """(rows, cols) float32 s alone (the renderer warps one channel at a time: faster)."""
        return np.ascontiguousarray(self.sd[..., 0])

    @functools.cached_property
    def d(self) -> np.ndarray:
        """(rows, cols) float32 d alone."""
        return np.ascontiguousarray(self.sd[..., 1])

    def lookup(self, xz: np.ndarray) -> np.ndarray:
        """(..., 2) world x, z -> (..., 2) road coordinates s, d (bilinear; far outside: d = 1e4)."""
        xz = np.asarray(xz, dtype=np.float32)
        mx = ((xz[..., 0] - self.x0) / self.step).astype(np.float32).reshape(1, -1)
        my = ((xz[..., 1] - self.z0) / self.step).astype(np.float32).reshape(1, -1)
        out = cv2.remap(self.sd, mx, my, cv2.INTER_LINEAR, borderMode=cv2.BORDER_CONSTANT, borderValue=(0.0, 1e4, 0, 0))
        return out.reshape(xz.shape[:-1] + (2,))


def road_grid(path: RoadPath, margin: float = 150.0, step: float = 0.5) -> RoadGrid:
    """Tabulate road coordinates around the path: the nearest path sample (a distance transform on
    samples step / 2 apart), one Newton step onto its tangent to the nearest sample (PATH_STEP
    apart; from a start that close one step is enough), then the foot point on that tangent."""
    lo = path.xz.min(axis=0) - margin
    hi = path.xz.max(axis=0) + margin
    cols, rows = (np.ceil((hi - lo) / step).astype(int) + 1).tolist()
    sub = slice(None, None, max(1, int(round(step / 2 / PATH_STEP))))
    cells = np.rint((path.xz[sub] - lo) / step).astype(int)
    src = np.ones((rows, cols), np.uint8)
    src[cells[:, 1], cells[:, 0]] = 0
    _, labels = cv2.distanceTransformWithLabels(src, cv2.DIST_L2, 5, labelType=cv2.DIST_LABEL_PIXEL)
    index_of_label = np.zeros(labels.max() + 1, np.int64)
    index_of_label[labels[cells[:, 1], cells[:, 0]]] = np.arange(len(path.s))[sub]
    k = index_of_label[labels]
    # Newton steps onto the tangent, in float32 (the table is float32) with the path's sines and
    # cosines looked up rather than evaluated per cell.
    f32 = np.float32
    px, pz, ps = (a.astype(f32) for a in (path.xz[:, 0], path.xz[:, 1], path.s))
    sin_h, cos_h = np.sin(path.heading).astype(f32), np.cos(path.heading).astype(f32)
    gx = (lo[0] + np.arange(cols)[None, :] * step).astype(f32)
    gz = (lo[1] + np.arange(rows)[:, None] * step).astype(f32)
    inv_step, s_first = f32(1 / PATH_STEP), f32(path.s[0])
    s = ps[k] + (gx - px[k]) * sin_h[k] + (gz - pz[k]) * cos_h[k]
    k = np.clip(np.rint((s - s_first) * inv_step), 0, len(path.s) - 1).astype(np.int32)
    dx, dz = gx - px[k], gz - pz[k]
    sk, ck = sin_h[k], cos_h[k]
    s = ps[k] + dx * sk + dz * ck
    d = dx * ck - dz * sk
    return RoadGrid(np.dstack([s, d]), float(lo[0]), float(lo[1]), step)
