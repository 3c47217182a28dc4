"""A tiny ray-cast world of textured planes, written in the KITTI layout, for the evaluation tests.

A corridor: the ground (y = +1.65 m below the camera, y down), two walls at x = -6 m and x = +7 m,
and a far wall at z = 400 m, each with a smooth multi-scale random texture, seen by a rectified
stereo pair (camera 1 at +baseline along camera 0's x axis). Every pixel is the exact pinhole
projection of the nearest plane along its ray, so feature VO can recover the motion.
Deliberately independent of `wganvo.data.synthetic`, so that the baselines are tested against a
renderer they do not share code with.
"""

from __future__ import annotations

from pathlib import Path

import cv2
import numpy as np

from wganvo.data.kitti import write_calib, write_poses, write_times
from wganvo.geometry.se3 import make_pose

TEXTURE_PX_PER_M = 24.0
CAMERA_HEIGHT = 1.65


def _texture(seed: int, size: int = 1024) -> np.ndarray:
    """A tileable float32 texture in [0, 255] with detail at several scales."""
    rng = np.random.default_rng(seed)
    out = np.zeros((size, size), np.float32)
    for sigma, weight in ((1.2, 0.9), (3.0, 1.0), (8.0, 0.8), (24.0, 0.6)):
        noise = rng.standard_normal((size, size)).astype(np.float32)
        pad = int(4 * sigma) + 1  # blur a wrapped copy so the tile stays seamless
        wrapped = np.pad(noise, pad, mode="wrap")
        blurred = cv2.GaussianBlur(wrapped, (0, 0), sigma)[pad:-pad, pad:-pad]
        out += weight * blurred / (blurred.std() + 1e-6)
    out = (out - out.mean()) / out.std()
    return np.clip(128 + 45 * out, 0, 255).astype(np.float32)


def intrinsics(width: int, height: int, f: float) -> np.ndarray:
    return np.array([[f, 0, (width - 1) / 2], [0, f, (height - 1) / 2], [0, 0, 1]], np.float64)


def render(T_w_c: np.ndarray, K: np.ndarray, size: tuple[int, int], textures: list[np.ndarray]) -> np.ndarray:
    """Render one grey frame (H, W) uint8 of the corridor seen from camera pose T_w_c."""
    W, H = size
    u, v = np.meshgrid(np.arange(W, dtype=np.float64), np.arange(H, dtype=np.float64))
    rays_c = np.stack([(u - K[0, 2]) / K[0, 0], (v - K[1, 2]) / K[1, 1], np.ones_like(u)], axis=-1)
    d = rays_c @ T_w_c[:3, :3].T  # (H, W, 3) ray directions in the world
    o = T_w_c[:3, 3]
    # planes: (axis, offset, texture coordinate axes, texels per metre)
    planes = [
        (1, CAMERA_HEIGHT, (0, 2), TEXTURE_PX_PER_M),
        (0, -6.0, (2, 1), TEXTURE_PX_PER_M),
        (0, 7.0, (2, 1), TEXTURE_PX_PER_M),
        (2, 400.0, (0, 1), 0.5),  # the far wall: coarse, so a pixel never spans many texels
    ]
    best = np.full((H, W), np.inf)
    value = np.full((H, W), 128.0, np.float32)
    for k, (axis, offset, (a, b), density) in enumerate(planes):
        with np.errstate(divide="ignore", invalid="ignore"):
            s = (offset - o[axis]) / d[..., axis]
        hit = (s > 0) & (s < best)
        if not hit.any():
            continue
        p = o + np.where(hit, s, 0.0)[..., None] * d
        tex = textures[k]
        n = tex.shape[0]
        mx = (p[..., a] * density % n).astype(np.float32)
        my = (p[..., b] * density % n).astype(np.float32)
        sample = cv2.remap(tex, mx, my, cv2.INTER_LINEAR, borderMode=cv2.BORDER_WRAP)
        if density == TEXTURE_PX_PER_M:  # fade far texture to its mean, where it would alias
            fade = np.clip((s - 35.0) / 25.0, 0, 1).astype(np.float32)
            sample = sample * (1 - fade) + 128 * fade
        value[hit] = sample[hit]
        best[hit] = s[hit]
    return np.clip(value, 0, 255).astype(np.uint8)


def trajectory(n: int, speed: float = 1.0, yaw_rate: float | np.ndarray = 0.0) -> np.ndarray:
    """(n, 4, 4) T_w_c: driving along +z at `speed` m/frame, turning by `yaw_rate` rad/frame
    (a number, or one rate per frame)."""
    rates = np.broadcast_to(np.asarray(yaw_rate, np.float64), (n,))
    poses = np.empty((n, 4, 4))
    x = z = heading = 0.0
    for i in range(n):
        c, s = np.cos(heading), np.sin(heading)
        R = np.array([[c, 0, s], [0, 1, 0], [-s, 0, c]])  # yaw about the camera's y axis
        poses[i] = make_pose(R, np.array([x, 0.0, z]))
        x += speed * s
        z += speed * c
        heading += rates[i]
    return poses


def s_curve(n: int, speed: float = 1.0, rate: float = 0.03) -> np.ndarray:
    """A left-then-right bend that stays inside the corridor."""
    q = n // 4
    rates = np.concatenate([np.full(q, rate), np.full(2 * q, -rate), np.full(n - 3 * q, rate)])
    return trajectory(n, speed, rates)


def write_sequence(
    root: Path,
    sequence: str,
    poses: np.ndarray,
    size: tuple[int, int] = (480, 160),
    f: float = 300.0,
    baseline: float = 0.54,
    seed: int = 0,
) -> None:
    """Write sequences/<seq>/{image_0,image_1,calib.txt,times.txt} and poses/<seq>.txt under root."""
    W, H = size
    K = intrinsics(W, H, f)
    textures = [_texture(seed * 10 + k) for k in range(4)]
    seq = root / "sequences" / sequence
    for cam in ("image_0", "image_1"):
        (seq / cam).mkdir(parents=True, exist_ok=True)
    right = make_pose(np.eye(3), np.array([baseline, 0.0, 0.0]))
    for i, T in enumerate(poses):
        cv2.imwrite(str(seq / "image_0" / f"{i:06d}.png"), render(T, K, size, textures))
        cv2.imwrite(str(seq / "image_1" / f"{i:06d}.png"), render(T @ right, K, size, textures))
    P0 = np.hstack([K, np.zeros((3, 1))])
    P1 = np.hstack([K, np.array([[-f * baseline], [0.0], [0.0]])])
    write_calib(seq / "calib.txt", {"P0": P0, "P1": P1, "P2": P0, "P3": P1, "Tr": np.eye(4)[:3]})
    write_times(seq / "times.txt", [0.1 * i for i in range(len(poses))])
    (root / "poses").mkdir(parents=True, exist_ok=True)
    write_poses(root / "poses" / f"{sequence}.txt", poses)
