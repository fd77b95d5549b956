"""The embedding networks e_A and e_B of RSL-Net: U-Nets (pix2pix lineage).

``num_levels`` stride-2 down-convolutions (4 x 4; LeakyReLU 0.2 before each but the first,
a norm after each but the first and the innermost) and as many up-convolutions (transposed,
or bilinear x2 + 3 x 3 with ``upsample="resize"``; ReLU before, norm after all but the
last), with skip connections that concatenate each encoder level into the decoder. e_A
embeds the synthetic image (crop frame), e_B the rotated radar image (radar frame); same
architecture, separate weights.

Inputs of any size work: they are zero-padded to a multiple of 2**num_levels and the output
is cropped back, so pixel (r, c) of an embedding is at pixel (r, c) of its input, which the
correlation relies on.
"""

from __future__ import annotations

import torch
from torch import nn

from ..errors import ShapeError
from .config import NetConfig
from .layers import make_norm, pad_to_multiple, standardise, upsample_conv

__all__ = ["UNet"]


class UNet(nn.Module):
    """U-Net embedding: (B, in_channels, N, N) -> (B, out_channels, N, N)."""

    def __init__(self, config: NetConfig, in_channels: int = 1) -> None:
        super().__init__()
        cfg = config.embedding
        norm, groups = config.norm, config.norm_groups
        self.in_channels = in_channels
        self.num_levels = cfg.num_levels
        self.output_activation = cfg.output_activation
        self.standardise_inputs = config.standardise_inputs
        chans = [min(cfg.base_channels * 2**i, cfg.max_channels) for i in range(cfg.num_levels)]
        self.down = nn.ModuleList()
        for i, c_out in enumerate(chans):
            c_in = in_channels if i == 0 else chans[i - 1]
            layers: list[nn.Module] = [] if i == 0 else [nn.LeakyReLU(0.2)]
            layers.append(nn.Conv2d(c_in, c_out, 4, stride=2, padding=1))
            if 0 < i < cfg.num_levels - 1:
                layers.append(make_norm(norm, c_out, groups))
            self.down.append(nn.Sequential(*layers))
        self.up = nn.ModuleList()
        for i in reversed(range(cfg.num_levels)):
            c_in = chans[i] if i == cfg.num_levels - 1 else 2 * chans[i]
            c_out = cfg.out_channels if i == 0 else chans[i - 1]
            layers = [nn.ReLU(), upsample_conv(c_in, c_out, config.upsample)]
            if i > 0:
                layers.append(make_norm(norm, c_out, groups))
            self.up.append(nn.Sequential(*layers))

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        """Embed (B, in_channels, N, N) into (B, out_channels, N, N)."""
        if x.ndim != 4 or x.shape[1] != self.in_channels:
            raise ShapeError(f"UNet: expected (B, {self.in_channels}, H, W), got {tuple(x.shape)}")
        if self.standardise_inputs:
            x = standardise(x)
        x, (h, w) = pad_to_multiple(x, 2**self.num_levels)
        skips: list[torch.Tensor] = []
        for layer in self.down:
            x = layer(x)
            skips.append(x)
        skips.pop()  # the innermost level feeds the decoder directly
        for i, layer in enumerate(self.up):
            if i > 0:
                x = torch.cat([x, skips.pop()], 1)
            x = layer(x)
        y = x[..., :h, :w]
        if self.output_activation == "tanh":
            return torch.tanh(y)
        if self.output_activation == "sigmoid":
            return torch.sigmoid(y)
        return y
