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
    """The recorded uint8 frame (HEIGHT, WIDTH) of a rendered uint8 image (see the module docstring).

    Every step is one cv2 pass over the frame in float32 (numpy's would allocate and pass more):
    the blur reads the uint8 image and carries the gain, and the last addition rounds and
    saturates to uint8 (cv2's saturate_cast)."""
    scale = float(gain * cfg.gain)
    if cfg.blur > 0:  # GaussianBlur's kernel for float images (radius 4 sigma), times the gain
        k = cv2.getGaussianKernel(int(round(cfg.blur * 8 + 1)) | 1, cfg.blur, cv2.CV_32F)
        x = cv2.sepFilter2D(image, cv2.CV_32F, k * np.float32(scale), k)
    else:
        x = cv2.multiply(image, scale, dtype=cv2.CV_32F)
    if cfg.vignetting > 0:
        x = cv2.multiply(x, vignette(cfg.vignetting))
    if cfg.noise > 0 or cfg.shot_noise > 0:
        n = np.empty_like(x)
        cv2.setRNGSeed(noise_seed)
        cv2.randn(n, 0.0, 1.0)
        if cfg.shot_noise > 0:  # x >= 0 here: the variance shot * x + read^2 in one pass
            n = cv2.multiply(n, cv2.sqrt(cv2.addWeighted(x, cfg.shot_noise, x, 0.0, cfg.noise**2)))
        else:
            n = cv2.multiply(n, float(cfg.noise))
        x = cv2.add(x, n)
    if cfg.fixed_pattern > 0:
        return cv2.add(x, fixed_pattern(cfg.seed, camera, cfg.fixed_pattern), dtype=cv2.CV_8U)
    return cv2.add(x, 0.0, dtype=cv2.CV_8U)  # rounds to nearest, saturating at 0 and 255
