"""The surfaces of the synthetic world, drawn procedurally: facades, walls, vegetation, road side,
vehicles, terrain, distant skyline and sky.

Textures carry structure at every scale: low-frequency tone and stains (what a 128x96 network input
still sees), mid-frequency windows, floors, boards, leaves and lettering, and texel-level grain
(what SIFT at full resolution locks on to). Long runs (walls, fences, rails, barriers) tile along
u. Each function returns a uint8 image, (h, w) grey or (h, w, 2) grey and alpha.
"""

from __future__ import annotations

import numpy as np

from wganvo.data.synthetic.textures import fractal, to_u8, value_noise

GRAIN: dict[float, float] = {1: 7.0, 2: 6.0, 4: 6.0, 16: 7.0, 64: 10.0, 256: 12.0}  # plaster/concrete: every scale


# --------------------------------------------------------------------------------------------
# Building facades


def _rect(img, top, bottom, left, right, value) -> None:
    t, b, lft, r = (int(round(v)) for v in (top, bottom, left, right))
    t, b = max(t, 0), min(b, img.shape[0])
    lft, r = max(lft, 0), min(r, img.shape[1])
    if t < b and lft < r:
        img[t:b, lft:r] = value


def bricks(rng, shape, texel: float, base: float, periodic: bool = False) -> np.ndarray:
    """Running-bond brickwork (about 24 x 7.5 cm bricks, light mortar): (h, w) float32 grey.

    periodic: whole bricks per row, so that the wall tiles along u."""
    h, w = shape
    length = 0.24 / texel
    if periodic:
        length = w / round(w / length)
    course = 0.075 / texel
    row = np.arange(h)[:, None] / course
    k = np.floor(row).astype(int)
    col = np.arange(w)[None, :] / length + 0.5 * (k % 2)
    j = np.floor(col).astype(int)
    n = int(round(w / length)) if periodic else j.max() + 1
    tone = rng.normal(0, 14, (k.max() + 2, n + 1)).astype(np.float32)
    img = base + tone[k, j % n if periodic else j]
    mortar = ((row - k) < 0.25) | ((col - j) < 0.08)
    return np.where(mortar, base + 35, img).astype(np.float32)


