"""Training pairs (i, i + k) read zero-copy from the memory-mapped frames and points tables.

A pair of frames i and j = i + k of one table (a sequence or its mirror) is the network's input
(frame i first, uint8 (2, H, W)) with the label of the relative motion T_i_j = inv(T_w_i) T_w_j:
t (3) and q (4, w-first, w >= 0) (README: Conventions; geometry/quaternion.py). Strides k > 1
simulate a faster vehicle, the paper's proposed remedy for sequence 01 (Sec. 4.3). With points
tables, a pair also carries the triangulated points of frame j in camera-j coordinates (padded,
with a mask) for the reprojection loss L_p (paper, eq. 7-9).

Pair indices run table by table, then stride by stride, then i: for one table and strides (1,),
index p is the pair (p, p + 1). Labels and K are computed once; `batch` gathers images by fancy
indexing from the memory maps, so only the pages a batch touches are read.

`training_split` builds the training set of a leave-one-sequence-out fold: every sequence but the
held-out S and, by construction, neither S nor its mirror Sm. `BatchSampler` draws seeded batches
(same seed, same batches), resumable from its state and sharded for DDP.
"""

from __future__ import annotations

import os
from collections.abc import Iterator, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from wganvo.data.frames import FrameTable, open_frames
from wganvo.data.points import PointTable, check_pair, open_points
from wganvo.errors import DataError
from wganvo.geometry.quaternion import pose_to_label
from wganvo.geometry.se3 import relative_poses


@dataclass(frozen=True)
class PairBatch:
    """A batch of B pairs as numpy arrays (new arrays, safe to hand to torch.from_numpy)."""

    images: np.ndarray  # (B, 2, H, W) uint8, frame i first
    t: np.ndarray  # (B, 3) float32, translation of T_i_j (metres)
    q: np.ndarray  # (B, 4) float32, rotation of T_i_j, (w, x, y, z) with w >= 0
    K: np.ndarray  # (B, 3, 3) float32 intrinsics of the stored images
    points: np.ndarray | None  # (B, P, 3) float32, points of frame j in camera-j coordinates
    mask: np.ndarray | None  # (B, P) bool, which rows of `points` are real
    index: np.ndarray  # (B,) int64 pair indices of this batch


