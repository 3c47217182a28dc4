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


def is_channels_last(x: torch.Tensor) -> bool:
    """True for a 4-d tensor stored NHWC (train.channels_last) and not also NCHW-contiguous."""
    return x.dim() == 4 and not x.is_contiguous() and x.is_contiguous(memory_format=torch.channels_last)


def _nhwc_layer_norm(x: torch.Tensor, weight: torch.Tensor | None, bias: torch.Tensor | None, eps: float):
    """Layer norm over (C, H, W) of an NHWC tensor, computed on its (B, H, W, C) view so the result
    stays NHWC: `F.layer_norm` on the NCHW shape would copy the tensor into NCHW order and back (the
    per-sample statistics are the same; only the order of the sums differs)."""
    B, C, H, W = x.shape
    w = None if weight is None else weight.permute(1, 2, 0)  # (C, H, W) -> (H, W, C)
    b = None if bias is None else bias.permute(1, 2, 0)
    return F.layer_norm(x.permute(0, 2, 3, 1), (H, W, C), w, b, eps).permute(0, 3, 1, 2)


class ElementLayerNorm(nn.LayerNorm):
    """`nn.LayerNorm([C, H, W])` (a gain and bias per element) that keeps an NHWC input NHWC; an
    NCHW input takes nn.LayerNorm's own path."""

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        if is_channels_last(x):
            return _nhwc_layer_norm(x, self.weight, self.bias, self.eps)
        return super().forward(x)


class LeakyReLU(nn.LeakyReLU):
    """`nn.LeakyReLU`, in place only on a tensor that is not a view. The NHWC layer norm returns a
    permuted view of its result; an in-place op on a view makes autograd rebuild the gradient of the
    whole base with copies in the other layout (a 1.5M-element activation gradient then costs 16 ms
    instead of 0.5). Out of place gives the same values, bit for bit."""

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return F.leaky_relu(x, self.negative_slope, inplace=self.inplace and not x._is_view())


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
        if is_channels_last(x):
            x = _nhwc_layer_norm(x, None, None, self.eps)
        else:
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