def facade(rng: np.random.Generator, width_m: float = 48.0, height_m: float = 24.0, texel: float = 0.025):
    """A building front, ground level at the bottom row: windows on floors, ledges, doors or shops."""
    h, w = int(height_m / texel), int(width_m / texel)
    base = rng.uniform(100, 220)  # plaster and paint, mostly light (KITTI's towns)
    kind = rng.choice(["plaster", "brick", "panels"], p=[0.5, 0.3, 0.2])
    if kind == "brick":
        img = bricks(rng, (h, w), texel, base * 0.8) + fractal(rng, (h, w), {64: 8, 256: 10})
    else:
        img = base + fractal(rng, (h, w), GRAIN)
        if kind == "panels":
            pw, ph = rng.uniform(2.0, 4.0) / texel, rng.uniform(1.2, 3.0) / texel
            joints = (np.arange(w)[None, :] % pw < 2) | (np.arange(h)[:, None] % ph < 2)
            img = np.where(joints, img - 45, img)
    img += 18 * value_noise(rng, (h, w), 400)  # stains, weathering

    def row(height: float) -> float:  # metres above ground -> texture row
        return h - height / texel

    ground_floor = rng.uniform(3.4, 4.6)
    floor = rng.uniform(2.8, 3.4)
    win_w, win_h = rng.uniform(0.9, 1.6), rng.uniform(1.2, 1.8)
    spacing = rng.uniform(win_w + 0.8, win_w + 2.4)
    frame_tone = rng.choice([base + 45, 215.0, 60.0])
    offset = rng.uniform(0, spacing)
    tops = [ground_floor + k * floor for k in range(int((height_m - ground_floor) / floor) + 1)]
    for bottom in tops:  # ledge between floors
        _rect(img, row(bottom + 0.12), row(bottom - 0.1), 0, w, base + rng.choice([-40, 40]))
    for bottom in tops[:-1]:
        sill = bottom + 0.85
        for x in np.arange(offset, width_m, spacing):
            if rng.random() < 0.04:
                continue  # a blind spot on the wall
            lft, r = x / texel, (x + win_w) / texel
            t, b = row(sill + win_h), row(sill)
            _rect(img, t - 4, b + 4, lft - 4, r + 4, frame_tone)
            ti, bi, li, ri = (int(round(v)) for v in (t, b, lft, r))
            if 0 <= ti < bi <= h and 0 <= li < ri <= w:
                shine = 30 * rng.random() * np.linspace(1, 0, bi - ti)[:, None]
                img[ti:bi, li:ri] = rng.uniform(25, 80) + shine + rng.normal(0, 4, (bi - ti, ri - li))
                if rng.random() < 0.5:  # mullion and transom
                    mid, third = (li + ri) // 2, ti + (bi - ti) // 3
                    img[ti:bi, mid - 2 : mid + 2] = frame_tone
                    img[third - 2 : third + 2, li:ri] = frame_tone
                if rng.random() < 0.3:  # blinds half down
                    drop = ti + int((bi - ti) * rng.uniform(0.2, 0.7))
                    img[ti:drop, li:ri] = rng.uniform(120, 220) + 25 * (np.arange(drop - ti) % 6 < 2)[:, None]
            _rect(img, b, b + 5, lft - 6, r + 6, base + 55)  # sill
    # Ground floor: shop windows under a sign band, or doors between windows.
    if rng.random() < 0.5:
        _rect(img, row(ground_floor - 0.2), row(ground_floor - 0.8), 0, w, rng.uniform(20, 230))
        for x in np.arange(rng.uniform(0, 3), width_m, rng.uniform(3.5, 6.0)):
            t, b = int(row(ground_floor - 1.0)), int(row(0.4))
            lft, r = int(x / texel), min(int((x + rng.uniform(2.2, 3.5)) / texel), w)
            if lft < r:  # dark glass with a reflection gradient and shapes inside
                shop = 35 + 25 * value_noise(rng, (b - t, r - lft), 30) + 20 * value_noise(rng, (b - t, r - lft), 4)
                img[t:b, lft:r] = shop + 40 * np.linspace(0, 1, r - lft)[None, :] ** 2
                _rect(img, t, b, lft, lft + 4, frame_tone)
            letters = rng.integers(3, 9)
            for i in range(letters):  # sign lettering: dark blocks on the band
                lx = (x + 0.3 + 0.3 * i) / texel
                _rect(img, row(ground_floor - 0.3), row(ground_floor - 0.7), lx, lx + 0.2 / texel, 235 - base)
    else:
        for x in np.arange(rng.uniform(0, 4), width_m, rng.uniform(6.0, 12.0)):
            _rect(img, row(2.3), row(0.0), x / texel, (x + 1.1) / texel, rng.uniform(20, 110))
            _rect(img, row(2.3), row(2.2), x / texel - 4, (x + 1.1) / texel + 4, frame_tone)
    if rng.random() < 0.6:  # a drainpipe
        x = rng.uniform(0, width_m) / texel
        _rect(img, 0, h, x, x + 3, base - 50)
    _rect(img, row(0.35), h, 0, w, base - 30)  # plinth
    return to_u8(img)


# --------------------------------------------------------------------------------------------
# Walls, fences, hedges, barriers: long runs, so they tile along u (TILE texels, noise cells dividing it)

TILE = 2000
GRAIN_TILE: dict[float, float] = {1: 7.0, 2: 6.0, 4: 6.0, 16: 7.0, 80: 10.0, 400: 12.0}