class PairDataset:
    """Pairs (i, i + k) over frames tables (each with poses) and, optionally, their points tables.

    frames[n] and points[n] must be the same sequence (same name and frame ids). pad_points: a fixed
    P for `points` (rows beyond it dropped); None pads to the largest count in each batch.
    """

    def __init__(
        self,
        frames: Sequence[str | os.PathLike[str]],
        points: Sequence[str | os.PathLike[str]] | None = None,
        strides: Sequence[int] = (1,),
        pad_points: int | None = None,
        unlabelled: bool = False,
    ):
        frame_paths = [Path(p) for p in frames]
        self.unlabelled = unlabelled  # tables without poses allowed (their labels NaN): adversarial training only
        point_paths = None if points is None else [Path(p) for p in points]
        strides = tuple(int(k) for k in strides)
        if not frame_paths:
            raise DataError("a pair dataset needs at least one frames table")
        if not strides or any(k < 1 for k in strides):
            raise DataError(f"pair strides must be integers >= 1, got {list(strides)}")
        if pad_points is not None and pad_points < 1:
            raise DataError(f"pad_points must be >= 1 or None, got {pad_points}")
        self.strides = strides
        self.pad_points = pad_points
        self.tables: list[FrameTable] = [open_frames(p) for p in frame_paths]
        self.point_tables: list[PointTable] | None = None
        if point_paths is not None:
            if len(point_paths) != len(frame_paths):
                raise DataError(
                    f"{len(point_paths)} points tables for {len(frame_paths)} frames tables (expected equal)"
                )
            self.point_tables = [open_points(p) for p in point_paths]
        self._check()

        table_ids, rows_i, rows_j, labels = [], [], [], []
        for n, table in enumerate(self.tables):
            for k in strides:
                m = max(len(table) - k, 0)
                i = np.arange(m, dtype=np.int64)
                table_ids.append(np.full(m, n, dtype=np.int32))
                rows_i.append(i)
                rows_j.append(i + k)
                if table.poses is None:  # an unlabelled table (_check allows none otherwise): no label to learn
                    labels.append(np.full((m, 7), np.nan))
                else:
                    labels.append(pose_to_label(relative_poses(table.poses, k)) if m else np.zeros((0, 7)))
        self.pair_table = np.concatenate(table_ids)  # (P,) which table
        self.pair_i = np.concatenate(rows_i)  # (P,) row of frame i in its table
        self.pair_j = np.concatenate(rows_j)  # (P,) row of frame j
        label = np.concatenate(labels).astype(np.float32)
        self.t = np.ascontiguousarray(label[:, :3])  # (P, 3)
        self.q = np.ascontiguousarray(label[:, 3:])  # (P, 4)
        self.K = np.stack([t.K for t in self.tables]).astype(np.float32)  # (tables, 3, 3)

    def _check(self) -> None:
        size = self.tables[0].image_size
        for table in self.tables:
            if table.poses is None and not self.unlabelled:
                raise DataError(
                    f"{table.path}: no poses (sequence {table.sequence} has no ground truth); pairs need poses"
                )
            if table.image_size != size:
                raise DataError(
                    f"{table.path}: images are {table.image_size[0]}x{table.image_size[1]}, but "
                    f"{self.tables[0].path.name} has {size[0]}x{size[1]}"
                )
        by_name = {pts.name: pts for pts in self.point_tables or ()}
        for pts in self.point_tables or ():
            if not pts.mirrored and pts.name + "m" in by_name:
                check_pair(pts, by_name[pts.name + "m"])  # never a torn pair of an interrupted triangulation
        for table, pts in zip(self.tables, self.point_tables or (), strict=False):
            if pts.name != table.name or not np.array_equal(pts.frames, table.frames):
                raise DataError(
                    f"{pts.path}: points of {pts.name} ({len(pts)} frames) do not match the frames table "
                    f"{table.path} ({table.name}, {len(table)} frames)"
                )

    def __len__(self) -> int:
        return int(self.pair_table.shape[0])

    @property
    def names(self) -> list[str]:
        """Table names ('08', '08m', ...) in table order."""
        return [t.name for t in self.tables]

    def pair_frames(self, indices: np.ndarray) -> tuple[list[str], np.ndarray, np.ndarray]:
        """Which pairs these are: table names, frame ids of i and of j ((B,) int32 each)."""
        idx = self._indices(indices)
        tbl = self.pair_table[idx]
        frames_i = np.array([self.tables[n].frames[r] for n, r in zip(tbl, self.pair_i[idx], strict=True)])
        frames_j = np.array([self.tables[n].frames[r] for n, r in zip(tbl, self.pair_j[idx], strict=True)])
        return [self.tables[n].name for n in tbl], frames_i.astype(np.int32), frames_j.astype(np.int32)

    def _indices(self, indices: np.ndarray) -> np.ndarray:
        idx = np.asarray(indices, dtype=np.int64).reshape(-1)
        if idx.size and (idx.min() < 0 or idx.max() >= len(self)):
            raise IndexError(f"pair index out of range 0..{len(self) - 1}: {idx.min()}..{idx.max()}")
        return idx

    def batch(self, indices: np.ndarray) -> PairBatch:
        """Gather the pairs `indices` (B,) into a PairBatch."""
        idx = self._indices(indices)
        B = idx.shape[0]
        w, h = self.tables[0].image_size
        tbl = self.pair_table[idx]
        rows_i, rows_j = self.pair_i[idx], self.pair_j[idx]
        images = np.empty((B, 2, h, w), dtype=np.uint8)
        groups = [(n, np.flatnonzero(tbl == n)) for n in np.unique(tbl)]
        for n, sel in groups:
            src = self.tables[n].images
            images[sel, 0] = src[rows_i[sel]]
            images[sel, 1] = src[rows_j[sel]]
        points = mask = None
        if self.point_tables is not None:
            points, mask = self._gather_points(groups, rows_j, B)
        return PairBatch(
            images=images, t=self.t[idx], q=self.q[idx], K=self.K[tbl], points=points, mask=mask, index=idx
        )

    def _gather_points(
        self, groups: list[tuple[int, np.ndarray]], rows_j: np.ndarray, B: int
    ) -> tuple[np.ndarray, np.ndarray]:
        point_tables = self.point_tables
        assert point_tables is not None, "points are gathered only with point tables"
        starts = np.empty(B, dtype=np.int64)
        counts = np.empty(B, dtype=np.int64)
        for n, sel in groups:
            off = point_tables[n].offsets
            starts[sel] = off[rows_j[sel]]
            counts[sel] = off[rows_j[sel] + 1] - off[rows_j[sel]]
        P = self.pad_points if self.pad_points is not None else max(int(counts.max(initial=0)), 1)
        counts = np.minimum(counts, P)
        points = np.zeros((B, P, 3), dtype=np.float32)
        mask = np.zeros((B, P), dtype=bool)
        for n, sel in groups:
            c = counts[sel]
            total = int(c.sum())
            if total == 0:
                continue
            rows = np.repeat(sel, c)  # batch row of every gathered point
            first = np.repeat(np.cumsum(c) - c, c)
            cols = np.arange(total) - first  # slot within the row
            src = np.repeat(starts[sel], c) + cols
            points[rows, cols] = point_tables[n].values[src]
            mask[rows, cols] = True
        return points, mask


