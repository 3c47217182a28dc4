"""Textures of the synthetic world: mip-mapped images and the procedural noise they are made of.

Every texture is a uint8 image (grey; or grey and alpha as (h, w, 2) where a surface has holes or
soft outlines), drawn from an explicit numpy Generator so that one seed gives one world
(materials.py draws the surfaces). `Texture` keeps a mip pyramid (cv2.pyrDown: texel i of level l
sits at texel 2^l i of level 0) so that the renderer can sample each surface at about one texel
per pixel and not alias.
"""

from __future__ import annotations

import functools
from dataclasses import dataclass

import cv2
import numpy as np

MIP_LEVELS = 5
PAD = 2  # texels of wrapped border around every level in Texture.padded
TILED = 2048  # texels: Texture.tiled repeats a level to at least this size (and 3 tiles)


@dataclass(frozen=True)
class Texture:
    """A texture and its mip pyramid; `texel` is the size of a level-0 texel in metres (or units)."""

    levels: tuple[np.ndarray, ...]  # level l: (h / 2^l, w / 2^l) or (..., 2) uint8
    texel: float

    @property
    def alpha(self) -> bool:
        return self.levels[0].ndim == 3

    @property
    def shape(self) -> tuple[int, int]:
        return self.levels[0].shape[:2]

    @functools.cached_property
    def padded(self) -> tuple[tuple[np.ndarray, np.ndarray | None], ...]:
        """Per level: (grey, alpha or None), each (h + 2 PAD, w + 2 PAD) uint8 with PAD texels of
        the opposite edges around it, so texel (x, y) is at (x + PAD, y + PAD).

        What the renderer samples quads from: cv2's warps are several times faster when every
        bilinear footprint lies inside the source (BORDER_WRAP costs up to 20 ns a pixel on the
        border path, against 2 inside), and on one channel than on two. Inside a quad the texture
        coordinates stay within the level (give or take a texel), so with this border the pixels
        of the quad all take the fast path, those around it fall outside (BORDER_CONSTANT, also
        fast; the renderer masks them out), and the border reproduces BORDER_WRAP's values."""
        out = []
        for level in self.levels:
            wrapped = cv2.copyMakeBorder(level, PAD, PAD, PAD, PAD, cv2.BORDER_WRAP)
            if wrapped.ndim == 3:
                out.append((np.ascontiguousarray(wrapped[..., 0]), np.ascontiguousarray(wrapped[..., 1])))
            else:
                out.append((wrapped, None))
        return tuple(out)

    @functools.cached_property
    def tiled(self) -> tuple[np.ndarray, ...]:
        """Per level: the level repeated n x n times (n odd, at least 3, about TILED texels across),
        for textures tiling the ground plane. The renderer centres the camera in the middle tile, so
        that the ground out to n / 2 tiles samples inside the source, not on cv2's slow wrap path
        (the tiling is exact: BORDER_WRAP still continues it farther out)."""
        out = []
        for level in self.levels:
            h, w = level.shape[:2]
            n = max(3, -(-TILED // min(h, w))) | 1
            out.append(np.tile(level, (n, n) + (1,) * (level.ndim - 2)))
        return tuple(out)


def make_texture(image: np.ndarray, texel: float, levels: int = MIP_LEVELS, wrap: str = "") -> Texture:
    """Build the pyramid of a uint8 grey (h, w) or grey+alpha (h, w, 2) image.

    wrap: 'x' or 'xy' for a texture that tiles along those axes, so its levels tile too.
    """
    image = np.ascontiguousarray(image, dtype=np.uint8)
    out = [image]
    while len(out) < levels and min(out[-1].shape[:2]) >= 16 and not any(n % 2 for n in out[-1].shape[:2]):
        prev = out[-1]
        if "x" in wrap:  # blur across the seam as if the neighbouring tile were there
            prev = np.concatenate([prev[:, -4:], prev, prev[:, :4]], axis=1)
        if "y" in wrap:
            prev = np.concatenate([prev[-4:], prev, prev[:4]], axis=0)
        down = cv2.pyrDown(prev)
        if "x" in wrap:
            down = down[:, 2:-2]
        if "y" in wrap:
            down = down[2:-2]
        out.append(np.ascontiguousarray(down))
    return Texture(tuple(out), texel)


def to_u8(x: np.ndarray) -> np.ndarray:
    return np.clip(np.rint(x), 0, 255).astype(np.uint8)


# --------------------------------------------------------------------------------------------
# Noise


def _upsample(grid: np.ndarray, shape: tuple[int, int], scale: float, offset: tuple[float, float], wrap: bool):
    """Bicubic upsampling of `grid` by `scale` into exactly `shape`, starting `offset` (x, y) grid
    cells in; cv2.resize's pixel-centre mapping, x -> (x + 0.5) / scale - 0.5, and its cubic
    (a = -0.75), with the grid wrapping (wrap) or reflected (BORDER_REFLECT_101) at its edges.

    Upsampling is most of the time it takes to build a world (the textures). With whole-number
    scale and offset (nearly always) it is cv2.resize of the cells the output needs, cropped:
    separable, about ten times faster than cv2.warpAffine, which it falls back to otherwise, and
    where the cells around the output would cost more than that (very coarse cells)."""
    border = cv2.BORDER_WRAP if wrap else cv2.BORDER_REFLECT_101
    h, w = shape
    # The cells the output needs: from one below the first sample to two above the last.
    fx, fy = 0.5 / scale - 0.5 + offset[0], 0.5 / scale - 0.5 + offset[1]  # grid x, y of pixel (0, 0)
    x0, x1 = int(np.floor(fx)) - 1, int(np.floor(fx + (w - 1) / scale)) + 2
    y0, y1 = int(np.floor(fy)) - 1, int(np.floor(fy + (h - 1) / scale)) + 2
    gh, gw = grid.shape
    top, left = max(0, -y0), max(0, -x0)
    padded = cv2.copyMakeBorder(grid, top, max(0, y1 - gh + 1), left, max(0, x1 - gw + 1), border)
    sub = padded[y0 + top : y1 + top + 1, x0 + left : x1 + left + 1]
    k = int(scale)
    whole = float(scale).is_integer() and all(float(o).is_integer() for o in offset)
    if whole and sub.size * k * k <= 4 * h * w:  # (with coarse cells the cells around cost more)
        big = cv2.resize(sub, (sub.shape[1] * k, sub.shape[0] * k), interpolation=cv2.INTER_CUBIC)
        ox, oy = int(offset[0]) - x0, int(offset[1]) - y0  # where the output starts in sub, in cells
        return np.ascontiguousarray(big[oy * k : oy * k + h, ox * k : ox * k + w])
    M = np.array([[1 / scale, 0, fx], [0, 1 / scale, fy]])
    return cv2.warpAffine(grid, M, (w, h), flags=cv2.INTER_CUBIC | cv2.WARP_INVERSE_MAP, borderMode=border)


def _grid(rng, shape: tuple[int, int], scale: float, periodic: bool):
    """A random grid to upsample by `scale` into `shape`, and the offset to start at.

    periodic: it tiles along x, and along y too when the height divides; otherwise margins of grid
    cells keep the output clear of the grid's edges (and of the wrap seam along y)."""
    h, w = shape
    if periodic and h % scale == 0:
        return rng.uniform(-1, 1, (int(h / scale), int(w / scale))).astype(np.float32), (0.0, 0.0)
    if periodic:
        rows = int(np.ceil(h / scale)) + 6
        return rng.uniform(-1, 1, (rows, int(w / scale))).astype(np.float32), (0.0, 2.0)
    size = (int(np.ceil(h / scale)) + 3, int(np.ceil(w / scale)) + 3)
    return rng.uniform(-1, 1, size).astype(np.float32), (1.0, 1.0)


def value_noise(rng: np.random.Generator, shape: tuple[int, int], cell: float, periodic: bool = False):
    """Smooth random field in about [-1, 1] with features `cell` texels across: (h, w) float32.

    periodic: the field tiles along x (w a multiple of the cell), and along y too when h is.
    """
    h, w = shape
    if cell <= 1:
        return rng.uniform(-1, 1, (h, w)).astype(np.float32)
    if periodic and w % cell:
        raise ValueError(f"periodic noise needs a width ({w}) divisible by the cell ({cell})")
    grid, offset = _grid(rng, shape, cell, periodic)
    return _upsample(grid, shape, cell, offset, periodic)


def fractal(rng, shape, octaves: dict[float, float], periodic: bool = False) -> np.ndarray:
    """Sum of value noise: {cell texels: amplitude}. (h, w) float32.

    Octaves of 16 texels and more are smooth, so they are summed at a quarter of the resolution
    and upsampled once.
    """
    h, w = shape
    out = np.zeros(shape, np.float32)
    coarse = {c: a for c, a in octaves.items() if c >= 16}
    if coarse and w % 4 == 0:
        tiles_y = periodic and h % 4 == 0
        small = (h // 4 if tiles_y else int(np.ceil(h / 4)) + 6, w // 4)
        acc = np.zeros(small, np.float32)
        for cell, amp in coarse.items():
            acc += amp * value_noise(rng, small, cell / 4, periodic)
        out += _upsample(acc, shape, 4.0, (0.0, 0.0 if tiles_y else 2.0), periodic)
        octaves = {c: a for c, a in octaves.items() if c < 16}
    for cell, amp in octaves.items():
        out += amp * value_noise(rng, shape, cell, periodic)
    return out
