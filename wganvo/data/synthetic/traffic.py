"""Traffic: vehicles that move through the world, so that it is not static (as KITTI is not).

Every vehicle is a textured box (flanks, ends, roof) riding on the road: at frame k it stands at
arc length s[v, k] of the camera's road path and offset d[v, k] from it (road coordinates, road.py),
heading along the path (or against it). Three kinds, as a drive through town shows them:

- oncoming cars in the lanes to the left (and the far carriageway of a motorway), any speed;
- cars ahead in the camera's direction: in town one may lead in the camera's own lane, always at
  least MIN_GAP metres ahead of the camera; on a motorway cars in the other lanes, faster or slower;
- parked cars pulling out: a car of a parking lane that, at some frame, steers into the lane beside
  it over PULL_OUT seconds and drives off, ahead of the camera (right) or towards it (left).

Only the images see them: the camera's poses are planned before any vehicle and are exactly the
poses rendered from, so moving vehicles are outliers to a static-world method, as in real data.
`Traffic.quads(k)` gives the boxes of frame k, in the layout of the scene's static quads.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from wganvo.data.synthetic.motion import Trajectory
from wganvo.data.synthetic.rig import CAMERA_HEIGHT, FRAME_RATE
from wganvo.data.synthetic.road import RoadProfile
from wganvo.data.synthetic.scene import Quads

MIN_GAP = 12.0  # m: a vehicle in the camera's lane is at least this far ahead of the camera
PULL_OUT = 3.0  # s to steer from the parking lane into the traffic lane
LENGTH, WIDTH, HEIGHT = 4.2, 1.76, 1.45  # m, a car (the parked cars' size)
CAR_SIDE_TEXELS = (420, 145)  # materials.car_side at 0.01 m
CAR_END_TEXELS = (176, 145)  # materials.car_end


@dataclass(frozen=True)
class CarTextures:
    """Texture indices of the cars' surfaces (into Scene.textures)."""

    sides: tuple[int, ...]
    ends: tuple[int, ...]
    top: int