def training_tables(sequences: Sequence[str], held_out: str | None, mirrored: bool = True) -> list[str]:
    """The names of a leave-one-sequence-out fold's training tables, in order: every sequence but
    `held_out` ('08', then '08m' when `mirrored`). Neither the held-out sequence nor its mirror is
    ever among them; the pair datasets and the constant-motion baseline both train on these."""
    names = [n for s in sequences if s != held_out for n in ((s, s + "m") if mirrored else (s,))]
    if held_out is not None:
        assert held_out not in names and held_out + "m" not in names  # internal invariant
    if not names:
        raise DataError(f"fold {held_out}: no training sequence left ({list(sequences)} holds only the held-out one)")
    return names


def training_split(
    frames_dir: str | os.PathLike[str],
    points_dir: str | os.PathLike[str] | None,
    sequences: Sequence[str],
    held_out: str | None,
    mirrored: bool = True,
    strides: Sequence[int] = (1,),
    pad_points: int | None = None,
    unlabelled: Sequence[str] = (),
) -> PairDataset:
    """Pairs of the fold's `training_tables` (`frames_dir`/XX.arrow, points likewise in `points_dir`),
    then those of the `unlabelled` sequences (adversarial training only: their tables need no poses and
    their labels are NaN; never with points).

    Neither the held-out sequence nor its mirror is ever opened.
    """
    names = training_tables(sequences, held_out, mirrored)
    if unlabelled:
        assert points_dir is None, "unlabelled sequences have no points"
        names += [n for n in training_tables(unlabelled, held_out, mirrored) if n not in names]
    frames = [Path(frames_dir) / f"{n}.arrow" for n in names]
    points = None if points_dir is None else [Path(points_dir) / f"{n}.arrow" for n in names]
    dataset = PairDataset(frames, points, strides=strides, pad_points=pad_points, unlabelled=bool(unlabelled))
    check_names(dataset.tables, names)  # by content: a renamed or copied table is refused
    return dataset


def check_names(tables: Sequence[FrameTable | PointTable], names: Sequence[str]) -> None:
    """Every table holds what its file name promises: `08m.arrow` says sequence 08, mirrored."""
    for table, name in zip(tables, names, strict=True):
        if table.name != name:
            what = f"sequence {table.sequence}" + (", mirrored" if table.mirrored else ", not mirrored")
            raise DataError(f"{table.path}: its metadata says {what} ({table.name}), its name says {name}")


