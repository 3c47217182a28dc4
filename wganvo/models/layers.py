"""What the generator and the critic share: the width multiplier and the weight initialisation."""

from __future__ import annotations

import torch
from torch import nn
from torch.nn import functional as F

# Channel counts of the paper's network (width 1.0), Sec. 3 / Fig. 2.
GENERATOR_CHANNELS: tuple[int, ...] = (512, 256, 128, 64)  # after the linear layer, then each deconv
CRITIC_CHANNELS: tuple[int, ...] = (64, 128, 256, 512, 512)  # the five stride-2 convolutions
POSE_HIDDEN = 512  # the two hidden layers of the pose head
KERNEL = 5  # every (transposed) convolution is 5x5, stride 2 (DCGAN / WGAN-GP)


def scaled(channels: int, width: float) -> int:
    """`channels` scaled by the width multiplier (at least 1): 1.0 is the paper's network."""
    return max(1, int(round(channels * width)))


class ChannelLayerNorm(nn.Module):
    """Layer norm over (C, H, W) per sample with a gain and bias per channel, (B, C, H, W) -> same.

    The authors' critic normalises like this (their TensorFlow `Layernorm` keeps one scale and
    offset per channel); `nn.LayerNorm([C, H, W])` normalises the same way but learns a gain and
    bias per element.
    """

    def __init__(self, channels: int, eps: float = 1e-5):
        super().__init__()
        self.eps = eps
        self.weight = nn.Parameter(torch.ones(channels))
        self.bias = nn.Parameter(torch.zeros(channels))

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        B, C, H, W = x.shape
        x = F.layer_norm(x, (C, H, W), eps=self.eps)
        return x * self.weight[:, None, None] + self.bias[:, None, None]


def init_weights(module: nn.Module, std: float) -> None:
    """N(0, std) weights and zero biases for (transposed) convolutions and linear layers; norm
    layers start as the identity (scale 1, shift 0), as in the DCGAN and WGAN-GP code."""
    for m in module.modules():
        if isinstance(m, nn.Conv2d | nn.ConvTranspose2d | nn.Linear):
            nn.init.normal_(m.weight, 0.0, std)
            if m.bias is not None:
                nn.init.zeros_(m.bias)
        elif isinstance(m, nn.BatchNorm2d | nn.LayerNorm | ChannelLayerNorm):
            if m.weight is not None:
                nn.init.ones_(m.weight)
            if m.bias is not None:
                nn.init.zeros_(m.bias)
