"""Image grids of frame pairs (the paper's figure of generated pairs, Fig. 3) as PNG.

Each pair is shown as frame i | frame j side by side, with a thin dark gutter between the frames
and a wider one between pairs, so the slight motion inside a pair is visible.
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np
import torch

from wganvo.data.pairs import PairDataset
from wganvo.models import Generator


def pairs_to_grid(pairs: np.ndarray, columns: int = 4, gap: int = 2, pair_gap: int = 8) -> np.ndarray:
    """(N, 2, H, W) pairs, uint8 or float in [-1, 1] -> one (rows, cols) uint8 grey image."""
    pairs = np.asarray(pairs)
    if pairs.ndim != 4 or pairs.shape[1] != 2:
        raise ValueError(f"pairs_to_grid expects (N, 2, H, W), got {pairs.shape}")
    if pairs.dtype != np.uint8:
        pairs = np.clip((pairs.astype(np.float32) + 1.0) * 127.5 + 0.5, 0, 255).astype(np.uint8)
    n, _, h, w = pairs.shape
    columns = max(1, min(columns, n))
    rows = -(-n // columns)
    cell_w = 2 * w + gap
    grid = np.full((rows * h + (rows + 1) * pair_gap, columns * cell_w + (columns + 1) * pair_gap), 24, np.uint8)
    for k in range(n):
        r, c = divmod(k, columns)
        y = pair_gap + r * (h + pair_gap)
        x = pair_gap + c * (cell_w + pair_gap)
        grid[y : y + h, x : x + w] = pairs[k, 0]
        grid[y : y + h, x + w + gap : x + cell_w] = pairs[k, 1]
    return grid


def generated_grid(generator: Generator, n: int, seed: int, device: torch.device) -> Callable[[], np.ndarray]:
    """A function drawing a grid of `n` generated pairs from fixed noise.

    The noise has its own generator, seeded once: the training RNG is untouched, and every grid
    of a run shows the same z, so the grids show the generator learning.
    """
    z = torch.randn(n, generator.cfg.z_dim, generator=torch.Generator().manual_seed(seed)).to(device)

    def sample() -> np.ndarray:
        was_training = generator.training
        generator.eval()
        with torch.no_grad():
            pairs = generator(z).float().cpu().numpy()
        generator.train(was_training)
        return pairs_to_grid(pairs)

    return sample


def real_grid(dataset: PairDataset, n: int, seed: int) -> np.ndarray:
    """A grid of `n` training pairs drawn with `seed` (beside the generated ones, for comparison)."""
    rng = torch.Generator().manual_seed(seed)
    idx = torch.randperm(len(dataset), generator=rng)[:n].numpy()
    return pairs_to_grid(dataset.batch(idx).images)