def wall(rng, height_m: float = 3.0, texel: float = 0.025) -> np.ndarray:
    """Brick or concrete garden wall with coping stones, tiling along u."""
    h, w = int(height_m / texel), TILE
    base = rng.uniform(90, 180)
    if rng.random() < 0.5:
        img = bricks(rng, (h, w), texel, base, periodic=True) + fractal(rng, (h, w), {80: 6, 400: 12}, True)
    else:
        img = base + fractal(rng, (h, w), GRAIN_TILE, periodic=True)
        step = w / round(w * texel / rng.uniform(2.0, 5.0))
        img = np.where(np.arange(w)[None, :] % step < 2.5, img - 40, img)
    img[: max(int(0.1 / texel), 1)] += 40  # coping stones
    return to_u8(img)


def fence(rng, height_m: float = 2.0, texel: float = 0.02) -> np.ndarray:
    """Wooden boards with gaps (alpha 0 in the gaps), tiling along u: (h, w, 2)."""
    h, w = int(height_m / texel), TILE
    n = round(w * texel / rng.uniform(0.11, 0.19))  # boards per tile
    pitch = w / n
    gap = rng.uniform(0.15, 0.3) * pitch
    x = np.arange(w)
    k = np.floor(x / pitch).astype(int)
    solid = (x - k * pitch) < pitch - gap
    tone = rng.uniform(70, 170) + rng.normal(0, 12, n)[k]
    grey = tone[None, :] + fractal(rng, (h, w), {1: 5, 4: 6, 16: 6}, True) + 20 * value_noise(rng, (h, w), 80, True)
    for rail in (0.25, height_m - 0.35):  # cross rails
        grey[int((height_m - rail - 0.05) / texel) : int((height_m - rail + 0.05) / texel)] -= 30
    alpha = np.broadcast_to(np.where(solid, 255, 0)[None, :], (h, w)).astype(np.uint8)
    return np.dstack([to_u8(grey), alpha])


def hedge(rng, height_m: float = 2.0, texel: float = 0.025) -> np.ndarray:
    """Clipped hedge with a ragged top, tiling along u: (h, w, 2)."""
    h, w = int(height_m / texel), TILE
    grey = rng.uniform(50, 90) + fractal(rng, (h, w), {1: 14, 2: 12, 8: 14, 40: 12}, True)
    top = 0.1 + 0.08 * value_noise(rng, (1, w), 40, True)[0] + 0.05 * value_noise(rng, (1, w), 8, True)[0]
    alpha = np.where(np.arange(h)[:, None] >= top[None, :] * h, 255, 0).astype(np.uint8)
    return np.dstack([to_u8(grey), alpha])


def guard_rail(rng, texel: float = 0.02) -> np.ndarray:
    """A W-beam rail 0.45-0.8 m above the road on posts every 2 m; 0.8 m tall, (h, w, 2), tiling."""
    h, w = int(0.8 / texel), TILE
    y = np.arange(h)[:, None] * texel  # metres below the top
    x = np.arange(w)[None, :] * texel
    beam = y < 0.35
    post = (x % 2.0) < 0.12
    grey = np.where(beam, 150 + 60 * np.cos(y / 0.35 * 4 * np.pi), 90.0) + fractal(rng, (h, w), {1: 6, 8: 8}, True)
    grey = grey + 15 * value_noise(rng, (h, w), 200, True)
    alpha = np.where(beam | post, 255, 0).astype(np.uint8)
    return np.dstack([to_u8(grey), np.broadcast_to(alpha, (h, w))])


def barrier(rng, height_m: float = 4.0, texel: float = 0.025) -> np.ndarray:
    """Concrete noise barrier or median wall: ribbed panels, each its own tone and stains, with
    joints, marks and graffiti; tiling along u."""
    h, w = int(height_m / texel), TILE
    x = np.arange(w)[None, :]
    ribs = 14 * np.sin(x / (w / round(w * texel / rng.uniform(0.15, 0.4))) * 2 * np.pi)
    pitch = w / round(w * texel / rng.uniform(3.0, 5.0))
    panel = np.floor(x / pitch).astype(int)
    grey = rng.uniform(110, 170) + rng.normal(0, 12, panel.max() + 1)[panel] + ribs
    grey = grey + fractal(rng, (h, w), GRAIN_TILE, True) + 15 * value_noise(rng, (h, w), 400, True)
    grey = np.where((x % pitch) < 2, grey - 50, grey)
    for _ in range(int(rng.integers(6, 14))):  # marks, patches and graffiti
        cx, cy = rng.uniform(0, w - 200), rng.uniform(0.1, 0.7) * h
        bw, bh = int(rng.uniform(20, 160)), int(rng.uniform(8, max(10, 0.5 * h)))
        blob = value_noise(rng, (bh, bw), rng.choice([3.0, 6.0])) > rng.uniform(-0.2, 0.3)
        t, lft = int(cy), int(cx)
        grey[t : t + bh, lft : lft + bw] = np.where(
            blob[: h - t], rng.uniform(20, 240), grey[t : t + bh, lft : lft + bw]
        )
    return to_u8(grey)


