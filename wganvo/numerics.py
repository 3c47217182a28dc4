"""Where CPU results may differ from one machine to another, and the switch that pins them.

On one machine, with the same thread count, a run is bitwise reproducible (same seed, same
weights; tests/training). Across CPUs it need not be: oneDNN (convolutions) and MKL (matrix
products) pick their kernels by the instruction set, the caches and the thread count, and another
kernel sums in another order, so the last bits differ. Measured here on the tiny test world, after
10 WGAN-GP iterations: capping oneDNN at AVX2 moves weights by up to 2.4e-4, MKL's AVX2 path by
2.3e-4, one thread instead of two by 2.3e-4; capping at AVX-512 without bf16/AMX (the issue's slow
Xeon) changes nothing. GAN training amplifies such differences (README: Reproducibility).

`train.portable: true` pins both libraries to their AVX2 code paths (MKL's conditional numerical
reproducibility, oneDNN's ISA cap) and the thread count, so that every x86 CPU with AVX2 computes
the same bits, at some speed. The variables must be set before torch loads its libraries: the
stages call `pin` before importing anything that imports torch.
"""

from __future__ import annotations

import os
import sys

PORTABLE_ENV = {"MKL_CBWR": "AVX2,STRICT", "ONEDNN_MAX_CPU_ISA": "AVX2"}
PORTABLE_THREADS = 2


def pin(portable: bool, threads: int) -> int:
    """Pin the numerics when `portable` (see the module docstring); returns the torch thread count to
    use (0: torch's default). A user's own MKL_CBWR / ONEDNN_MAX_CPU_ISA are kept."""
    if not portable:
        return threads
    if "torch" in sys.modules:
        raise RuntimeError("numerics.pin must run before torch is imported (its libraries read the pins once)")
    for key, value in PORTABLE_ENV.items():
        os.environ.setdefault(key, value)
    return threads or PORTABLE_THREADS
