"""The synthetic world of one sequence, as data: ground, sky, and planar textured quads.

Everything above the ground is a planar parallelogram (`Quads`): origin + a e1 + b e2 for a, b in
[0, 1], with texture coordinates affine in (a, b). Orientation: e1 runs left to right and e2 top to
bottom as seen from the front, so n = e1 x e2 points away from a viewer in front; a one-sided quad
is drawn only from the front. streets.py builds scenes; render.py draws them.
"""

from __future__ import annotations

import functools
from dataclasses import dataclass

import numpy as np

from wganvo.data.synthetic import textures as tx
from wganvo.data.synthetic.rig import CAMERA_HEIGHT
from wganvo.data.synthetic.road import RoadGrid, RoadProfile


@dataclass(frozen=True)
class Quads:
    """N textured parallelograms in world coordinates."""

    origin: np.ndarray  # (N, 3) corner at texture (u0, v0)
    e1: np.ndarray  # (N, 3) edge along texture u
    e2: np.ndarray  # (N, 3) edge along texture v
    texture: np.ndarray  # (N,) int index into Scene.textures
    uv: np.ndarray  # (N, 4) u0, v0, u1, v1: level-0 texel coordinates at a, b = 0 and a, b = 1
    shade: np.ndarray  # (N,) brightness factor
    one_sided: np.ndarray  # (N,) bool

    def __len__(self) -> int:
        return len(self.texture)

    @functools.cached_property
    def normal(self) -> np.ndarray:
        """(N, 3) e1 x e2 (the renderer needs it for every view)."""
        return np.cross(self.e1, self.e2)

    @functools.cached_property
    def normal_length(self) -> np.ndarray:
        return np.linalg.norm(self.normal, axis=1)

    @property
    def corners(self) -> np.ndarray:
        """(N, 4, 3): (a, b) = (0, 0), (1, 0), (1, 1), (0, 1)."""
        o, e1, e2 = self.origin, self.e1, self.e2
        return np.stack([o, o + e1, o + e1 + e2, o + e2], axis=1)


_FIELDS = ("origin", "e1", "e2", "texture", "uv", "shade", "one_sided")


@dataclass(frozen=True)
class Ground:
    """The road plane y = height: road texture in road coordinates, grass and light in world x, z."""

    grid: RoadGrid
    profile: RoadProfile
    strip: tx.Texture  # rows: d from profile.lo; columns: s mod STRIP_PERIOD
    terrain: tx.Texture  # tiles in world x, z
    overlay: tx.Texture  # tiles in world x, z; 128 = unchanged light
    height: float = CAMERA_HEIGHT


@dataclass(frozen=True)
class Scene:
    style: str
    ground: Ground
    sky: tx.Texture  # on the plane one unit above the camera, [-sky_extent, sky_extent]^2
    sky_extent: float
    textures: tuple[tx.Texture, ...]
    quads: Quads  # the static world
    traffic: object = None  # traffic.Traffic: vehicles that move (None: none)

    @functools.cached_property
    def texture_alpha(self) -> np.ndarray:
        """(T,) bool: which textures have alpha (cut-outs)."""
        return np.array([t.alpha for t in self.textures], bool)

    @functools.cached_property
    def texture_levels(self) -> np.ndarray:
        """(T,) number of mip levels of each texture."""
        return np.array([len(t.levels) for t in self.textures], np.int64)

    def quads_at(self, frame: int) -> Quads:
        """Everything standing on the ground at `frame`: the static quads and the traffic's."""
        if self.traffic is None or not len(self.traffic):
            return self.quads
        moving = self.traffic.quads(frame)
        return Quads(*(np.concatenate([getattr(self.quads, f), getattr(moving, f)]) for f in _FIELDS))
