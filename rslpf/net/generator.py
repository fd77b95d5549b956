"""The conditional image generator g of RSL-Net (paper, "Conditional Image Generator").

g takes the north-up rotated radar image (centred on the vehicle) and the satellite crop
(centred on the prior position), which differ only by a translation, and generates a
synthetic radar image with the radar's appearance in the crop's pose. It is the ResNet
encoder-decoder of CycleGAN/pix2pix: a stride-1 stem, ``num_down`` stride-2 convolutions,
``num_res_blocks`` ResNet blocks at the bottleneck, ``num_down`` transposed convolutions and
a stride-1 output convolution; output in [0, 1] (sigmoid, or clamp).

Inputs of any size work: they are zero-padded to a multiple of 2**num_down and the output
is cropped back, so pixel (r, c) of the output is at pixel (r, c) of the inputs.
"""

from __future__ import annotations

import torch
from torch import nn

from ..errors import ShapeError
from .config import NetConfig
from .layers import ResidualBlock, conv_norm_act, pad_to_multiple, standardise, up_conv_norm_act

__all__ = ["Generator"]


class Generator(nn.Module):
    """g: (rotated radar (B, 1, N, N), satellite crop (B, C, N, N)) -> synthetic radar
    image (B, 1, N, N) in [0, 1], in the crop's pose."""

    def __init__(self, config: NetConfig) -> None:
        super().__init__()
        cfg = config.generator
        norm, groups = config.norm, config.norm_groups
        self.num_down = cfg.num_down
        self.output_activation = cfg.output_activation
        chans = [min(cfg.base_channels * 2**i, cfg.max_channels) for i in range(cfg.num_down + 1)]
        in_ch = 1 + config.satellite_channels
        self.satellite_channels = config.satellite_channels
        self.standardise_inputs = config.standardise_inputs
        self.stem = conv_norm_act(in_ch, chans[0], cfg.stem_kernel, 1, norm, groups, padding_mode="reflect")
        self.down = nn.Sequential(
            *[conv_norm_act(chans[i], chans[i + 1], 3, 2, norm, groups) for i in range(cfg.num_down)]
        )
        self.blocks = nn.Sequential(*[ResidualBlock(chans[-1], norm, groups) for _ in range(cfg.num_res_blocks)])
        self.skip_connections = cfg.skip_connections
        self.up = nn.ModuleList(
            [
                up_conv_norm_act(chans[i + 1], chans[i], norm, groups, mode=config.upsample)
                for i in reversed(range(cfg.num_down))
            ]
        )
        self.out = nn.Conv2d(chans[0], 1, cfg.stem_kernel, padding=cfg.stem_kernel // 2, padding_mode="reflect")

    def forward(self, rotated: torch.Tensor, satellite: torch.Tensor) -> torch.Tensor:
        """Synthetic radar image (B, 1, N, N) from the north-up radar and the crop."""
        if (
            rotated.ndim != 4
            or rotated.shape[1] != 1
            or satellite.ndim != 4
            or satellite.shape[1] != self.satellite_channels
            or satellite.shape[0] != rotated.shape[0]
            or satellite.shape[-2:] != rotated.shape[-2:]
        ):
            raise ShapeError(
                f"Generator: expected rotated (B, 1, N, N) and satellite (B, "
                f"{self.satellite_channels}, N, N), got {tuple(rotated.shape)} and "
                f"{tuple(satellite.shape)}"
            )
        return self.synthesise(torch.cat([rotated, satellite], 1))

    def synthesise(self, x: torch.Tensor) -> torch.Tensor:
        """The encoder-decoder on its stacked input image (B, C_in, N, N) -> (B, 1, N, N)."""
        if self.standardise_inputs:
            x = standardise(x)
        x, (h, w) = pad_to_multiple(x, 2**self.num_down)
        x = self.stem(x)
        skips = [x]
        for layer in self.down:
            x = layer(x)
            skips.append(x)
        skips.pop()  # the bottleneck feeds the ResNet blocks directly
        x = self.blocks(x)
        for layer in self.up:
            x = layer(x)
            if self.skip_connections:
                x = x + skips.pop()
        y = self.out(x)[..., :h, :w]
        if self.output_activation == "sigmoid":
            return torch.sigmoid(y)
        return y.clamp(0.0, 1.0)