class ShardedBatches:
    """The part every training sampler shares: an infinite, resumable stream of global batches
    (`global_batch(b)`, drawn from the seed), each sliced over DDP ranks: with world_size > 1,
    `batch_size` is the global batch and rank r gets the r-th of world_size equal contiguous slices
    of it, so the ranks together see exactly the single-process stream. `position` counts the global
    batches drawn; subclasses put it in their state."""

    def __init__(self, batch_size: int, seed: int, rank: int = 0, world_size: int = 1):
        if batch_size < 1:
            raise ValueError(f"batch_size must be >= 1, got {batch_size}")
        if seed < 0:
            raise ValueError(f"seed must be >= 0, got {seed}")
        if world_size < 1 or not 0 <= rank < world_size:
            raise ValueError(f"rank {rank} is not in 0..world_size-1 (world_size {world_size})")
        if batch_size % world_size:
            raise ValueError(f"global batch {batch_size} does not split evenly over {world_size} ranks")
        self.batch_size, self.seed = int(batch_size), int(seed)
        self.rank, self.world_size = int(rank), int(world_size)
        self.position = 0  # global batches drawn so far

    def global_batch(self, b: int) -> np.ndarray:
        raise NotImplementedError

    def __iter__(self) -> Iterator[np.ndarray]:
        return self

    def __next__(self) -> np.ndarray:
        batch = self.global_batch(self.position)
        self.position += 1
        part = self.batch_size // self.world_size
        return batch[self.rank * part : (self.rank + 1) * part]


class BatchSampler(ShardedBatches):
    """Seeded, infinite, resumable batches of indices 0..n-1, sharded over DDP ranks (`ShardedBatches`).

    The index stream is perm_0 ++ perm_1 ++ ..., perm_e a permutation of 0..n-1 drawn from (seed, e);
    global batch b is elements b*batch_size .. (b+1)*batch_size - 1 of it (every batch full; an epoch's
    tail continues into the next epoch). The state is the number of global batches drawn.
    """

    def __init__(self, n: int, batch_size: int, seed: int, rank: int = 0, world_size: int = 1):
        if n < 1:
            raise ValueError(f"BatchSampler needs n >= 1 items, got {n}")
        super().__init__(batch_size, seed, rank, world_size)
        self.n = int(n)
        self._perms: dict[int, np.ndarray] = {}

    def _perm(self, epoch: int) -> np.ndarray:
        if epoch not in self._perms:
            if len(self._perms) > 2:
                self._perms.pop(min(self._perms))
            self._perms[epoch] = np.random.default_rng([self.seed, epoch]).permutation(self.n)
        return self._perms[epoch]

    def global_batch(self, b: int) -> np.ndarray:
        """(batch_size,) int64 indices of global batch b."""
        start = b * self.batch_size
        out = np.empty(self.batch_size, dtype=np.int64)
        filled = 0
        while filled < self.batch_size:
            s = start + filled
            epoch, pos = divmod(s, self.n)
            take = min(self.n - pos, self.batch_size - filled)
            out[filled : filled + take] = self._perm(epoch)[pos : pos + take]
            filled += take
        return out

    @property
    def epoch(self) -> int:
        """The epoch the next batch starts in."""
        return self.position * self.batch_size // self.n

    def state_dict(self) -> dict[str, int]:
        return {"n": self.n, "batch_size": self.batch_size, "seed": self.seed, "position": self.position}

    def load_state_dict(self, state: Mapping[str, int]) -> None:
        """Continue from a saved state; n, batch_size and seed must be those it was saved with."""
        for key in ("n", "batch_size", "seed"):
            if int(state[key]) != getattr(self, key):
                raise ValueError(
                    f"BatchSampler state has {key}={state[key]}, this sampler {getattr(self, key)} "
                    "(a resumed run must sample the same way)"
                )
        self.position = int(state["position"])
