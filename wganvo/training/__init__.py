"""Losses, training loops and checkpoints; and how torch's CPU threads wait (no torch import here).

torch's CPU kernels run in OpenMP parallel regions (GNU libgomp in the pip wheels; MKL's GEMMs
too). Between regions, libgomp's idle threads spin by default, up to GOMP_SPINCOUNT = 300k rounds of
a pause loop: milliseconds on current x86 cores. A narrow-network
step is hundreds of short regions, so on a machine where anything else runs (another stage, a
`dvc exp run --queue` worker, the test suite) a spinning thread holds its core while the thread it
waits for is descheduled, for up to a scheduler slice per region. Measured on 2 shared cores, a
pose step of the CPU profile at 2 threads: 80-900 ms spinning, 42-47 ms passive (bench_train.py),
with bitwise the same results: the policy changes how threads wait, never how work is split.

`prefer_passive_wait()` makes idle threads sleep unless the user chose a policy (OMP_WAIT_POLICY or
GOMP_SPINCOUNT set). libgomp reads its environment once, when torch is first imported, so this runs
when `wganvo.training` is imported, which the training code and the evaluation module do before torch.
"""

from __future__ import annotations

import os

POLICY_KEYS = ("OMP_WAIT_POLICY", "GOMP_SPINCOUNT")


def prefer_passive_wait() -> None:
    """OMP_WAIT_POLICY=PASSIVE unless a wait policy is set already (no effect once torch is loaded)."""
    if not any(k in os.environ for k in POLICY_KEYS):
        os.environ["OMP_WAIT_POLICY"] = "PASSIVE"


prefer_passive_wait()
