"""Building blocks shared by the RSL-Net modules (convolutions, norms, ResNet blocks).

All blocks take and return (B, C, H, W) tensors and work in either memory format.
"""

from __future__ import annotations

import torch
import torch.nn.functional as F
from torch import nn

from ..errors import ConfigError, ShapeError

__all__ = [
    "make_norm",
    "conv_norm_act",
    "ResidualBlock",
    "up_conv_norm_act",
    "upsample_conv",
    "standardise",
    "channel_schedule",
    "pad_to_multiple",
    "count_parameters",
]


def make_norm(kind: str, channels: int, groups: int = 8) -> nn.Module:
    """A normalisation layer: "group" (GroupNorm with up to ``groups`` groups), "instance",
    "batch" or "none" (identity)."""
    if kind == "group":
        g = min(groups, channels)
        while channels % g:
            g -= 1
        return nn.GroupNorm(g, channels)
    if kind == "instance":
        return nn.InstanceNorm2d(channels, affine=True)
    if kind == "batch":
        return nn.BatchNorm2d(channels)
    if kind == "none":
        return nn.Identity()
    raise ConfigError(f"make_norm: unknown norm {kind!r}")


def conv_norm_act(
    in_ch: int,
    out_ch: int,
    kernel: int = 3,
    stride: int = 1,
    norm: str = "group",
    groups: int = 8,
    act: str = "relu",
    padding_mode: str = "zeros",
) -> nn.Sequential:
    """Conv (``kernel`` x ``kernel``, same padding, ``stride``) -> norm -> activation."""
    layers: list[nn.Module] = [
        nn.Conv2d(
            in_ch, out_ch, kernel, stride=stride, padding=kernel // 2, bias=norm == "none", padding_mode=padding_mode
        ),
        make_norm(norm, out_ch, groups),
    ]
    layers.append(_activation(act))
    return nn.Sequential(*layers)


def upsample_conv(in_ch: int, out_ch: int, mode: str = "transpose", bias: bool = True) -> nn.Module:
    """Doubles H and W exactly: "transpose" (4 x 4 stride-2 transposed convolution) or
    "resize" (bilinear x2, then a 3 x 3 convolution; no checkerboard artefacts)."""
    if mode == "transpose":
        return nn.ConvTranspose2d(in_ch, out_ch, 4, stride=2, padding=1, bias=bias)
    if mode == "resize":
        return nn.Sequential(
            nn.Upsample(scale_factor=2, mode="bilinear", align_corners=False),
            nn.Conv2d(in_ch, out_ch, 3, padding=1, bias=bias),
        )
    raise ConfigError(f"upsample_conv: unknown mode {mode!r}")


def up_conv_norm_act(
    in_ch: int, out_ch: int, norm: str = "group", groups: int = 8, act: str = "relu", mode: str = "transpose"
) -> nn.Sequential:
    """``upsample_conv`` (doubles H and W exactly) -> norm -> activation."""
    return nn.Sequential(
        upsample_conv(in_ch, out_ch, mode, bias=norm == "none"),
        make_norm(norm, out_ch, groups),
        _activation(act),
    )


def standardise(x: torch.Tensor, eps: float = 1e-3) -> torch.Tensor:
    """(B, C, H, W) scaled to zero mean and unit standard deviation per sample and channel
    (``eps`` keeps a blank image blank instead of amplifying its noise)."""
    centred = x - x.mean(dim=(-2, -1), keepdim=True)
    # The unbiased variance from the centred squares: torch's std kernel is about 6x slower on
    # CPU for the rotation selector's 45 pairs (and equal to 1e-6).
    var = centred.square().sum(dim=(-2, -1), keepdim=True) / max(x.shape[-2] * x.shape[-1] - 1, 1)
    return centred / (var.sqrt() + eps)


def _activation(act: str) -> nn.Module:
    if act == "relu":
        return nn.ReLU(inplace=True)
    if act == "lrelu":
        return nn.LeakyReLU(0.2, inplace=True)
    if act == "none":
        return nn.Identity()
    raise ConfigError(f"unknown activation {act!r}")


class ResidualBlock(nn.Module):
    """x + [conv3x3 -> norm -> ReLU -> conv3x3 -> norm](x), the CycleGAN/pix2pix ResNet block.

    ``padding_mode`` "reflect" (CycleGAN's choice: no zero frame at the borders) needs maps
    of at least 2 x 2; "zeros" works on any size.
    """

    def __init__(self, channels: int, norm: str = "group", groups: int = 8, padding_mode: str = "reflect") -> None:
        super().__init__()
        bias = norm == "none"
        self.body = nn.Sequential(
            nn.Conv2d(channels, channels, 3, padding=1, bias=bias, padding_mode=padding_mode),
            make_norm(norm, channels, groups),
            nn.ReLU(inplace=True),
            nn.Conv2d(channels, channels, 3, padding=1, bias=bias, padding_mode=padding_mode),
            make_norm(norm, channels, groups),
        )

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return x + self.body(x)


def channel_schedule(base: int, cap: int, n: int) -> list[int]:
    """Channels after each of ``n`` down-sampling steps: base * 2**(i+1), capped; starts with
    the stem's ``base``: [base, 2 base, 4 base, ..., cap] of length n + 1."""
    return [min(base * 2**i, cap) for i in range(n + 1)]


def pad_to_multiple(x: torch.Tensor, multiple: int) -> tuple[torch.Tensor, tuple[int, int]]:
    """Zero-pad (B, C, H, W) on the bottom/right to multiples of ``multiple``; returns the
    padded tensor and the original (H, W) to crop back to."""
    if x.ndim != 4:
        raise ShapeError(f"pad_to_multiple: expected (B, C, H, W), got {tuple(x.shape)}")
    h, w = x.shape[-2:]
    ph, pw = (-h) % multiple, (-w) % multiple
    if ph or pw:
        x = F.pad(x, (0, pw, 0, ph))
    return x, (h, w)


def count_parameters(module: nn.Module) -> int:
    """Number of trainable parameters."""
    return sum(p.numel() for p in module.parameters() if p.requires_grad)
