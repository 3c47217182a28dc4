"""A tiny, learnable world of frames and points tables for the training tests.

Each sequence is a drive with varying speed and yaw rate; frame k is the 96x128 window of a large
random texture at an offset that follows the pose (x with the accumulated yaw, y with the distance
driven), so the motion between two frames is visible in them and a critic can learn it. Not a
camera model: only a cheap, deterministic stand-in with the real file formats.
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

import numpy as np

from wganvo.data.frames import write_frames
from wganvo.data.mirror import mirror_table
from wganvo.data.points import write_points
from wganvo.geometry.mirror import mirror_points
from wganvo.geometry.se3 import accumulate, make_pose

H, W = 96, 128
K = np.array([[100.0, 0.0, 63.5], [0.0, 100.0, 47.5], [0.0, 0.0, 1.0]])


def _yaw(a: float) -> np.ndarray:
    c, s = np.cos(a), np.sin(a)
    return np.array([[c, 0.0, s], [0.0, 1.0, 0.0], [-s, 0.0, c]])


def drive(n: int, rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(poses (n, 4, 4), speeds (n-1,) m/frame, yaw rates (n-1,) rad/frame) of a random drive."""
    speed = np.clip(1.0 + 0.4 * np.cumsum(rng.normal(0, 0.15, n - 1)), 0.3, 2.0)
    yaw = np.clip(np.cumsum(rng.normal(0, 0.004, n - 1)), -0.03, 0.03)
    rel = np.stack([make_pose(_yaw(a), np.array([0.0, 0.0, v])) for v, a in zip(speed, yaw, strict=True)])
    return accumulate(rel), speed, yaw


def frames_of(speed: np.ndarray, yaw: np.ndarray, rng: np.random.Generator) -> np.ndarray:
    """(n, 96, 128) uint8 windows of a random texture that move with the drive."""
    import cv2

    # Blobs a few pixels across: shifts of a few pixels between frames are plain to see.
    noise = rng.normal(0.0, 1.0, size=(H * 3, W * 8)).astype(np.float32)
    smooth = cv2.GaussianBlur(noise, (0, 0), 3.0)
    tex = np.clip(128 + smooth / smooth.std() * 50, 0, 255).astype(np.uint8)
    x = np.concatenate([[0.0], np.cumsum(yaw * 400.0)]) + W * 3.5
    y = np.concatenate([[0.0], np.cumsum(speed * 12.0)]) % (H * 2)
    xi, yi = np.round(x).astype(int), np.round(y).astype(int)
    return np.stack([tex[b : b + H, a : a + W] for a, b in zip(xi, yi, strict=True)])


def points_of(n: int, rng: np.random.Generator, per_frame: int = 20) -> list[np.ndarray]:
    """Random points in front of each camera, a varying number per frame (some frames none)."""
    out = []
    for k in range(n):
        m = 0 if k % 7 == 3 else int(rng.integers(per_frame // 2, per_frame + 1))
        p = np.stack([rng.uniform(-8, 8, m), rng.uniform(-2, 2, m), rng.uniform(4, 40, m)], -1)
        out.append(p.astype(np.float32))
    return out


def make_world(
    root: Path, sequences: Sequence[str] = ("00", "01", "02", "03"), frames: int = 40, seed: int = 0
) -> tuple[Path, Path]:
    """Write frames/XX.arrow, XXm.arrow and points/XX.arrow, XXm.arrow under `root`."""
    frames_dir, points_dir = root / "frames", root / "points"
    frames_dir.mkdir(parents=True, exist_ok=True)
    points_dir.mkdir(parents=True, exist_ok=True)
    for s in sequences:
        rng = np.random.default_rng([seed, int(s)])
        poses, speed, yaw = drive(frames, rng)
        images = frames_of(speed, yaw, rng)
        write_frames(
            frames_dir / f"{s}.arrow",
            sequence=s,
            images=images,
            K=K,
            native_size=(W, H),
            crop_box=(0, 0, W, H),
            poses=poses,
        )
        mirror_table(frames_dir / f"{s}.arrow", frames_dir / f"{s}m.arrow")
        pts = points_of(frames, rng)
        write_points(points_dir / f"{s}.arrow", sequence=s, points=pts)
        write_points(points_dir / f"{s}m.arrow", sequence=s, points=[mirror_points(p) for p in pts], mirrored=True)
    return frames_dir, points_dir
