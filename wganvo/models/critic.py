"""The WGANVO critic (the paper's Discriminator) with its pose head (paper, Sec. 3, Fig. 2).

Input: a pair of frames (B, 2, 96, 128) in [-1, 1], frame i first. Trunk: five 5x5 stride-2
convolutions to 64 (no normalisation), 128, 256, 512, 512 channels, LayerNorm over (C, H, W) on all
but the first (WGAN-GP forbids batch norm in the critic: the gradient penalty is per sample),
LeakyReLU 0.2; flattened to 512 x 3 x 4 = 6144 features. `model.layer_norm` picks the norm's
parameters: per element (14.63 M parameters in all at width 1.0) or per channel, as the
authors' code (14.28 M). Two heads:
- value: Linear -> 1, the critic's (unbounded) score of the pair being real;
- pose: Linear 512, ReLU, dropout, Linear 512, ReLU, dropout, Linear 7 = t (3) and q (4), q
  normalised to unit length inside the network (w first; q and -q are the same rotation, the loss
  aligns the target's sign).
Channel counts and the head width scale with `ModelConfig.width` (1.0 = the paper).
"""

from __future__ import annotations

from typing import Literal, cast

import torch
from torch import nn

from wganvo.config import ModelConfig
from wganvo.geometry.torch_ops import normalize_quaternion
from wganvo.models.layers import (
    CRITIC_CHANNELS,
    KERNEL,
    POSE_HIDDEN,
    ChannelLayerNorm,
    ElementLayerNorm,
    LeakyReLU,
    init_weights,
    scaled,
)

IMAGE_SIZE = (96, 128)  # height, width (paper, Sec. 4.1)
FEATURE_SIZE = (3, 4)  # 96 x 128 halved five times

Heads = Literal["all", "value", "pose"]


def images_to_input(images: torch.Tensor) -> torch.Tensor:
    """uint8 pairs (B, 2, 96, 128) in [0, 255] -> float32 in [-1, 1] (the network's input)."""
    if images.dtype != torch.uint8:
        raise TypeError(f"images_to_input expects uint8 images, got {images.dtype}")
    return images.float().div_(127.5).sub_(1.0)


class Critic(nn.Module):
    """critic(x (B, 2, 96, 128)) -> (value (B, 1), t (B, 3), q (B, 4) of unit length).

    `heads` skips the head a training step does not need ("value" or "pose"); the skipped
    outputs are None.
    """

    def __init__(self, cfg: ModelConfig):
        super().__init__()
        self.cfg = cfg
        channels = [scaled(c, cfg.width) for c in CRITIC_CHANNELS]
        layers: list[nn.Module] = []
        c_in, (h, w) = 2, IMAGE_SIZE
        for k, c_out in enumerate(channels):
            h, w = h // 2, w // 2
            layers.append(nn.Conv2d(c_in, c_out, KERNEL, stride=2, padding=2))
            if k > 0:  # no normalisation on the first layer (DCGAN, WGAN-GP)
                element = cfg.layer_norm == "element"
                layers.append(ElementLayerNorm([c_out, h, w]) if element else ChannelLayerNorm(c_out))
            layers.append(LeakyReLU(0.2, inplace=True))
            c_in = c_out
        assert (h, w) == FEATURE_SIZE
        self.trunk = nn.Sequential(*layers)
        self.features = c_in * h * w  # 6144 at width 1.0
        hidden = scaled(POSE_HIDDEN, cfg.width)
        self.value_head = nn.Linear(self.features, 1)
        self.pose_head = nn.Sequential(
            nn.Linear(self.features, hidden),
            nn.ReLU(inplace=True),
            nn.Dropout(cfg.dropout),
            nn.Linear(hidden, hidden),
            nn.ReLU(inplace=True),
            nn.Dropout(cfg.dropout),
            nn.Linear(hidden, 7),
        )
        init_weights(self, cfg.init_std)
        # The rotation starts near the identity instead of a random direction (the w output's
        # bias is 1): a random initial rotation makes the first reprojections (eq. 7) fly apart.
        with torch.no_grad():
            cast(nn.Linear, self.pose_head[-1]).bias[3] = 1.0

    def trunk_parameters(self) -> list[nn.Parameter]:
        return list(self.trunk.parameters())

    def value_parameters(self) -> list[nn.Parameter]:
        """Trunk and value head: what the critic's WGAN-GP optimiser updates."""
        return self.trunk_parameters() + list(self.value_head.parameters())

    def pose_parameters(self) -> list[nn.Parameter]:
        """Trunk and pose head: what the pose-regression optimiser updates."""
        return self.trunk_parameters() + list(self.pose_head.parameters())

    def forward(
        self, x: torch.Tensor, heads: Heads = "all"
    ) -> tuple[torch.Tensor | None, torch.Tensor | None, torch.Tensor | None]:
        B, C, H, W = x.shape
        f = self.trunk(x).flatten(1)  # (B, 512w * 3 * 4)
        value = self.value_head(f) if heads != "pose" else None  # (B, 1)
        t = q = None
        if heads != "value":
            out = self.pose_head(f)  # (B, 7) = t (3), q (4)
            t = out[:, :3]
            q = normalize_quaternion(out[:, 3:].float()).to(out.dtype)
        return value, t, q
