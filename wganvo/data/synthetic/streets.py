"""The street types of the synthetic world, and the scene of a whole sequence.

Town: facades of several styles with end walls, gaps with walls, fences and hedges and buildings
set back behind them, street trees, lamp posts, signs and parked cars. Motorway: guard rail,
median barrier with lamp posts, delineator posts, noise barriers, tree lines, shrubs and sign
boards. Both: a ring of tall panels far away carrying hills and skyline, and the sky.
"""

from __future__ import annotations

import numpy as np

from wganvo.config import SyntheticConfig
from wganvo.data.synthetic import materials as mat
from wganvo.data.synthetic import textures as tx
from wganvo.data.synthetic.layout import Layout
from wganvo.data.synthetic.motion import Trajectory
from wganvo.data.synthetic.road import highway_profile, road_grid, strip_texture, urban_profile
from wganvo.data.synthetic.scene import Ground, Scene
from wganvo.data.synthetic.traffic import CarTextures, plan_traffic

FACADE_TEXEL = 0.025  # m


def _urban(lay: Layout, s_lo: float, s_hi: float, vegetation: float, cars: CarTextures) -> None:
    rng, prof = lay.rng, lay.profile
    styles = [mat.facade(rng, 40.0, 24.0, FACADE_TEXEL) for _ in range(5)]
    facade_tex = [lay.texture(img, FACADE_TEXEL) for img in styles]
    walls = [lay.texture(mat.wall(rng), 0.025, wrap="x"), lay.texture(mat.wall(rng), 0.025, wrap="x")]
    fence = lay.texture(mat.fence(rng), 0.02, wrap="x")
    hedge = lay.texture(mat.hedge(rng), 0.025, wrap="x")
    crowns = [lay.texture(mat.tree_crown(rng), 1.0) for _ in range(3)]
    bark = lay.texture(mat.bark(rng), 0.01)
    pole = lay.texture(mat.pole(rng), 0.015)
    signs = [lay.texture(mat.sign(rng), 0.01) for _ in range(3)]
    dense = rng.uniform(0.4, 0.9)  # town centre (1) to suburb
    fh, fw = styles[0].shape
    for side in (-1.0, 1.0):
        edge = abs(prof.roadside[0 if side < 0 else 1])
        s = s_lo + rng.uniform(0, 10)
        while s < s_hi:
            length = rng.uniform(8.0, 30.0)
            p_kind = np.array([dense, 0.9 - dense, 0.05, 0.15 * vegetation])
            kind = rng.choice(["building", "gap", "wall", "trees"], p=p_kind / p_kind.sum())
            if kind == "building":
                d = side * (edge + rng.uniform(0.3, 6.0) * (1.2 - dense))
                height = rng.uniform(5.0, 23.0) if rng.random() < dense else rng.uniform(5.0, 9.0)
                k = int(rng.integers(len(facade_tex)))
                u = rng.uniform(0, max(fw - (length + 14.0) / FACADE_TEXEL, 0))
                v = (fh - height / FACADE_TEXEL, fh)
                shade = rng.uniform(0.85, 1.15)
                if lay.panels(s, s + length, d, 0.0, height, facade_tex[k], v, u, FACADE_TEXEL, shade):
                    depth = side * rng.uniform(6.0, 14.0)
                    for se in (s, s + length):
                        if lay.clear([se, se], [d, d + depth]):
                            p, q = lay.xz(se, d), lay.xz(se, d + depth)
                            away = lay.xz(s + length / 2, d) - p  # the building's inside
                            uv = (u, v[0], u + abs(depth) / FACADE_TEXEL, v[1])
                            lay.add(p, q, 0.0, height, facade_tex[k], uv, away, shade=shade * 0.9)
            elif kind in ("gap", "wall"):
                d = side * (edge + rng.uniform(0.0, 0.6))
                p_which = np.array([0.3, 0.3, 0.25 + 0.3 * vegetation, 0.15])
                which = rng.choice(["wall", "fence", "hedge", "none"], p=p_which / p_which.sum())
                if kind == "wall" or which == "wall":
                    hw = rng.uniform(1.0, 2.6)
                    t = walls[int(rng.integers(2))]
                    th = lay.textures[t].shape[0]
                    lay.panels(s, s + length, d, 0.0, hw, t, (th - hw / 0.025, th), 0.0, 0.025)
                elif which in ("fence", "hedge"):
                    t = fence if which == "fence" else hedge
                    th, texel = lay.textures[t].shape[0], (0.02 if which == "fence" else 0.025)
                    hf = th * texel * rng.uniform(0.6, 1.0)  # squeezed a little: lower fences and hedges
                    lay.panels(s, s + length, d, 0.0, hf, t, (0, th), 0.0, texel)
                for st in np.arange(s + rng.uniform(1, 5), s + length - 1, rng.uniform(5, 9)):  # front gardens
                    if rng.random() < 0.5 * vegetation:
                        size = rng.uniform(3.0, 7.0)
                        lay.tree(
                            st,
                            side * (edge + rng.uniform(1.0, 3.0) + size / 2),
                            crowns[int(rng.integers(3))],
                            bark,
                            size,
                        )
                if rng.random() < 0.6:  # a building further back
                    db = side * (edge + rng.uniform(8.0, 25.0))
                    k = int(rng.integers(len(facade_tex)))
                    height = rng.uniform(6.0, 20.0)
                    u = rng.uniform(0, max(fw - length / FACADE_TEXEL, 0))
                    lay.panels(
                        s, s + length, db, 0.0, height, facade_tex[k], (fh - height / FACADE_TEXEL, fh), u, FACADE_TEXEL
                    )
            else:
                for st in np.arange(s + 2, s + length - 2, rng.uniform(5, 9)):
                    lay.tree(
                        st,
                        side * (edge + rng.uniform(2.0, 6.0)),
                        crowns[int(rng.integers(3))],
                        bark,
                        rng.uniform(3.5, 7.0),
                    )
            s += length
        # Street furniture on the pavement.
        kerb = abs(prof.kerb[0 if side < 0 else 1])
        for sp in np.arange(s_lo + rng.uniform(0, 20), s_hi, rng.uniform(22.0, 40.0)):
            lay.box(sp, side * (kerb + 0.6), (0.09, 0.09), 0.0, rng.uniform(5.5, 8.0), pole, 16, (0, 512))
        if rng.random() < min(0.9, 0.75 * vegetation) and edge - kerb > 1.7:  # an avenue of street trees
            for st in np.arange(s_lo + rng.uniform(0, 10), s_hi, rng.uniform(7.0, 12.0)):
                if rng.random() < 0.85:
                    lay.tree(
                        st,
                        side * (kerb + rng.uniform(0.8, min(1.6, edge - kerb - 0.6))),
                        crowns[int(rng.integers(3))],
                        bark,
                        rng.uniform(3.5, 6.5),
                    )
        for sg in np.arange(s_lo + rng.uniform(10, 60), s_hi, rng.uniform(50.0, 110.0)):
            d = side * (kerb + 0.4)
            if lay.box(sg, d, (0.04, 0.04), 0.0, 2.9, pole, 16, (0, 512)):
                t = signs[int(rng.integers(3))]
                p, q = lay.xz(sg, d - 0.35), lay.xz(sg, d + 0.35)
                lay.add(p, q, 2.1, 2.8, t, (0, 0, 64, 64), lay.xz(sg + 1, d) - lay.xz(sg, d))
    for d in prof.parking:  # parked cars (traffic.plan_traffic lets some of them pull out)
        for sc in np.arange(s_lo + rng.uniform(0, 6), s_hi, rng.uniform(5.5, 7.5)):
            if rng.random() < 0.7:
                lay.parked.append((float(sc), float(d), int(rng.integers(len(cars.sides))), rng.uniform(0.7, 1.2)))