# --------------------------------------------------------------------------------------------
# Trees, poles, signs


def tree_crown(rng, size: int = 256) -> np.ndarray:
    """A leafy crown: clusters of leaves, a ragged outline, few holes, lit from above: (size, size, 2)."""
    yy, xx = np.mgrid[0:size, 0:size].astype(np.float32) / size - 0.5
    r = np.hypot(xx, yy * 1.1)
    angle = np.arctan2(yy, xx)
    edge = (
        0.42 + 0.05 * np.sin(angle * rng.integers(3, 7) + rng.uniform(0, 6)) + 0.04 * value_noise(rng, (size, size), 12)
    )
    clusters = value_noise(rng, (size, size), 10)
    leaves = value_noise(rng, (size, size), 3) + 0.6 * value_noise(rng, (size, size), 1)
    solid = (r < edge) & (leaves + clusters > -1.2 + 2.0 * np.clip(r / edge - 0.75, 0, 1))
    # Dark foliage with bright sunlit leaves: the strong local contrast that makes trees rich in features.
    lit = np.clip(leaves + 0.5 * clusters - 0.2 + 0.8 * (-yy - 0.3 * xx), 0, None)
    grey = rng.uniform(25, 60) + 14 * leaves + 18 * clusters + 70 * lit
    return np.dstack([to_u8(grey), np.where(solid, 255, 0).astype(np.uint8)])


def bark(rng, width: int = 32, height: int = 320) -> np.ndarray:
    grey = rng.uniform(50, 100) + fractal(rng, (height, width), {1: 8, 4: 10, 30: 10})
    streaks = 15 * value_noise(rng, (1, width), 3)
    return to_u8(grey + streaks)


def pole(rng, width: int = 16, height: int = 512) -> np.ndarray:
    grey = rng.uniform(90, 170) + fractal(rng, (height, width), {1: 4, 8: 5, 64: 8})
    for _ in range(rng.integers(1, 4)):  # stickers, bands, rust
        t = rng.integers(0, height - 40)
        grey[t : t + rng.integers(8, 40)] += rng.choice([-60.0, 60.0])
    return to_u8(grey)


def sign(rng, size: int = 64) -> np.ndarray:
    """A traffic sign face: a round or square plate, bright border, a dark symbol: (size, size, 2)."""
    yy, xx = np.mgrid[0:size, 0:size] / (size - 1) - 0.5
    round_ = rng.random() < 0.5
    r = np.hypot(xx, yy) if round_ else np.maximum(abs(xx), abs(yy))
    plate = r < 0.48
    grey = np.where(r > 0.38, rng.choice([60.0, 230.0]), rng.choice([200.0, 90.0]))
    symbol = (abs(xx + rng.uniform(-0.1, 0.1)) < 0.08) | (abs(yy - rng.uniform(-0.15, 0.15)) < 0.06)
    grey = np.where(symbol & (r < 0.3), 30.0, grey) + rng.normal(0, 4, (size, size))
    return np.dstack([to_u8(grey), np.where(plate, 255, 0).astype(np.uint8)])