@dataclass(frozen=True)
class Traffic:
    """V vehicles over N frames, in road coordinates of the scene's path."""

    s: np.ndarray  # (V, N) arc length of the box centre, m
    d: np.ndarray  # (V, N) offset right of the path, m
    yaw: np.ndarray  # (V, N) heading relative to the path's: 0 along s, pi against it
    side: np.ndarray  # (V,) texture of the flanks
    end: np.ndarray  # (V,) texture of the front and back
    top: int
    shade: np.ndarray  # (V,) brightness of the paint
    sun: np.ndarray  # (2,) horizontal direction to the sun in (x, z), as Layout's
    path: object  # motion.RoadPath

    def __len__(self) -> int:
        return len(self.s)

    def quads(self, frame: int) -> Quads:
        """The boxes of every vehicle on the road at `frame` (5 quads each: 4 one-sided flanks, a roof)."""
        s, d, yaw = self.s[:, frame], self.d[:, frame], self.yaw[:, frame]
        on = (s > self.path.s[0] + LENGTH) & (s < self.path.s[-1] - LENGTH)
        s, d, yaw, side, end, shade = s[on], d[on], yaw[on], self.side[on], self.end[on], self.shade[on]
        n = len(s)
        if not n:
            return _empty()
        centre = self.path.frame(s, d)  # (n, 2) world x, z
        psi = self.path.at(s)[1] + yaw
        fwd = np.stack([np.sin(psi), np.cos(psi)], axis=1)
        right = np.stack([np.cos(psi), -np.sin(psi)], axis=1)
        hl, hw = LENGTH / 2, WIDTH / 2
        # Corners front-right, front-left, back-left, back-right (seen from above); the flanks run
        # between consecutive corners, drawn from outside (one-sided), as Layout.box draws them.
        signs = np.array([(1, 1), (1, -1), (-1, -1), (-1, 1)], float)
        corner = centre[:, None] + signs[None, :, :1] * hl * fwd[:, None] + signs[None, :, 1:] * hw * right[:, None]
        p, q = corner, np.roll(corner, -1, axis=1)  # (n, 4, 2) edges
        e1 = q - p  # e1 x e2 (e2 down) points into the box: the outside is the front
        top_y = CAMERA_HEIGHT - HEIGHT
        origin = np.stack([p[..., 0], np.full((n, 4), top_y), p[..., 1]], axis=2)
        e1_3 = np.stack([e1[..., 0], np.zeros((n, 4)), e1[..., 1]], axis=2)
        e2_3 = np.broadcast_to(np.array([0.0, HEIGHT, 0.0]), (n, 4, 3))
        outward = np.stack([e1[..., 1], -e1[..., 0]], axis=2)  # horizontal normal of each flank
        outward /= np.linalg.norm(outward, axis=2, keepdims=True)
        lit = np.maximum(outward @ self.sun, 0.0)
        flank_shade = shade[:, None] * (0.4 + 0.85 * lit)  # as Layout.add
        is_end = np.array([True, False, True, False])
        tex = np.where(is_end[None, :], end[:, None], side[:, None])
        width = np.where(is_end, CAR_END_TEXELS[0], CAR_SIDE_TEXELS[0]).astype(float)
        uv = np.zeros((n, 4, 4))
        uv[..., 2] = width[None, :]
        uv[..., 3] = CAR_SIDE_TEXELS[1]
        # The roof, seen from above: e1 along the car, e2 across to its right (e1 x e2 points down).
        roof_o = centre - hl * fwd - hw * right
        roof = (
            np.stack([roof_o[:, 0], np.full(n, top_y), roof_o[:, 1]], axis=1),
            np.stack([fwd[:, 0], np.zeros(n), fwd[:, 1]], axis=1) * LENGTH,
            np.stack([right[:, 0], np.zeros(n), right[:, 1]], axis=1) * WIDTH,
        )
        return Quads(
            origin=np.concatenate([origin.reshape(-1, 3), roof[0]]),
            e1=np.concatenate([e1_3.reshape(-1, 3), roof[1]]),
            e2=np.concatenate([e2_3.reshape(-1, 3), roof[2]]),
            texture=np.concatenate([tex.reshape(-1), np.full(n, self.top)]).astype(np.int32),
            uv=np.concatenate([uv.reshape(-1, 4), np.tile([0.0, 0.0, 210.0, 88.0], (n, 1))]),
            shade=np.concatenate([flank_shade.reshape(-1), shade * 1.1]).astype(np.float32),
            one_sided=np.ones(5 * n, bool),
        )


def _empty() -> Quads:
    z = np.zeros((0, 3))
    return Quads(z, z, z, np.zeros(0, np.int32), np.zeros((0, 4)), np.zeros(0, np.float32), np.zeros(0, bool))


def _smoothstep(x: np.ndarray) -> np.ndarray:
    x = np.clip(x, 0.0, 1.0)
    return x * x * (3 - 2 * x)