def _car_textures(lay: Layout) -> CarTextures:
    """Three paints of car, each with its flank and its ends, and a roof."""
    sides, ends = [], []
    for _ in range(3):
        body = lay.rng.uniform(30, 210)
        sides.append(lay.texture(mat.car_side(lay.rng, body=body), 0.01))
        ends.append(lay.texture(mat.car_end(lay.rng, body), 0.01))
    return CarTextures(tuple(sides), tuple(ends), lay.texture(mat.car_top(lay.rng), 0.02))


def _park(lay: Layout, cars: CarTextures, parked) -> None:
    for sc, d, k, paint in parked:
        lay.box(
            sc,
            d,
            (2.1, 0.88),
            0.0,
            1.45,
            cars.sides[k],
            420,
            (0, 145),
            shade=paint,
            top=cars.top,
            end=cars.ends[k],
            end_w=176,
        )


def _highway(lay: Layout, s_lo: float, s_hi: float, vegetation: float, cars: CarTextures) -> None:
    rng, prof = lay.rng, lay.profile
    rail = lay.texture(mat.guard_rail(rng), 0.02, wrap="x")
    barrier = lay.texture(mat.barrier(rng, height_m=4.0), 0.025, wrap="x")
    median = lay.texture(mat.barrier(rng, height_m=1.0), 0.025, wrap="x")
    shrub = lay.texture(mat.hedge(rng), 0.025, wrap="x")
    crowns = [lay.texture(mat.tree_crown(rng), 1.0) for _ in range(3)]
    bark = lay.texture(mat.bark(rng), 0.01)
    pole = lay.texture(mat.pole(rng), 0.015)
    post = lay.texture(mat.delineator(rng), 0.01)
    boards = [lay.texture(mat.board(rng), 0.02) for _ in range(3)]
    right = prof.roadside[1]
    med = 0.5 * (prof.kerb[0] - 0.75 - 3.0 + prof.kerb[0] - 0.75)
    lay.panels(s_lo, s_hi, right + 0.5, 0.0, 0.8, rail, (0, 40), 0.0, 0.02)
    lay.panels(s_lo, s_hi, med, 0.0, 0.9, median, (40 - 0.9 / 0.025, 40), rng.uniform(0, 2000), 0.025)
    for sp in np.arange(s_lo + rng.uniform(0, 30), s_hi, rng.uniform(40.0, 60.0)):
        lay.box(sp, med, (0.12, 0.12), 0.0, 10.0, pole, 16, (0, 512))
    for sp in np.arange(s_lo + rng.uniform(0, 10), s_hi, rng.uniform(16.0, 25.0)):  # delineator posts
        lay.box(sp, right + 1.1, (0.06, 0.06), 0.0, 1.0, post, 16, (0, 100))
    for side, edge in ((1.0, right + 1.5), (-1.0, abs(prof.roadside[0]) + 1.0)):
        s = s_lo
        while s < s_hi:
            length = rng.uniform(40.0, 150.0)
            p_kind = np.array([0.5 * vegetation, 0.25, 0.25])
            kind = rng.choice(["trees", "barrier", "open"], p=p_kind / p_kind.sum())
            if kind == "trees":
                for st in np.arange(s, s + length, rng.uniform(4.0, 8.0)):
                    d = side * (edge + rng.uniform(4.0, 18.0))
                    lay.tree(st, d, crowns[int(rng.integers(3))], bark, rng.uniform(4.0, 8.0))
            elif kind == "barrier":
                h = rng.uniform(3.0, 4.0)
                lay.panels(
                    s,
                    s + length,
                    side * (edge + rng.uniform(1.0, 4.0)),
                    0.0,
                    h,
                    barrier,
                    (160 - h / 0.025, 160),
                    rng.uniform(0, 2000),
                    0.025,
                )
            else:
                for st in np.arange(s, s + length, rng.uniform(15.0, 40.0)):
                    lay.tree(
                        st,
                        side * (edge + rng.uniform(15.0, 40.0)),
                        crowns[int(rng.integers(3))],
                        bark,
                        rng.uniform(5.0, 9.0),
                    )
            if kind != "barrier":  # shrubs on the verge
                for sb in np.arange(s, s + length, rng.uniform(12.0, 30.0)):
                    lb = rng.uniform(3.0, 10.0)
                    hb = rng.uniform(0.8, 1.8)
                    lay.panels(
                        sb,
                        sb + lb,
                        side * (edge + rng.uniform(1.5, 4.0)),
                        0.0,
                        hb,
                        shrub,
                        (0, 80),
                        rng.uniform(0, 2000),
                        0.025,
                    )
            s += length
    for sg in np.arange(s_lo + rng.uniform(10, 40), s_hi, rng.uniform(50.0, 90.0)):  # sign boards
        d = right + 1.4
        if lay.box(sg, d, (0.05, 0.05), 0.0, 2.6, pole, 16, (0, 512)):
            p, q = lay.xz(sg, d - 1.0), lay.xz(sg, d + 1.0)
            lay.add(p, q, 1.6, 2.6, boards[int(rng.integers(3))], (0, 0, 192, 96), lay.xz(sg + 1, d) - lay.xz(sg, d))


