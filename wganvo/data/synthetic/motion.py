"""Car-like camera trajectories on a flat road, and the road's centre path.

World frame: camera 0 at frame 0 (as in KITTI the first pose is the identity), x right, y down,
z forward; the road is the plane y = +CAMERA_HEIGHT. The car drives along a planar path
(x(s), z(s)) parameterised by arc length s, with heading psi(s) (forward = (sin psi, 0, cos psi),
so psi grows in a right turn because x points right) and curvature kappa = dpsi/ds (> 0: right).

The path is a chain of straights, clothoid transitions (curvature ramps linearly, so steering is
smooth) and arcs. The speed along it respects a lateral-acceleration limit in turns, acceleration
and braking limits, and stops with a dwell; it is then smoothed in time so that acceleration is
continuous. The camera rides 1.65 m above the road with small pitch, roll and height oscillations
(suspension), pitching with longitudinal and rolling with lateral acceleration. At frame 0 pitch,
roll and the height offset are exactly zero, so the road is exactly the plane y = 1.65 of the world.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from wganvo.data.kitti import format_pose_rows
from wganvo.data.synthetic.rig import FRAME_RATE
from wganvo.geometry.se3 import from_kitti_rows

PATH_STEP = 0.05  # m between path samples
SIM_STEP = 0.01  # s between motion samples (FRAME_RATE divides into it)
ROAD_BEHIND = 60.0  # m of straight road before the start
ROAD_AHEAD = 250.0  # m of road past the last frame (what the last frames see)
MAX_SPEED = 25.0  # m/s (90 km/h)
MIN_LENGTH = 110.0  # m a sequence drives where it can: the KITTI metric's 100 m segments, a few starts


@dataclass(frozen=True)
class DrivingStyle:
    """How a sequence drives: speeds in m/s, accelerations in m/s^2, lengths in m, angles in degrees."""

    name: str
    cruise: tuple[float, float]
    lateral_accel: float  # limit in turns
    accel: float
    brake: float
    straight: tuple[float, float]  # straight runs between manoeuvres
    p_turn: float  # next manoeuvre is a sharp turn (else a gentle curve)
    turn_radius: tuple[float, float]
    turn_angle: tuple[float, float]
    curve_radius: tuple[float, float]
    curve_angle: tuple[float, float]
    p_stop: float  # a straight run ends in a stop
    dwell: tuple[float, float]  # s standing at a stop
    p_start_at_rest: float
    p_end_stop: float  # the sequence ends standing (a mid-sequence stop makes it too short to score)
    speed_variation: float  # relative amplitude of the slow change of cruise speed along the road
    min_mean_speed: float  # a trajectory slower on average is drawn again (sequences long enough to score)


URBAN = DrivingStyle(
    name="urban",
    cruise=(10.5, 14.5),
    lateral_accel=3.0,
    accel=2.2,
    brake=3.0,
    straight=(20.0, 70.0),
    p_turn=0.6,
    turn_radius=(12.0, 25.0),
    turn_angle=(65.0, 100.0),
    curve_radius=(60.0, 200.0),
    curve_angle=(15.0, 45.0),
    p_stop=0.3,
    dwell=(0.8, 2.0),
    p_start_at_rest=0.3,
    p_end_stop=0.4,
    speed_variation=0.1,
    min_mean_speed=9.0,
)
HIGHWAY = DrivingStyle(
    name="highway",
    cruise=(21.0, 24.5),
    lateral_accel=1.5,
    accel=0.8,
    brake=1.5,
    straight=(80.0, 250.0),
    p_turn=0.0,
    turn_radius=(400.0, 400.0),
    turn_angle=(0.0, 0.0),
    curve_radius=(400.0, 1200.0),
    curve_angle=(6.0, 20.0),
    p_stop=0.0,
    dwell=(0.0, 0.0),
    p_start_at_rest=0.0,
    p_end_stop=0.0,
    speed_variation=0.05,
    min_mean_speed=20.0,
)


@dataclass(frozen=True)
class RoadPath:
    """The camera's lane centre on the road plane, sampled every PATH_STEP metres of arc length."""

    s: np.ndarray  # (M,) arc length, m (negative before the start)
    xz: np.ndarray  # (M, 2) world x and z, m
    heading: np.ndarray  # (M,) psi, rad
    curvature: np.ndarray  # (M,) 1/m, > 0 turning right

    def at(self, s: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Position (..., 2) and heading (...) at arc lengths s (linear between samples)."""
        s = np.asarray(s, dtype=np.float64)
        x = np.interp(s, self.s, self.xz[:, 0])
        z = np.interp(s, self.s, self.xz[:, 1])
        return np.stack([x, z], axis=-1), np.interp(s, self.s, self.heading)

    def frame(self, s: np.ndarray, d: np.ndarray) -> np.ndarray:
        """Road coordinates -> world (x, z): the point d metres right of the path at arc length s."""
        xz, psi = self.at(s)
        right = np.stack([np.cos(psi), -np.sin(psi)], axis=-1)
        return xz + np.asarray(d)[..., None] * right


@dataclass(frozen=True)
class Trajectory:
    """Frame-sampled camera motion along a road path."""

    style: str  # 'urban' or 'highway'
    times: np.ndarray  # (N,) s, from 0 at FRAME_RATE
    poses: np.ndarray  # (N, 4, 4) T_w_c0, exactly as poses/XX.txt writes them (its 9 digits)
    arc: np.ndarray  # (N,) s of each frame along the path, m
    speed: np.ndarray  # (N,) m/s along the path
    path: RoadPath


# --------------------------------------------------------------------------------------------
# Path: straights, clothoids, arcs


def _plan_pieces(rng: np.random.Generator, style: DrivingStyle, length: float) -> tuple[list, list[float]]:
    """Pieces (length, kappa_start, kappa_end) totalling >= length, and the arc lengths of stops."""
    pieces: list[tuple[float, float, float]] = [(rng.uniform(15.0, 30.0), 0.0, 0.0)]  # start straight
    stops: list[float] = []
    total = pieces[0][0]
    while total < length:
        if rng.random() < style.p_turn:
            radius, angle = rng.uniform(*style.turn_radius), np.radians(rng.uniform(*style.turn_angle))
            if rng.random() < style.p_stop:
                stops.append(total - rng.uniform(2.0, 6.0))  # stop line before the corner
        else:
            radius, angle = rng.uniform(*style.curve_radius), np.radians(rng.uniform(*style.curve_angle))
        kappa = rng.choice([-1.0, 1.0]) / radius
        # Two clothoids of length lt turn by kappa * lt together; the arc between them does the rest.
        lt = min(rng.uniform(0.3, 0.5) * angle * radius, 40.0)
        la = angle * radius - lt
        pieces += [(lt, 0.0, kappa), (la, kappa, kappa), (lt, kappa, 0.0)]
        total += 2 * lt + la
        run = rng.uniform(*style.straight)
        if rng.random() < style.p_stop * 0.5:
            stops.append(total + run * rng.uniform(0.3, 0.8))  # a stop on a straight (traffic)
        pieces.append((run, 0.0, 0.0))
        total += run
    return pieces, stops


def _integrate_path(pieces: list[tuple[float, float, float]], behind: float) -> RoadPath:
    """Sample curvature, heading and position every PATH_STEP metres, from -behind on."""
    total = sum(p[0] for p in pieces)
    s = np.arange(0.0, total + PATH_STEP, PATH_STEP)
    edges = np.concatenate([[0.0], np.cumsum([p[0] for p in pieces])])
    kappa = np.zeros_like(s)
    for (length, k0, k1), start in zip(pieces, edges[:-1], strict=True):
        inside = (s >= start) & (s <= start + length)
        kappa[inside] = k0 + (k1 - k0) * (s[inside] - start) / max(length, 1e-9)
    psi = np.concatenate([[0.0], np.cumsum(0.5 * (kappa[1:] + kappa[:-1]) * PATH_STEP)])
    dx, dz = np.sin(psi), np.cos(psi)
    x = np.concatenate([[0.0], np.cumsum(0.5 * (dx[1:] + dx[:-1]) * PATH_STEP)])
    z = np.concatenate([[0.0], np.cumsum(0.5 * (dz[1:] + dz[:-1]) * PATH_STEP)])
    back = -np.arange(1, int(round(behind / PATH_STEP)) + 1)[::-1] * PATH_STEP
    return RoadPath(
        s=np.concatenate([back, s]),
        xz=np.concatenate([np.stack([np.zeros_like(back), back], axis=1), np.stack([x, z], axis=1)]),
        heading=np.concatenate([np.zeros_like(back), psi]),
        curvature=np.concatenate([np.zeros_like(back), kappa]),
    )


def _truncate(path: RoadPath, s_max: float) -> RoadPath:
    keep = path.s <= s_max
    return RoadPath(path.s[keep], path.xz[keep], path.heading[keep], path.curvature[keep])


# --------------------------------------------------------------------------------------------
# Speed along the path


def _speed_profile(path: RoadPath, style: DrivingStyle, cruise, v0: float, stops: list[float]):
    """Fastest speed (m/s) at every path sample s >= 0 under the cruise speed (a function of s), turn,
    acceleration and stop limits."""
    ahead = path.s >= 0
    s = path.s[ahead]
    turn = np.sqrt(style.lateral_accel / np.maximum(np.abs(path.curvature[ahead]), 1e-9))
    limit = np.minimum(np.minimum(cruise(s), MAX_SPEED), turn)
    stop_index = sorted({int(np.searchsorted(s, x)) for x in stops if 0 < x < s[-1]})
    limit[stop_index] = 0.0
    limit[0] = min(limit[0], v0)
    v = limit.tolist()
    up, down = 2 * style.accel * PATH_STEP, 2 * style.brake * PATH_STEP
    for i in range(1, len(v)):  # accelerate no harder than style.accel
        v[i] = min(v[i], math.sqrt(v[i - 1] ** 2 + up))
    for i in range(len(v) - 2, -1, -1):  # brake no harder than style.brake
        v[i] = min(v[i], math.sqrt(v[i + 1] ** 2 + down))
    return s, np.array(v), stop_index


def _arc_of_time(s: np.ndarray, v: np.ndarray, dwell_at: dict[int, float], t: np.ndarray) -> np.ndarray:
    """s(t): the car covers each path step at the mean speed of its ends and stands dwell_at[i] s at i."""
    dt = 2 * PATH_STEP / np.maximum(v[1:] + v[:-1], 1e-9)
    ts = np.concatenate([[0.0], np.cumsum(dt)])
    knots_t, knots_s = [], []
    shift = 0.0
    last = 0
    for i in sorted(dwell_at):
        knots_t.append(ts[last : i + 1] + shift)
        knots_s.append(s[last : i + 1])
        shift += dwell_at[i]
        last = i
    knots_t.append(ts[last:] + shift)
    knots_s.append(s[last:])
    return np.interp(t, np.concatenate(knots_t), np.concatenate(knots_s))


def _gaussian_smooth(x: np.ndarray, sigma: float) -> np.ndarray:
    """Gaussian filter (sigma in samples), edges held constant."""
    radius = int(4 * sigma) + 1
    k = np.exp(-0.5 * (np.arange(-radius, radius + 1) / sigma) ** 2)
    return np.convolve(np.pad(x, radius, mode="edge"), k / k.sum(), mode="valid")


# --------------------------------------------------------------------------------------------
# Poses


def _rot_x(a: np.ndarray) -> np.ndarray:
    c, s = np.cos(a), np.sin(a)
    R = np.zeros(a.shape + (3, 3))
    R[..., 0, 0] = 1
    R[..., 1, 1], R[..., 1, 2], R[..., 2, 1], R[..., 2, 2] = c, -s, s, c
    return R


def _rot_y(a: np.ndarray) -> np.ndarray:
    c, s = np.cos(a), np.sin(a)
    R = np.zeros(a.shape + (3, 3))
    R[..., 1, 1] = 1
    R[..., 0, 0], R[..., 0, 2], R[..., 2, 0], R[..., 2, 2] = c, s, -s, c
    return R


def _rot_z(a: np.ndarray) -> np.ndarray:
    c, s = np.cos(a), np.sin(a)
    R = np.zeros(a.shape + (3, 3))
    R[..., 2, 2] = 1
    R[..., 0, 0], R[..., 0, 1], R[..., 1, 0], R[..., 1, 1] = c, -s, s, c
    return R


def camera_rotation(heading: np.ndarray, pitch: np.ndarray, roll: np.ndarray) -> np.ndarray:
    """R_w_c = R_y(heading) R_x(pitch) R_z(roll): (...) x 3 -> (..., 3, 3).

    pitch > 0 looks up (camera z tilts towards -y), roll > 0 lowers the right side.
    """
    return _rot_y(np.asarray(heading)) @ _rot_x(np.asarray(pitch)) @ _rot_z(np.asarray(roll))


def round_trip_poses(poses: np.ndarray) -> np.ndarray:
    """The poses exactly as a KITTI pose file stores them (9 significant digits)."""
    text = format_pose_rows(poses)
    rows = np.array(text.split(), dtype=np.float64).reshape(-1, 12)
    return from_kitti_rows(rows)


def make_trajectory(rng: np.random.Generator, frames: int, style: DrivingStyle, attempts: int = 20) -> Trajectory:
    """A car-like trajectory of `frames` frames at FRAME_RATE, and the road it drives on.

    Draws until the mean speed reaches style.min_mean_speed and the path MIN_LENGTH where the
    style's speeds can reach it (stops and sharp turns are slow), so that sequences are long
    enough for the KITTI metric's 100 m segments; after `attempts` draws, the longest one.
    """
    if frames < 1:
        raise ValueError(f"frames must be >= 1, got {frames}")
    duration = (frames - 1) / FRAME_RATE
    needed = max(style.min_mean_speed * duration, min(MIN_LENGTH, 0.75 * style.cruise[1] * duration))
    best = None
    for _ in range(attempts):
        tr = _draw_trajectory(rng, frames, style)
        length = float(tr.arc[-1])
        if best is None or length > float(best.arc[-1]):
            best = tr
        if length >= needed:
            return tr
    assert best is not None, "at least one attempt"
    return best


def _draw_trajectory(rng: np.random.Generator, frames: int, style: DrivingStyle) -> Trajectory:
    duration = (frames - 1) / FRAME_RATE
    base = rng.uniform(*style.cruise)
    waves = [
        (rng.uniform(150.0, 300.0), rng.uniform(0, 2 * np.pi)),
        (rng.uniform(60.0, 120.0), rng.uniform(0, 2 * np.pi)),
    ]

    def cruise(s: np.ndarray) -> np.ndarray:  # the driver's speed varies a little along the road
        wave = 0.6 * np.sin(2 * np.pi * s / waves[0][0] + waves[0][1]) + 0.4 * np.sin(
            2 * np.pi * s / waves[1][0] + waves[1][1]
        )
        return base * (1 + style.speed_variation * wave)

    at_rest = rng.random() < style.p_start_at_rest
    plan_length = 25.0 * duration + ROAD_AHEAD + 50.0  # enough at any speed up to 25 m/s
    pieces, stops = _plan_pieces(rng, style, plan_length)
    if rng.random() < style.p_end_stop:  # pull up at the end (a light, a junction): a short stop
        stops.append(base * duration * rng.uniform(0.8, 0.95))
    path = _integrate_path(pieces, ROAD_BEHIND)
    s_grid, v_grid, stop_index = _speed_profile(path, style, cruise, 0.0 if at_rest else MAX_SPEED, stops)
    dwell = {i: rng.uniform(*style.dwell) for i in stop_index}
    if at_rest:
        dwell[0] = rng.uniform(0.8, 2.0)

    # Speed in time, smoothed so that acceleration (and with it pitch) is continuous.
    steps = int(round(duration / SIM_STEP))
    pad = 200  # samples before t = 0 and after the end, so the smoothing sees no edge
    t = (np.arange(-pad, steps + pad + 1)) * SIM_STEP
    s_raw = _arc_of_time(s_grid, v_grid, dwell, np.maximum(t, 0.0))
    s_raw = np.where(t < 0, t * v_grid[0], s_raw)
    v = _gaussian_smooth(np.gradient(s_raw, SIM_STEP), sigma=0.3 / SIM_STEP)
    s_t = np.concatenate([[0.0], np.cumsum(0.5 * (v[1:] + v[:-1]) * SIM_STEP)])
    s_t -= s_t[pad]  # s = 0 at t = 0
    a = _gaussian_smooth(np.gradient(v, SIM_STEP), sigma=0.2 / SIM_STEP)
    lateral = v**2 * np.interp(s_t, path.s, path.curvature)
    lateral = _gaussian_smooth(lateral, sigma=0.2 / SIM_STEP)

    # Suspension: sines that start at zero, plus pitch from braking and roll from cornering.
    tt = t[pad : pad + steps + 1]
    sl = slice(pad, pad + steps + 1)
    pitch = sum(rng.uniform(0.05, 0.25) * np.sin(2 * np.pi * rng.uniform(0.6, 2.2) * tt) for _ in range(2)) * (
        np.pi / 180
    )
    pitch = pitch + 0.004 * (a[sl] - a[pad])  # nose up when accelerating (0.23 deg per m/s^2)
    roll = rng.uniform(0.05, 0.2) * np.pi / 180 * np.sin(2 * np.pi * rng.uniform(0.5, 1.5) * tt)
    roll = roll - 0.003 * (lateral[sl] - lateral[pad])  # body rolls out of the turn
    bounce = rng.uniform(0.003, 0.012) * np.sin(2 * np.pi * rng.uniform(1.0, 2.5) * tt)

    every = int(round(1.0 / (FRAME_RATE * SIM_STEP)))
    idx = np.arange(0, steps + 1, every)
    arc = s_t[sl][idx]
    xz, psi = path.at(arc)
    poses = np.zeros((frames, 4, 4))
    poses[:, :3, :3] = camera_rotation(psi, pitch[idx], roll[idx])
    poses[:, 0, 3] = xz[:, 0]
    poses[:, 1, 3] = -bounce[idx]  # y is down: a higher camera has a smaller y
    poses[:, 2, 3] = xz[:, 1]
    poses[:, 3, 3] = 1.0
    poses[0] = np.eye(4)  # exactly: every term above is zero at t = 0
    return Trajectory(
        style=style.name,
        times=np.arange(frames) / FRAME_RATE,
        poses=round_trip_poses(poses),
        arc=arc,
        speed=v[sl][idx],
        path=_truncate(path, float(arc[-1]) + ROAD_AHEAD),
    )
