"""Run by tests/training/test_ddp.py under `torchrun --nproc-per-node 2` (gloo on the CPU).

    ddp_worker.py FRAMES POINTS OUT

Each rank trains the tiny world's fold 03 with the real run scaffold (a WGAN-GP pretrain, then an
only_vo and a simultaneous finetune) and writes the weights it ends with to OUT/<run>/rank<r>.pt,
so the test can compare the ranks (parameters); rank 0 also writes the usual outputs and MLflow runs.
Last, an only_vo run of 40 steps in OUT/interrupted is stopped after its step-20 checkpoint, for
the test to resume in a single process.
"""

from __future__ import annotations

import dataclasses
import json
import os
import sys
from pathlib import Path

import torch

sys.path.insert(0, str(Path(__file__).resolve().parents[2]))

from tests.training.jobs import tiny_configs, tiny_job, with_steps
from wganvo.training.scaffold import train


def main() -> None:
    frames, points, out = (Path(a) for a in sys.argv[1:4])
    world = (frames, points)
    rank = int(os.environ["RANK"])
    cfg = tiny_configs()
    results = {}
    pre = tiny_job(world, out / "pretrain")
    results["pretrain"] = train(dataclasses.replace(pre, out=dataclasses.replace(pre.out, samples=None)))
    ft = dataclasses.replace(with_steps(cfg["finetune"], only_vo_L_beta=60), log_every=10, checkpoint_every=20, lr=1e-3)
    for run in ("only_vo_L_beta", "simultaneous_L_beta"):
        results[run] = train(tiny_job(world, out / run, run, finetune=ft))
    stopped = [0]

    def stop_at_20(k: int) -> None:
        stopped[0] += k
        if stopped[0] >= 20:
            raise KeyboardInterrupt  # both ranks stop after the same step

    try:
        train(
            tiny_job(world, out / "interrupted", "only_vo_L_beta", finetune=with_steps(ft, only_vo_L_beta=40)),
            progress=stop_at_20,
        )
    except KeyboardInterrupt:
        pass
    for name, result in results.items():
        (out / name).mkdir(parents=True, exist_ok=True)
        # Parameters only: BatchNorm's running statistics are per rank by design (DDP broadcasts
        # rank 0's at every forward; they only matter for rank 0's samples and export).
        params = {k: {n: p.detach() for n, p in m.named_parameters()} for k, m in result.modules.items()}
        torch.save(params, out / name / f"rank{rank}.pt")
        if rank == 0:
            (out / name / "run_id.json").write_text(json.dumps({"run_id": result.run_id}))


if __name__ == "__main__":
    main()
