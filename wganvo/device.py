"""Device and speed switches, each a param (`train.*`), so each device uses what measurably helps.

- `device`: auto (CUDA when present), cpu, cuda;
- `channels_last`: NHWC memory layout for the convolutions (faster with cuDNN on tensor cores);
- `bf16`: bfloat16 autocast for the forward passes (CUDA, or CPUs with AVX-512 bf16 or AMX; refused
  on a CPU without them, where bf16 is emulated: 29 GFLOP/s against fp32's 118 on such a Xeon);
- `fused_adam`: Adam's fused kernel (training.kinds.adam);
- `compile`: torch.compile of the critic and the generator;
- `deterministic`: PyTorch's deterministic algorithms (cuDNN and cuBLAS included) wherever it has them;
- on CUDA, batches are copied from pinned host memory with non_blocking copies.
"""

from __future__ import annotations

import contextlib
import os
from typing import TypeVar, cast

import torch

from wganvo.config import TrainConfig
from wganvo.errors import ConfigError

M = TypeVar("M", bound=torch.nn.Module)


def resolve_device(name: str, local_rank: int = 0) -> torch.device:
    """'auto' | 'cpu' | 'cuda' -> the torch device of this process (rank `local_rank` on CUDA)."""
    if name == "auto":
        name = "cuda" if torch.cuda.is_available() else "cpu"
    if name == "cuda":
        if not torch.cuda.is_available():
            raise ConfigError("train.device: 'cuda' asked for, but torch sees no CUDA device")
        return torch.device("cuda", local_rank % torch.cuda.device_count())
    if name == "cpu":
        return torch.device("cpu")
    raise ConfigError(f"train.device: expected 'auto', 'cpu' or 'cuda', got {name!r}")


def native_bf16(device: torch.device) -> bool:
    """Whether `device` computes in bf16 natively: a CUDA device that supports it, or a CPU with
    AVX512_BF16 or AMX that oneDNN may use (ONEDNN_MAX_CPU_ISA, when set, caps the instruction set)."""
    if device.type == "cuda":
        return torch.cuda.is_bf16_supported()
    if device.type != "cpu":
        return False
    isa = os.environ.get("ONEDNN_MAX_CPU_ISA", "ALL").upper()
    if isa != "ALL" and not any(k in isa for k in ("BF16", "FP16", "AMX", "AVX10")):
        return False
    return bool(torch.cpu._is_avx512_bf16_supported() or torch.cpu._is_amx_tile_supported())


def check_switches(cfg: TrainConfig, device: torch.device) -> None:
    """Refuse a switch the device cannot use well: bf16 autocast without native bf16."""
    if cfg.bf16 and not native_bf16(device):
        raise ConfigError(
            f"train.bf16: this {device.type.upper()} has no bf16 instructions (AVX512_BF16 or AMX on a CPU): "
            "autocast would emulate bf16, several times slower than float32; set train.bf16: false"
        )


def make_deterministic(enabled: bool) -> None:
    """Deterministic algorithms wherever PyTorch has them (warning, not failing, on an op without one).

    On the CPU the network's ops are deterministic already, so this changes no bit there; on CUDA it
    fixes cuDNN's convolution algorithms and cuBLAS's reduction order (its workspace must be set
    before cuBLAS starts, hence the environment variable, unless the user set one).
    """
    if not enabled:
        return
    os.environ.setdefault("CUBLAS_WORKSPACE_CONFIG", ":4096:8")
    torch.use_deterministic_algorithms(True, warn_only=True)
    torch.backends.cudnn.benchmark = False


def autocast(device: torch.device, enabled: bool) -> contextlib.AbstractContextManager:
    """bf16 autocast on `device` when enabled, else a no-op context."""
    if not enabled:
        return contextlib.nullcontext()
    return torch.autocast(device_type=device.type, dtype=torch.bfloat16)


def prepare_module(module: M, device: torch.device, cfg: TrainConfig) -> M:
    """Move to `device`, in channels_last layout when asked (weights of 4-d convolutions)."""
    module = module.to(device)
    if cfg.channels_last:
        module = module.to(memory_format=torch.channels_last)  # type: ignore[call-overload]  # torch's stubs omit it
    return module


def maybe_compile(module: torch.nn.Module, cfg: TrainConfig) -> torch.nn.Module:
    """torch.compile(module) when `train.compile`; the returned module shares the parameters."""
    if not cfg.compile:
        return module
    return cast(torch.nn.Module, torch.compile(module))  # an OptimizedModule; the stub says any callable


def to_device(array: torch.Tensor, device: torch.device, channels_last: bool = False) -> torch.Tensor:
    """A host tensor on `device`: pinned + non_blocking on CUDA; NHWC when `channels_last` (4-d)."""
    if device.type == "cuda":
        array = array.pin_memory().to(device, non_blocking=True)
    else:
        array = array.to(device)
    if channels_last and array.dim() == 4:
        array = array.contiguous(memory_format=torch.channels_last)
    return array
