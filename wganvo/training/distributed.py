"""Data-parallel training under `torchrun --nproc-per-node N` (DistributedDataParallel).

`init_distributed` reads torchrun's environment (RANK, WORLD_SIZE, LOCAL_RANK, MASTER_ADDR/PORT)
and joins the process group: NCCL on CUDA, gloo on the CPU. Without torchrun it is a single
process of rank 0. Every rank builds the same models from the same seed (DDP also broadcasts
rank 0's weights), draws its own shard of every global batch (pairs.BatchSampler), and DDP
averages the gradients, so the update equals that of the whole batch on one device. Only rank 0
logs and writes files.
"""

from __future__ import annotations

import os
from dataclasses import dataclass
from typing import Any

import torch
import torch.distributed as dist
from torch.nn.parallel import DistributedDataParallel as DDP

from wganvo.device import resolve_device


@dataclass(frozen=True)
class DistContext:
    rank: int
    world_size: int
    local_rank: int
    device: torch.device

    @property
    def is_main(self) -> bool:
        return self.rank == 0

    @property
    def distributed(self) -> bool:
        return self.world_size > 1


def init_distributed(device_name: str) -> DistContext:
    """The process's place in the job; joins the process group when started by torchrun."""
    world = int(os.environ.get("WORLD_SIZE", "1"))
    rank = int(os.environ.get("RANK", "0"))
    local = int(os.environ.get("LOCAL_RANK", "0"))
    device = resolve_device(device_name, local)
    if world > 1 and not dist.is_initialized():
        if device.type == "cuda":
            torch.cuda.set_device(device)
        dist.init_process_group(backend="nccl" if device.type == "cuda" else "gloo")
    return DistContext(rank=rank, world_size=world, local_rank=local, device=device)


def wrap(module: torch.nn.Module, ctx: DistContext, find_unused: bool = False) -> torch.nn.Module:
    """DistributedDataParallel(module) in a distributed job, else the module itself.

    find_unused: the critic's steps use one of its heads only (value or pose).
    """
    if not ctx.distributed:
        return module
    ids = [ctx.device.index] if ctx.device.type == "cuda" else None
    if ctx.device.type == "cuda":  # batch statistics over the global batch (SyncBatchNorm is CUDA-only)
        module = torch.nn.SyncBatchNorm.convert_sync_batchnorm(module)
    return DDP(module, device_ids=ids, find_unused_parameters=find_unused)


def mean_across_ranks(values: torch.Tensor, ctx: DistContext) -> torch.Tensor:
    """The element-wise mean of `values` over all ranks (a NaN on any rank stays a NaN)."""
    if not ctx.distributed:
        return values
    out = values.clone()
    dist.all_reduce(out, op=dist.ReduceOp.SUM)
    return out / ctx.world_size


def gather_objects(obj: Any, ctx: DistContext) -> list[Any]:
    """[obj of rank 0, obj of rank 1, ...] on every rank."""
    if not ctx.distributed:
        return [obj]
    out: list[Any] = [None] * ctx.world_size
    dist.all_gather_object(out, obj)
    return out


def barrier(ctx: DistContext) -> None:
    if ctx.distributed:
        dist.barrier()