def _ring(lay: Layout, urban: bool) -> None:
    """Distant hills and skyline on a ring of panels around the whole sequence."""
    rng = lay.rng
    centre = 0.5 * (lay.path.xz.min(axis=0) + lay.path.xz.max(axis=0))
    radius = float(np.max(np.linalg.norm(lay.path.xz - centre, axis=1))) + 150.0
    img = mat.skyline(rng, urban=urban)
    t = lay.texture(img, 1.0, wrap="x")
    h, w = img.shape[:2]
    height = rng.uniform(0.12, 0.2) * radius
    n = max(32, int(2 * np.pi * radius / 40.0))
    ang = np.linspace(0, 2 * np.pi, n + 1)
    pts = centre + radius * np.stack([np.sin(ang), np.cos(ang)], axis=1)
    for i in range(n):
        lay.add(
            pts[i],
            pts[i + 1],
            0.0,
            height,
            t,
            (ang[i] / (2 * np.pi) * w, 0, ang[i + 1] / (2 * np.pi) * w, h),
            0.5 * (pts[i] + pts[i + 1]) - centre,
        )


def build_scene(rng: np.random.Generator, trajectory: Trajectory, cfg: SyntheticConfig | None = None) -> Scene:
    """The world around a trajectory: road, roadside structure for its whole length, ring, sky.

    cfg: the world's switches (vegetation, shadows); the defaults of SyntheticConfig if None."""
    cfg = cfg or SyntheticConfig()
    path = trajectory.path
    highway = trajectory.style == "highway"
    profile = highway_profile(rng) if highway else urban_profile(rng)
    grid = road_grid(path)
    ground = Ground(
        grid=grid,
        profile=profile,
        strip=strip_texture(rng, profile),
        terrain=tx.make_texture(mat.terrain(rng), 0.04, wrap="xy"),
        overlay=tx.make_texture(
            mat.overlay(rng, shadows=cfg.shadows, cover=0.1 if highway else 0.45), 0.125, wrap="xy"
        ),
    )
    lay = Layout(rng, path, grid, profile)
    s_lo, s_hi = float(path.s[0]) + 5.0, float(path.s[-1]) - 5.0
    cars = _car_textures(lay)
    (_highway if highway else _urban)(lay, s_lo, s_hi, cfg.vegetation, cars)
    # Traffic draws from its own generator, so that the static world does not depend on it.
    traffic, parked = plan_traffic(
        np.random.default_rng(int(rng.integers(2**63))), trajectory, profile, lay.parked, cars, lay.sun, cfg.traffic
    )
    _park(lay, cars, parked)
    _ring(lay, urban=not highway)
    extent = 64.0
    return Scene(
        style=trajectory.style,
        ground=ground,
        sky=tx.make_texture(mat.sky(rng, 1024, extent), 2 * extent / 1024, levels=1),
        sky_extent=extent,
        textures=tuple(lay.textures),
        quads=lay.quads(),
        traffic=traffic,
    )
