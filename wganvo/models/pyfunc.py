"""The exported pose model as an MLflow pyfunc model: poses for image pairs, without params.yaml.

    model = mlflow.pyfunc.load_model("models:/<id>")         # or runs:/<run id>/pose_model
    poses = model.predict(pairs)        # uint8 (B, 2, 96, 128), frame i first -> float32 (B, 7)

Each output row is [t (3), q (4)] of T_i_j (metres; unit quaternion w first, w >= 0), the relative
motion of the pair as the critic's pose head estimates it. MLflow calls `_load_pyfunc` with the
logged `model.pt` (models/export.py): plain tensors, loaded with weights_only, nothing pickled.
"""

from __future__ import annotations

from importlib import metadata
from typing import Any

import numpy as np
import torch

from wganvo.errors import DataError
from wganvo.models.critic import IMAGE_SIZE, images_to_input
from wganvo.models.export import load_pose_model


class PosePredictor:
    """What `mlflow.pyfunc.load_model` returns the `predict` of."""

    def __init__(self, critic: torch.nn.Module, batch: int = 64):
        self.critic = critic.eval()
        self.batch = batch

    @torch.inference_mode()
    def predict(self, model_input: Any, params: dict[str, Any] | None = None) -> np.ndarray:
        if isinstance(model_input, dict):  # a named input, as MLflow's REST scoring may send it
            model_input = model_input.get("pairs", next(iter(model_input.values()), None))
        pairs = np.asarray(model_input)
        if pairs.dtype != np.uint8 or pairs.ndim != 4 or pairs.shape[1:] != (2, *IMAGE_SIZE):
            raise DataError(
                f"expected uint8 pairs of shape (B, 2, {IMAGE_SIZE[0]}, {IMAGE_SIZE[1]}), got {pairs.dtype} "
                f"{pairs.shape}"
            )
        out = np.empty((len(pairs), 7), np.float32)
        for start in range(0, len(pairs), self.batch):
            x = images_to_input(torch.from_numpy(np.ascontiguousarray(pairs[start : start + self.batch])))
            _, t, q = self.critic(x, heads="pose")
            out[start : start + len(x)] = torch.cat([t, q], dim=1).float().numpy()
        return out


def _load_pyfunc(data_path: str) -> PosePredictor:
    """MLflow's entry point (loader_module): the pose model file logged with the run."""
    critic, _ = load_pose_model(data_path)
    return PosePredictor(critic)


def signature():
    """uint8 pairs (-1, 2, 96, 128) in, float32 poses (-1, 7) out."""
    from mlflow.models import ModelSignature
    from mlflow.types.schema import Schema, TensorSpec

    return ModelSignature(
        inputs=Schema([TensorSpec(np.dtype(np.uint8), (-1, 2, *IMAGE_SIZE))]),
        outputs=Schema([TensorSpec(np.dtype(np.float32), (-1, 7))]),
    )


def requirements() -> list[str]:
    """What a serving environment needs: this package and torch, at the versions that logged the model."""
    out = []
    for name in ("wganvo", "torch", "numpy"):
        try:
            out.append(f"{name}=={metadata.version(name)}")
        except metadata.PackageNotFoundError:
            out.append(name)
    return out
