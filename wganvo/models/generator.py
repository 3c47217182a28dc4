"""The WGANVO generator: a noise vector to a whole pair of consecutive frames (paper, Sec. 3, Fig. 2).

z (z_dim, standard normal) -> Linear -> 512 x 6 x 8, BatchNorm, ReLU -> four 5x5 stride-2 transposed
convolutions: to 256, 128 and 64 channels (each with BatchNorm, ReLU), then to 2 x 96 x 128, tanh.
The two output channels are frame i and frame j, in [-1, 1] like the critic's input. Channel counts
scale with `ModelConfig.width` (1.0 = the paper).
"""

from __future__ import annotations

from typing import cast

import torch
from torch import nn

from wganvo.config import ModelConfig
from wganvo.models.layers import GENERATOR_CHANNELS, KERNEL, init_weights, scaled

IMAGE_SIZE = (96, 128)  # height, width of the network's frames (paper, Sec. 4.1)
BASE_SIZE = (6, 8)  # 96 x 128 halved four times


def _upsample(c_in: int, c_out: int) -> nn.ConvTranspose2d:
    # padding 2 + output_padding 1 doubles the size exactly: (H - 1) * 2 - 4 + 5 + 1 = 2H.
    return nn.ConvTranspose2d(c_in, c_out, KERNEL, stride=2, padding=2, output_padding=1)


class Generator(nn.Module):
    """generator(z (B, z_dim)) -> pairs (B, 2, 96, 128) in [-1, 1]."""

    def __init__(self, cfg: ModelConfig):
        super().__init__()
        self.cfg = cfg
        c0, c1, c2, c3 = (scaled(c, cfg.width) for c in GENERATOR_CHANNELS)
        self.base_channels = c0
        self.project = nn.Linear(cfg.z_dim, c0 * BASE_SIZE[0] * BASE_SIZE[1])
        self.project_norm = nn.BatchNorm2d(c0)
        self.blocks = nn.Sequential(
            _upsample(c0, c1),
            nn.BatchNorm2d(c1),
            nn.ReLU(inplace=True),  # 12 x 16
            _upsample(c1, c2),
            nn.BatchNorm2d(c2),
            nn.ReLU(inplace=True),  # 24 x 32
            _upsample(c2, c3),
            nn.BatchNorm2d(c3),
            nn.ReLU(inplace=True),  # 48 x 64
            _upsample(c3, 2),  # 96 x 128, frames i and j
        )
        init_weights(self, cfg.init_std)

    def forward(self, z: torch.Tensor) -> torch.Tensor:
        B, Z = z.shape
        h = self.project(z).view(B, self.base_channels, *BASE_SIZE)  # (B, 512w, 6, 8)
        if cast(nn.ConvTranspose2d, self.blocks[0]).weight.is_contiguous(memory_format=torch.channels_last):
            h = h.contiguous(memory_format=torch.channels_last)  # NHWC weights (train.channels_last): NHWC throughout
        h = torch.relu(self.project_norm(h))
        return torch.tanh(self.blocks(h))  # (B, 2, 96, 128)