def plan_traffic(
    rng: np.random.Generator,
    trajectory: Trajectory,
    profile: RoadProfile,
    parked: list[tuple[float, float, int, float]],
    cars: CarTextures,
    sun: np.ndarray,
    density: float,
) -> tuple[Traffic, list[tuple[float, float, int, float]]]:
    """Vehicles for a sequence, and the parked cars (s, d, car, paint) that stay parked (car: an
    index into cars.sides and cars.ends).

    density scales how many vehicles there are (1: as calibrated; 0: none, every parked car stays)."""
    t = trajectory.times
    cam = trajectory.arc  # (N,) the camera's arc length at each frame
    n = len(t)
    s_rows, d_rows, yaw_rows, side, end, shade = [], [], [], [], [], []
    highway = trajectory.style == "highway"
    lo, hi = float(trajectory.path.s[0]), float(trajectory.path.s[-1])

    def add(s: np.ndarray, d: np.ndarray, yaw: float) -> None:
        s_rows.append(s)
        d_rows.append(np.broadcast_to(d, (n,)).astype(float))
        yaw_rows.append(np.full(n, yaw))
        k = int(rng.integers(len(cars.sides)))
        side.append(cars.sides[k])
        end.append(cars.ends[k])
        shade.append(rng.uniform(0.6, 1.25))

    for d_lane, direction in profile.lanes:
        ours = abs(d_lane) < 0.5
        if direction < 0:  # oncoming: spread over the road, one every `spacing` m on average
            spacing = (90.0 if highway else 70.0) / max(density, 1e-9)
            speeds = (22.0, 30.0) if highway else (7.0, 13.0)
        elif ours and not highway:  # a car leading in the camera's own lane, now and then
            spacing = 0.0
        else:  # the motorway's other lanes: cars faster and slower than the camera
            spacing = 160.0 / max(density, 1e-9)
            speeds = (18.0, 30.0)
        if ours:
            if highway or rng.random() >= 0.3 * density:
                continue
            v = rng.uniform(8.0, 13.0)
            s0 = float(np.max(cam - v * t)) + rng.uniform(MIN_GAP + 8.0, 50.0)  # always ahead
            add(s0 + v * t, np.full(n, d_lane), 0.0)
            continue
        if density <= 0:
            continue
        span_lo, span_hi = lo - 200.0, hi + 200.0  # vehicles enter the road's extent from beyond it
        starts = span_lo + np.cumsum(rng.exponential(spacing, int((span_hi - span_lo) / spacing * 2) + 4))
        for s0 in starts[starts < span_hi]:
            v = rng.uniform(*speeds) * direction
            add(s0 + v * t, np.full(n, d_lane), 0.0 if direction > 0 else np.pi)
    # Parked cars pulling out: into the camera's lane ahead of it (right), or the oncoming lane (left).
    stay = []
    oncoming = [d for d, direction in profile.lanes if direction < 0]
    for s_car, d_car, k, paint in parked:
        if rng.random() >= 0.12 * density:
            stay.append((s_car, d_car, k, paint))
            continue
        t0 = rng.uniform(0.0, max(t[-1] - PULL_OUT, 0.0))  # in the sequence, with time to steer out
        ramp = _smoothstep((t - t0) / PULL_OUT)
        run = np.maximum(t - t0, 0.0)
        v_max, accel = rng.uniform(9.0, 13.0), 2.0
        dist = np.where(run < v_max / accel, 0.5 * accel * run**2, v_max * run - v_max**2 / (2 * accel))
        if d_car > 0:
            s, d, yaw = s_car + dist, d_car + (0.0 - d_car) * ramp, 0.0
            if np.any((s - cam < MIN_GAP) & (t >= t0 - 1.0) & (s - cam > -LENGTH - 2.0)):
                stay.append((s_car, d_car, k, paint))  # it would pull out into the camera: it stays
                continue
        elif oncoming:
            s, d, yaw = s_car - dist, d_car + (oncoming[0] - d_car) * ramp, np.pi
        else:
            stay.append((s_car, d_car, k, paint))
            continue
        # Steering: the box turns with the lateral motion (d changes at most a few metres).
        d_rate = np.gradient(d, 1.0 / FRAME_RATE)
        speed = np.maximum(np.abs(np.gradient(s, 1.0 / FRAME_RATE)), 0.5)
        s_rows.append(s)
        d_rows.append(d)
        yaw_rows.append(yaw + np.sign(np.cos(yaw)) * np.arctan2(d_rate, speed) * (t >= t0))
        side.append(cars.sides[k])
        end.append(cars.ends[k])
        shade.append(paint)
    traffic = Traffic(
        s=np.array(s_rows).reshape(-1, n),
        d=np.array(d_rows).reshape(-1, n),
        yaw=np.array(yaw_rows).reshape(-1, n),
        side=np.array(side, np.int32),
        end=np.array(end, np.int32),
        top=cars.top,
        shade=np.array(shade, np.float32),
        sun=np.asarray(sun, float),
        path=trajectory.path,
    )
    return traffic, stay
