"""Batches for the training loops: pair-dataset gathers turned into tensors on the device.

`Feed` draws index batches from a `pairs.BatchSampler` (or the `mixing.ShareSampler` of a real share),
gathers them from the memory-mapped `PairDataset` and moves them to the device (uint8 images cross
the bus, the float conversion happens on the device; pinned memory and non_blocking copies on CUDA). With
`prefetch` > 0 a background thread gathers that many batches ahead, overlapping the gather with the step. The
sampler is advanced in the caller's thread, and `state_dict()` is the sampler's state as of the
batches handed out, so a checkpoint resumes with the very next batch even while some are
prefetched.
"""

from __future__ import annotations

import queue
import threading
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

import numpy as np
import torch

from wganvo.data.pairs import BatchSampler, PairBatch, PairDataset
from wganvo.device import to_device
from wganvo.models.critic import images_to_input
from wganvo.training.mixing import ShareSampler


@dataclass
class Batch:
    """One batch on the device."""

    x: torch.Tensor  # (B, 2, 96, 128) float32 in [-1, 1]
    t: torch.Tensor  # (B, 3)
    q: torch.Tensor  # (B, 4), w >= 0
    K: torch.Tensor  # (B, 3, 3)
    points: torch.Tensor | None  # (B, P, 3) frame j's points in camera-j coordinates
    mask: torch.Tensor | None  # (B, P) bool

    def __len__(self) -> int:
        return int(self.x.shape[0])


def batch_to_device(pb: PairBatch, device: torch.device, channels_last: bool = False) -> Batch:
    """A numpy PairBatch as a device Batch (images converted to [-1, 1] on the device)."""
    images = to_device(torch.from_numpy(pb.images), device, channels_last)
    return Batch(
        x=images_to_input(images),
        t=to_device(torch.from_numpy(pb.t), device),
        q=to_device(torch.from_numpy(pb.q), device),
        K=to_device(torch.from_numpy(pb.K), device),
        points=None if pb.points is None else to_device(torch.from_numpy(pb.points), device),
        mask=None if pb.mask is None else to_device(torch.from_numpy(pb.mask), device),
    )


class Feed:
    """An endless stream of device batches from `dataset` in the order of `sampler`."""

    def __init__(
        self,
        dataset: PairDataset,
        sampler: BatchSampler | ShareSampler,
        device: torch.device,
        channels_last: bool = False,
        prefetch: int = 0,
    ):
        self.dataset = dataset
        self.sampler = sampler
        self.device = device
        self.channels_last = channels_last
        self.prefetch = max(0, int(prefetch))
        self._states: list[dict[str, Any]] = []  # sampler state before each prefetched batch
        self._queue: queue.Queue | None = None
        self._thread: threading.Thread | None = None
        self._work: queue.Queue | None = None

    # The sampler runs here; only the gathering runs in the background thread.
    def _draw(self) -> np.ndarray:
        self._states.append(self.sampler.state_dict())
        return next(self.sampler)

    def _start(self) -> None:
        work: queue.Queue = queue.Queue()
        results: queue.Queue = queue.Queue()
        self._work, self._queue = work, results

        def worker() -> None:
            while True:
                idx = work.get()
                if idx is None:
                    return
                try:
                    results.put(self.dataset.batch(idx))
                except BaseException as e:  # handed to the consumer, which raises it
                    results.put(e)

        self._thread = threading.Thread(target=worker, name="wganvo-feed", daemon=True)
        self._thread.start()
        for _ in range(self.prefetch):
            work.put(self._draw())

    def next_batch(self) -> Batch:
        if self.prefetch == 0:
            return batch_to_device(self.dataset.batch(next(self.sampler)), self.device, self.channels_last)
        if self._thread is None:
            self._start()
        assert self._work is not None and self._queue is not None  # started above
        self._work.put(self._draw())
        item = self._queue.get()
        self._states.pop(0)
        if isinstance(item, BaseException):
            raise item
        return batch_to_device(item, self.device, self.channels_last)

    def state_dict(self) -> dict[str, Any]:
        """The sampler's state after the last batch handed out (prefetched ones not counted)."""
        if self._states:
            return dict(self._states[0])
        return self.sampler.state_dict()

    def load_state_dict(self, state: Mapping[str, Any]) -> None:
        if self._thread is not None:
            raise RuntimeError("Feed.load_state_dict must come before the first batch")
        self.sampler.load_state_dict(state)

    def close(self) -> None:
        if self._thread is not None and self._work is not None:
            self._work.put(None)
            self._thread.join(timeout=10)
            self._thread = None