def board(rng, w: int = 192, h: int = 96) -> np.ndarray:
    """A direction sign board: a border and lines of 'lettering' (blocks of varied width)."""
    bg, ink = (rng.uniform(40, 90), 225.0) if rng.random() < 0.6 else (225.0, 40.0)
    grey = np.full((h, w), bg, np.float32)
    grey[:4], grey[-4:], grey[:, :4], grey[:, -4:] = ink, ink, ink, ink
    for top in range(14, h - 18, 26):
        x = 14
        while x < w - 20:
            n = int(rng.integers(4, 14))
            grey[top : top + 14, x : x + n] = ink
            x += n + int(rng.integers(3, 12))
    return to_u8(grey + rng.normal(0, 3, (h, w)))


def delineator(rng, w: int = 16, h: int = 100) -> np.ndarray:
    """A roadside post, 1 m tall: white with a black band and a reflector."""
    grey = np.full((h, w), 215.0, np.float32)
    grey[5:25] = 30.0
    grey[10:20, 4:12] = 250.0
    grey[:4] = 60.0
    return to_u8(grey + fractal(rng, (h, w), {1: 4, 8: 6}) - 30 * np.linspace(0, 1, h)[:, None])


def car_side(rng, texel: float = 0.01, body: float | None = None) -> np.ndarray:
    """A car's flank, 4.2 x 1.45 m: body, windows with pillars, wheels."""
    h, w = int(1.45 / texel), int(4.2 / texel)
    y = (h - np.arange(h)[:, None]) * texel  # height above the road
    x = np.arange(w)[None, :] * texel
    body = rng.uniform(30, 210) if body is None else body
    grey = body + 20 * np.exp(-(((y - 0.85) / 0.04) ** 2)) + fractal(rng, (h, w), {1: 4, 6: 4, 60: 8})
    window = (y > 0.95) & (y < 1.32) & (x > 1.1) & (x < 3.5) & (abs(x - 2.3) > 0.05)
    grey = np.where(window, 45 + 40 * (y - 0.95) + fractal(rng, (h, w), {1: 3, 20: 10}), grey)
    grey = np.where(y > 1.35, body * 0.8, grey)  # roof line
    grey = np.where((y < 0.3) & ~window, 35.0, grey)  # sills and shadow under the car
    for cx in (0.75, 3.45):
        r = np.hypot(x - cx, y - 0.32)
        grey = np.where(r < 0.32, np.where(r < 0.2, 120 + 40 * np.cos(8 * np.arctan2(y - 0.32, x - cx)), 25), grey)
    grey = np.where((abs(x - 2.3) < 0.006) & (y > 0.3) & (y < 0.95), body - 50, grey)  # door gap
    return to_u8(grey)


def car_end(rng, body: float, texel: float = 0.01) -> np.ndarray:
    """A car's back (or front), 1.76 x 1.45 m: window, lights, number plate, bumper, shadow below."""
    h, w = int(1.45 / texel), int(1.76 / texel)
    y = (h - np.arange(h)[:, None]) * texel  # height above the road
    x = (np.arange(w)[None, :] + 0.5) * texel - 0.88  # from the middle
    grey = body + fractal(rng, (h, w), {1: 4, 6: 4, 40: 6})
    grey = np.where((y > 0.95) & (y < 1.33) & (abs(x) < 0.72 - 0.3 * (y - 0.95)), 40 + 50 * (y - 0.95), grey)
    for cx in (-0.68, 0.68):  # lights
        grey = np.where((abs(x - cx) < 0.14) & (abs(y - 0.82) < 0.07), rng.choice([35.0, 230.0]), grey)
    grey = np.where((abs(x) < 0.26) & (abs(y - 0.55) < 0.06), 225.0, grey)  # plate
    grey = np.where((abs(x) < 0.2) & (abs(y - 0.55) < 0.03) & (np.sin(x * 160) > 0), 30.0, grey)  # lettering
    grey = np.where((y > 0.3) & (y < 0.42), body * 0.5, grey)  # bumper
    grey = np.where(y < 0.3, np.where(abs(x) > 0.6, 25.0, 15.0), grey)  # wheels and the shadow beneath
    return to_u8(grey)


