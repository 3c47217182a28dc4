"""The loop: window means, the exact step of a NaN, checkpoint cadence, rank-0 samples."""

from __future__ import annotations

import math

import numpy as np
import pytest
import torch

from wganvo.data.pairs import BatchSampler, PairDataset
from wganvo.errors import TrainingError
from wganvo.training.checkpoint import list_checkpoints
from wganvo.training.distributed import DistContext
from wganvo.training.feed import Feed
from wganvo.training.loop import MemoryLogger, Schedule, TrainState, run_loop

CTX = DistContext(rank=0, world_size=1, local_rank=0, device=torch.device("cpu"))


def _state(world) -> TrainState:
    frames, _ = world
    ds = PairDataset([frames / "00.arrow"])
    layer = torch.nn.Linear(2, 1)
    return TrainState(
        modules={"critic": layer},
        optimizers={"pose": torch.optim.SGD(layer.parameters(), lr=0.1)},
        feed=Feed(ds, BatchSampler(len(ds), 4, 0), CTX.device),
        config={},
        identity={},
    )


def test_window_means_and_checkpoint_cadence(world, tmp_path):
    state = _state(world)
    logger = MemoryLogger()
    schedule = Schedule(total=7, log_every=3, checkpoint_every=5)
    run_loop(
        lambda step: {"loss": torch.tensor(float(step))},
        state,
        schedule,
        CTX,
        tmp_path,
        logger,
        "test",
        sample_fn=lambda: np.zeros((4, 4), np.uint8),
    )
    assert [s for s, _ in logger.metrics] == [3, 6, 7]
    assert logger.series("loss") == [2.0, 5.0, 7.0]  # means over steps 1-3, 4-6, 7
    assert [s for s, _ in list_checkpoints(tmp_path)] == [5, 7]  # every 5 and the last step
    assert logger.images == []  # sample_every 0: no samples


def test_nan_names_its_step_and_no_later_checkpoint_is_written(world, tmp_path):
    state = _state(world)

    def step_fn(step):
        return {"critic_loss": torch.tensor(math.nan if step == 7 else 1.0), "other": torch.tensor(0.0)}

    with pytest.raises(TrainingError) as e:
        run_loop(
            step_fn,
            state,
            Schedule(total=20, log_every=10, checkpoint_every=5),
            CTX,
            tmp_path,
            MemoryLogger(),
            "pretrain",
        )
    message = str(e.value)
    assert message.startswith("pretrain: critic_loss is nan at step 7; training stopped (the last good checkpoint is")
    assert message.endswith("step_0000005.pt)")
    assert [s for s, _ in list_checkpoints(tmp_path)] == [5]


def test_metrics_missing_on_some_steps_are_averaged_where_present(world, tmp_path):
    state = _state(world)
    logger = MemoryLogger()

    def step_fn(step):
        out = {"pose_loss": torch.tensor(1.0)}
        if step % 2 == 0:
            out["generator_loss"] = torch.tensor(float(step))
        return out

    run_loop(step_fn, state, Schedule(total=4, log_every=4, checkpoint_every=100), CTX, tmp_path, logger, "t")
    assert logger.series("generator_loss") == [3.0]  # steps 2 and 4
    assert logger.series("pose_loss") == [1.0]
