"""The batch share of real pairs (`real.share`): every training batch holds a set number of pairs
drawn from real sequences, however few real frames sit beside the synthetic ones.

A pair never spans two tables (data/pairs.py), so it never spans two sequences or two domains; its
domain is its table's (`domains.is_real`: 'r01' and its mirror 'r01m' are real). With share s > 0 and
both domains among the training tables, global batch b holds k = round_half_up(s * batch) real
pairs, global batch b of a seeded `BatchSampler` over the real pairs alone, and batch - k others,
global batch b of a second one over the others; the two are merged in a seeded order (seed, b), so
that DDP ranks, which take contiguous slices of the global batch, each get a mix. Each domain's
stream runs through whole permutations of its own pairs (every real pair is seen once per real
epoch). With share 0, or one domain only, the sampler is the plain uniform `BatchSampler` over all
pairs, bit for bit. The state is the number of global batches drawn, as for `BatchSampler`.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from typing import Any

import numpy as np

from wganvo.data.domains import is_real
from wganvo.data.pairs import BatchSampler, PairDataset, ShardedBatches
from wganvo.errors import ConfigError

MERGE_STREAM = 1  # seeds the merge order apart from the domains' permutations: rng([seed, b, MERGE_STREAM])


def real_pairs(dataset: PairDataset) -> np.ndarray:
    """(P,) bool: which of the dataset's pairs come from a real table."""
    real_tables = np.array([is_real(t.name) for t in dataset.tables], dtype=bool)
    return real_tables[dataset.pair_table]


def real_count(share: float, batch: int) -> int:
    """Real pairs in a batch of `batch` at `share`: share * batch rounded half up (0.5 -> 1)."""
    return int(math.floor(share * batch + 0.5))


class ShareSampler(ShardedBatches):
    """Seeded, infinite, resumable batches of pair indices holding `real_count(share, batch_size)`
    pairs where `real` is True; sharded over DDP ranks (`ShardedBatches`, as `BatchSampler` is)."""

    def __init__(self, real: np.ndarray, batch_size: int, share: float, seed: int, rank: int = 0, world_size: int = 1):
        real = np.asarray(real, dtype=bool).reshape(-1)
        self.k = real_count(share, batch_size)
        self.real_idx = np.flatnonzero(real).astype(np.int64)
        self.other_idx = np.flatnonzero(~real).astype(np.int64)
        if not 0 < share <= 1:
            raise ValueError(f"share must be in (0, 1], got {share}")
        if not 1 <= self.k <= batch_size:
            raise ValueError(f"share {share} of a batch of {batch_size} is {self.k} real pairs (expected >= 1)")
        if self.k and not self.real_idx.size:
            raise ValueError("a real share needs real pairs; there are none")
        if self.k < batch_size and not self.other_idx.size:
            raise ValueError(f"{batch_size - self.k} non-real pairs a batch, but there are none")
        super().__init__(batch_size, seed, rank, world_size)
        self.n, self.share = int(real.size), float(share)
        self._real = BatchSampler(self.real_idx.size, self.k, seed) if self.k else None
        rest = batch_size - self.k
        self._other = BatchSampler(self.other_idx.size, rest, seed) if rest else None

    def global_batch(self, b: int) -> np.ndarray:
        """(batch_size,) int64 pair indices of global batch b: k real, the rest not, in a seeded order."""
        parts = []
        if self._real is not None:
            parts.append(self.real_idx[self._real.global_batch(b)])
        if self._other is not None:
            parts.append(self.other_idx[self._other.global_batch(b)])
        merged = np.concatenate(parts)
        return merged[np.random.default_rng([self.seed, b, MERGE_STREAM]).permutation(self.batch_size)]

    def state_dict(self) -> dict[str, Any]:
        return {
            "n": self.n,
            "batch_size": self.batch_size,
            "seed": self.seed,
            "position": self.position,
            "share": self.share,
            "real_pairs": int(self.real_idx.size),
        }

    def load_state_dict(self, state: Mapping[str, Any]) -> None:
        """Continue from a saved state; it must be a share sampler's of the same pairs, batch, seed and share."""
        mine = self.state_dict()
        for key in ("n", "batch_size", "seed", "share", "real_pairs"):
            if key not in state:
                raise ValueError(f"sampler state has no {key!r} (saved by the uniform sampler, not a share one)")
            if float(state[key]) != mine[key]:
                raise ValueError(
                    f"sampler state has {key}={state[key]}, this sampler {mine[key]} "
                    "(a resumed run must sample the same way)"
                )
        self.position = int(state["position"])


def training_sampler(
    dataset: PairDataset, batch_size: int, share: float, seed: int, rank: int = 0, world_size: int = 1
) -> tuple[BatchSampler | ShareSampler, str | None]:
    """The sampler of a training run, and a notice when the share cannot apply (None when it does or is 0).

    share 0: the uniform `BatchSampler` over all pairs. share > 0 with both domains present: a
    `ShareSampler`; with one domain only (no real table, or nothing but real tables), the uniform one.
    A share that rounds to no real pair a batch is refused (ConfigError).
    """
    if share <= 0:
        return BatchSampler(len(dataset), batch_size, seed, rank, world_size), None
    real = real_pairs(dataset)
    k = real_count(share, batch_size)
    if real.all() or not real.any():
        which = "only real" if real.any() else "no real"
        return BatchSampler(len(dataset), batch_size, seed, rank, world_size), (
            f"real.share = {share}: the training tables hold {which} sequences, so batches are drawn uniformly"
        )
    if k < 1:
        raise ConfigError(
            f"real.share = {share}: {share} x train.batch {batch_size} rounds to no real pair a batch "
            f"(expected a share >= {0.5 / batch_size:g})"
        )
    return ShareSampler(real, batch_size, share, seed, rank, world_size), None
