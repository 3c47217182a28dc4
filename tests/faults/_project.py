"""A tiny project for the hostile-input generators: two rendered stereo sequences (00, 03), their
frames tables and mirrors, a fold-03 pose model whose provenance says it trained on 00 and 00m."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import torch

from tests.evaluation import _plane_world
from wganvo.config import FeaturesConfig, ModelConfig, PreprocessConfig
from wganvo.data.frames import open_frames
from wganvo.data.identity import frame_digests, pack_digests, short, table_identity
from wganvo.data.keypoints import detect_sequence
from wganvo.data.mirror import mirror_table
from wganvo.data.preprocess import preprocess_sequence
from wganvo.models import Critic, save_pose_model

SIZE = (240, 100)
CROP = (200, 90)
PARAMS = f"""\
folds: ['03']
data:
  sequences: ['00', '03']
preprocess:
  crop: [{CROP[0]}, {CROP[1]}]
train:
  device: cpu
runs: [wganvo_L_beta]
evaluate:
  batch: 8
  timing_frames: 2
  warmup: 1
  throughput_batch: 4
"""


def provenance(folder: Path, names: list[str]) -> dict:
    """What finetune's export records of the tables a model trained on (training/scaffold.py `_meta`)."""
    tables = [open_frames(folder / f"{name}.arrow") for name in names]
    digests = np.unique(np.concatenate([frame_digests(t.images) for t in tables]))
    return {"tables": [short(table_identity(t)) for t in tables], "frame_digests": pack_digests(digests)}


def build(root: Path) -> Path:
    (root / ".dvc").mkdir(parents=True)
    (root / "params.yaml").write_text(PARAMS)
    for k, (seq, n) in enumerate((("00", 12), ("03", 12))):
        poses = _plane_world.s_curve(n, 1.0, 0.012)
        _plane_world.write_sequence(root / "raw", seq, poses, size=SIZE, seed=k)
        table = root / "frames" / f"{seq}.arrow"
        preprocess_sequence(root / "raw", seq, table, PreprocessConfig(crop=CROP, workers=1))
        mirror_table(table, root / "frames" / f"{seq}m.arrow")
        detect_sequence(root / "raw", seq, root / "features" / seq, FeaturesConfig(workers=1))
    torch.manual_seed(0)
    cfg = ModelConfig(width=0.125)
    save_pose_model(
        root / "model.pt",
        Critic(cfg),
        cfg,
        {"fold": "03", "run": "wganvo_L_beta", **provenance(root / "frames", ["00", "00m"])},
    )
    return root


def errors_of(stderr: str) -> list[str]:
    return [line for line in stderr.splitlines() if line.startswith("error:")]
