"""The camera behind the lens: what a real grey camera does to the rendered image.

The renderer gives the scene's brightness at a reference exposure, in grey levels. The sensor
model turns it into the frame a camera like KITTI's (Point Grey Flea2, global shutter) records,
in this order:

1. optical blur: a Gaussian point spread function of `blur` pixels (lens and demosaicing-free
   rectification smear edges over about a pixel);
2. exposure: the frame's gain (`gain` times the slow auto-exposure drift of `exposure`) and the
   lens's vignetting, 1 - `vignetting` r^2 with r the distance from the principal point relative
   to the image corner, so the corners are `vignetting` darker;
3. noise: fixed-pattern noise (each pixel's own offset, and each column's, drawn once per camera:
   the same in every frame and sequence) and temporal noise of variance noise^2 + shot_noise * x
   (read noise, and photon noise growing with the signal x);
4. quantisation to uint8, saturating at 255 as a real sensor does (KITTI's sky is mostly white).

Everything is deterministic: the temporal noise of a frame comes from its own seed (cv2.randn
after cv2.setRNGSeed), the fixed pattern from the seed and the camera alone.
"""

from __future__ import annotations

import functools

import cv2
import numpy as np

from wganvo.config import SyntheticConfig
from wganvo.data.synthetic.rig import CX, CY, HEIGHT, WIDTH


@functools.lru_cache(maxsize=2)
def vignette(strength: float) -> np.ndarray:
    """(HEIGHT, WIDTH) float32 gain, 1 at the principal point and 1 - strength at the farthest corner."""
    x = (np.arange(WIDTH, dtype=np.float64) - CX)[None, :]
    y = (np.arange(HEIGHT, dtype=np.float64) - CY)[:, None]
    corner = max(np.hypot(c, r) for c in (CX, WIDTH - 1 - CX) for r in (CY, HEIGHT - 1 - CY))
    return (1.0 - strength * (x**2 + y**2) / corner**2).astype(np.float32)


@functools.lru_cache(maxsize=4)
def fixed_pattern(seed: int, camera: int, strength: float) -> np.ndarray:
    """(HEIGHT, WIDTH) float32 offsets of one camera: per pixel (std `strength`) and per column
    (std strength / 2), the same in every frame."""
    rng = np.random.default_rng(np.random.SeedSequence((seed, 7919, camera)))
    pixel = rng.normal(0.0, strength, (HEIGHT, WIDTH))
    column = rng.normal(0.0, strength / 2, (1, WIDTH))
    return (pixel + column).astype(np.float32)


def expose(image: np.ndarray, gain: float, cfg: SyntheticConfig, camera: int, noise_seed: int) -> np.ndarray:
    """The recorded uint8 frame (HEIGHT, WIDTH) of a rendered uint8 image (see the module docstring)."""
    x = image.astype(np.float32)
    if cfg.blur > 0:
        x = cv2.GaussianBlur(x, (0, 0), cfg.blur)
    scale = float(gain * cfg.gain)
    x = cv2.multiply(x, vignette(cfg.vignetting), scale=scale) if cfg.vignetting > 0 else x * np.float32(scale)
    if cfg.noise > 0 or cfg.shot_noise > 0:
        n = np.empty_like(x)
        cv2.setRNGSeed(noise_seed)
        cv2.randn(n, 0.0, 1.0)
        if cfg.shot_noise > 0:  # x >= 0 here: the variance shot * x + read^2 in one pass
            n *= cv2.sqrt(cv2.addWeighted(x, cfg.shot_noise, x, 0.0, cfg.noise**2))
        else:
            n *= np.float32(cfg.noise)
        x += n
    if cfg.fixed_pattern > 0:
        x += fixed_pattern(cfg.seed, camera, cfg.fixed_pattern)
    np.clip(x, 0, 255, out=x)
    return cv2.convertScaleAbs(x)  # rounds to nearest (non-negative now, so abs changes nothing)
