"""Placing structure along the road: vertical panels, boxes and trees as quads of a Scene.

Positions are given in road coordinates (s along the path, d to its right, heights above the
road) and turned into world quads. Each structure is kept only if no part of the road comes
closer to its footprint than designed (the road coordinates' |d| there), so nothing stands on the
road after a sharp turn or where the road comes back near itself.
"""

from __future__ import annotations

import math

import numpy as np

from wganvo.data.synthetic import textures as tx
from wganvo.data.synthetic.motion import RoadPath
from wganvo.data.synthetic.rig import CAMERA_HEIGHT
from wganvo.data.synthetic.road import RoadGrid, RoadProfile
from wganvo.data.synthetic.scene import Quads

PANEL = 6.0  # m, longest vertical panel along the road


class Layout:
    """Collects quads and textures while structures are placed along the road."""

    def __init__(self, rng: np.random.Generator, path: RoadPath, grid: RoadGrid, profile: RoadProfile):
        self.rng, self.path, self.grid, self.profile = rng, path, grid, profile
        self.textures: list[tx.Texture] = []
        self.rows: list[tuple] = []
        self.parked: list[tuple[float, float, int, float]] = []  # (s, d, car, paint) of parked cars
        sun = rng.uniform(0, 2 * np.pi)
        self.sun = np.array([np.cos(sun), np.sin(sun)])  # horizontal direction to the sun in (x, z)

    def texture(self, image: np.ndarray, texel: float, wrap: str = "") -> int:
        self.textures.append(tx.make_texture(image, texel, wrap=wrap))
        return len(self.textures) - 1

    def xz(self, s, d) -> np.ndarray:
        return self.path.frame(np.asarray(s, float), np.asarray(d, float))

    def clear(self, s, d) -> bool:
        """No part of the road is nearer to these footprint points than their design offset d."""
        s, d = np.broadcast_arrays(np.asarray(s, float), np.asarray(d, float))
        got = self.grid.lookup(self.xz(s, d))[..., 1]
        return bool(np.all(np.sign(d) * got >= np.abs(d) - 0.25))

    def add(
        self,
        p: np.ndarray,
        q: np.ndarray,
        h0: float,
        h1: float,
        tex: int,
        uv,
        away: np.ndarray,
        one_sided: bool = False,
        shade: float = 1.0,
    ) -> None:
        """A vertical quad from ground point p to q (x, z), heights h0..h1, its back towards `away`'s
        side: e1 x e2 points towards `away` (a direction in x, z)."""
        e1 = q - p
        n = np.array([-e1[1], e1[0]])  # horizontal part of e1 x e2 for e2 pointing down
        u0, v0, u1, v1 = uv
        if n @ away < 0:  # seen from the other side: flip so that the texture reads left to right
            p, q, e1, n = q, p, -e1, -n
        lit = -n / (np.linalg.norm(n) + 1e-12) @ self.sun
        origin = np.array([p[0], CAMERA_HEIGHT - h1, p[1]])
        self.rows.append(
            (
                origin,
                np.array([e1[0], 0.0, e1[1]]),
                np.array([0.0, h1 - h0, 0.0]),
                tex,
                (u0, v0, u1, v1),
                shade * (0.4 + 0.85 * max(lit, 0.0)),  # skylight, and sunlight on walls facing the sun
                one_sided,
            )
        )

    def add_flat(self, origin: np.ndarray, e1: np.ndarray, e2: np.ndarray, tex: int, uv, shade=1.1) -> None:
        self.rows.append((origin, e1, e2, tex, uv, shade, True))

    def quads(self) -> Quads:
        cols = list(zip(*self.rows, strict=True))
        return Quads(
            origin=np.array(cols[0], float),
            e1=np.array(cols[1], float),
            e2=np.array(cols[2], float),
            texture=np.array(cols[3], np.int32),
            uv=np.array(cols[4], float),
            shade=np.array(cols[5], np.float32),
            one_sided=np.array(cols[6], bool),
        )

    # ---- structures ----------------------------------------------------------------------

    def panels(
        self,
        s0: float,
        s1: float,
        d: float,
        h0: float,
        h1: float,
        tex: int,
        v: tuple[float, float],
        u_start: float,
        texel: float,
        shade: float = 1.0,
    ) -> int:
        """A run of vertical panels along the road at offset d; returns how many were kept."""
        s0, s1 = max(s0, float(self.path.s[0])), min(s1, float(self.path.s[-1]))  # the road's extent
        if s1 - s0 < 0.5:
            return 0
        n = max(1, math.ceil((s1 - s0) / PANEL))
        ss = np.linspace(s0, s1, n + 1)
        pts = self.xz(ss, np.full_like(ss, d))
        length = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(pts, axis=0), axis=1))])
        if d > 0:  # seen from the road on the right, s runs right to left
            length = length[-1] - length
        kept = 0
        for i in range(n):
            if not self.clear([ss[i], 0.5 * (ss[i] + ss[i + 1]), ss[i + 1]], [d, d, d]):
                continue
            _, psi = self.path.at(ss[i])
            away = np.sign(d) * np.array([np.cos(psi), -np.sin(psi)])
            ua, ub = u_start + length[i] / texel, u_start + length[i + 1] / texel
            lo, hi = (ua, ub) if d < 0 else (ub, ua)
            width = self.textures[tex].shape[1]
            shift = np.floor(min(lo, hi) / width) * width  # tiling textures: u wraps, so start in [0, w)
            lo, hi = lo - shift, hi - shift
            self.add(pts[i], pts[i + 1], h0, h1, tex, (lo, v[0], hi, v[1]), away, shade=shade)
            kept += 1
        return kept

    def box(
        self,
        s: float,
        d: float,
        half: tuple[float, float],
        h0: float,
        h1: float,
        tex: int,
        uv_w: float,
        v: tuple[float, float],
        shade: float = 1.0,
        top: int | None = None,
        end: int | None = None,
        end_w: float = 0.0,
    ) -> bool:
        """A box standing on the road plane (length 2 half[0] along the road, width 2 half[1]);
        `end` (uv width end_w): another texture for its two ends."""
        (cx, cz), psi = self.path.frame(np.array(s), np.array(d)), float(self.path.at(s)[1])
        t = np.array([np.sin(psi), np.cos(psi)])
        r = np.array([np.cos(psi), -np.sin(psi)])
        c = np.array([cx, cz])
        quad = [c + a * half[0] * t + b * half[1] * r for a, b in ((1, 1), (1, -1), (-1, -1), (-1, 1))]
        if not self.clear([s - half[0], s + half[0], s], [d - half[1], d + half[1], d]):
            return False
        for i in range(4):
            p, q = quad[i], quad[(i + 1) % 4]
            mid = 0.5 * (p + q)
            t_i, w_i = (end, end_w) if end is not None and i % 2 == 0 else (tex, uv_w)  # i = 0, 2: the ends
            self.add(p, q, h0, h1, t_i, (0.0, v[0], w_i, v[1]), c - mid, one_sided=True, shade=shade)
        if top is not None:  # a roof, seen from above: e1 along the road, e2 across to the right
            o = c - half[0] * t - half[1] * r
            origin = np.array([o[0], CAMERA_HEIGHT - h1, o[1]])
            e1 = np.array([t[0], 0, t[1]]) * 2 * half[0]  # e1 x e2 points down: seen from above
            e2 = np.array([r[0], 0, r[1]]) * 2 * half[1]
            h, w = self.textures[top].shape
            self.add_flat(origin, e1, e2, top, (0.0, 0.0, w, h), shade=shade * 1.1)
        return True

    def tree(self, s: float, d: float, crown: int, bark: int, size: float) -> bool:
        """A trunk (a box) and a crown of two crossed alpha quads, `size` metres across."""
        bottom = self.rng.uniform(1.9, 3.0)
        xz = self.xz(s, d)
        if not self.clear([s - size / 2, s + size / 2, s, s], [d, d, d - size / 2, d + size / 2]):
            return False
        reach = abs(d) - size / 2  # how near the crown comes to the camera's path
        if reach < 0.9:
            return False
        if reach < 2.0:  # overhanging the road: high enough to drive under
            bottom = max(bottom, 2.7)
        r = self.rng.uniform(0.1, 0.2)
        self.box(s, d, (r, r), 0.0, bottom + size * 0.3, bark, 32, (0, 320))
        a = self.rng.uniform(0, np.pi)
        shade = self.rng.uniform(0.85, 1.15)
        h, w = self.textures[crown].shape
        for ang in (a, a + np.pi / 2):
            e = 0.5 * size * np.array([np.cos(ang), np.sin(ang)])
            self.add(xz - e, xz + e, bottom, bottom + size * 1.05, crown, (0, 0, w, h), e[::-1] * [1, -1], shade=shade)
        return True