def car_top(rng, w: int = 210, h: int = 88) -> np.ndarray:
    """A parked car's roof seen from above (length along columns): roof, windscreens."""
    x = np.arange(w)[None, :] / w
    y = np.arange(h)[:, None] / h
    grey = np.full((h, w), rng.uniform(40, 200), np.float32) + fractal(rng, (h, w), {1: 3, 8: 5})
    glass = ((x > 0.22) & (x < 0.36)) | ((x > 0.78) & (x < 0.88))
    grey = np.where(glass & (abs(y - 0.5) < 0.42), 50.0, grey)
    return to_u8(grey)


# --------------------------------------------------------------------------------------------
# Ground, distance and sky


def terrain(rng, size: int = 1024) -> np.ndarray:
    """Grass and soil off the road, tiling: (size, size)."""
    g = fractal(rng, (size, size), {1: 12, 2: 10, 4: 8, 16: 10, 64: 12, 256: 14}, periodic=True)
    return to_u8(95 + g)


def overlay(rng, size: int = 1024, shadows: float = 0.45, cover: float = 0.35) -> np.ndarray:
    """World-fixed light on the ground, 128 = unchanged: gentle tone and blotchy tree shadows on
    about `cover` of it, `shadows` darker than the sunlit ground (hard-edged, as under a clear sky)."""
    tone = 0.1 * value_noise(rng, (size, size), 256, periodic=True)
    blot = value_noise(rng, (size, size), 32, periodic=True) + 0.4 * value_noise(rng, (size, size), 8, True)
    blot += 0.15 * value_noise(rng, (size, size), 2, True)  # leaf-sized holes in the shadows
    shadow = np.clip((blot - 0.7 + cover) * 8, 0, 1)
    gain = (1 + tone) * (1 - shadows * shadow)
    return to_u8(128 * gain)


def skyline(rng, width: int = 4096, height: int = 256, urban: bool = True) -> np.ndarray:
    """The distant background: hills with forest, and in towns roofs and towers: (h, w, 2), periodic."""
    x = np.arange(width)
    hills = 0.45 + 0.25 * value_noise(rng, (1, width), 512, periodic=True)[0]
    hills += 0.06 * value_noise(rng, (1, width), 32, periodic=True)[0]  # tree line
    top = hills * height
    grey = 85 + fractal(rng, (height, width), {2: 10, 8: 12, 64: 14}, periodic=True)
    if urban:
        for _ in range(rng.integers(20, 50)):
            lft, bw = rng.integers(0, width), rng.integers(10, 80)
            bh = rng.uniform(0.3, 0.9) * height
            idx = (x - lft) % width < bw
            top = np.where(idx, np.maximum(top, bh), top)
            rows = np.arange(height)[:, None] % int(rng.integers(8, 13)) < 5  # floors of windows
            cols = ((x[idx] - lft) % width)[None, :] % 4 < 2
            tone = rng.uniform(70, 150)
            grey[:, idx] = np.where(rows & cols, tone - 35, tone) + grey[:, idx] * 0.2
    alpha = np.where(np.arange(height)[::-1, None] < top[None, :], 255, 0).astype(np.uint8)
    return np.dstack([to_u8(grey), alpha])


def sky(rng, size: int = 1024, extent: float = 64.0) -> np.ndarray:
    """The sky on the plane one unit above the camera, (x, z) in [-extent, extent]^2: a haze
    gradient towards the horizon (large radius) and soft clouds."""
    c = (np.arange(size) + 0.5) / size * 2 * extent - extent
    r = np.hypot(c[None, :], c[:, None])
    elevation = np.arctan2(1.0, r)
    base = 246 - 70 * np.sin(elevation)  # bright haze: at the camera's gain (1.4) it saturates, as KITTI's
    clouds = np.clip(value_noise(rng, (size, size), 48) + 0.5 * value_noise(rng, (size, size), 16), 0, None)
    fade = np.clip(1.5 * np.sin(elevation) * 4, 0, 1)  # clouds thin out into the haze
    return to_u8(base + 45 * clouds * fade)
