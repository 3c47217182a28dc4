"""Pretrain and finetune runs end to end: data, models, resume, tracking, the loop, the export.

`run_pretrain` (pretrain.py) trains the WGAN-GP of one held-out fold and writes the GAN;
`run_finetune` (finetune.py) trains one `<variant>_<loss>` run of a fold and writes the pose
model and `mlflow_run.json`. What they share is in common.py.
"""

from wganvo.training.common import RunResult, TrainingData, data_fingerprint
from wganvo.training.finetune import iterations_of, run_finetune
from wganvo.training.pretrain import run_pretrain

__all__ = ["RunResult", "TrainingData", "data_fingerprint", "iterations_of", "run_finetune", "run_pretrain"]
