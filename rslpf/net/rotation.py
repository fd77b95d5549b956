"""The rotation selector h of RSL-Net (paper, "Rotation Selector Network").

The forward-up radar image is rotated north-up for every heading theta_k = theta0 + delta_k
of the search grid (counter-clockwise by theta_k - pi/2, as ``rslpf.radar.rotate_north_up``);
each rotated image is concatenated with the north-up satellite crop and scored by ONE shared
network (``num_down`` stride-2 convolutions, ``num_res_blocks`` ResNet blocks). All B * K
pairs go through the network in one batch. A softmax over headings gives alpha (B, K); the
output is the alpha-weighted sum of the rotated images at full size, and the heading
estimate is the heading of the largest alpha.

The paper sums the last feature map over H, W and C. Here the last ResNet block is followed
by a ReLU and a 1 x 1 convolution to one channel before the (mean) spatial sum: a sum over
C of a learned per-channel weighting, equivalent up to a constant. Without the nonlinearity
the sum of a normalised ResNet block output is a constant and the blocks could not affect
the score.

Scoring may run on a downsampled pair (``RotationSelectorConfig.input_size``): picking a
heading needs far less detail than generating an image.
"""

from __future__ import annotations

from dataclasses import dataclass

import torch
import torch.nn.functional as F
from torch import nn

from ..errors import ShapeError
from ..geometry import wrap_angle
from .config import NetConfig
from .layers import ResidualBlock, conv_norm_act, standardise
from .warp import rotate_north_up_many

__all__ = ["RotationSelector", "RotationResult", "heading_grid"]


def heading_grid(config: NetConfig, device: torch.device | None = None) -> torch.Tensor:
    """The default heading offsets delta (K,) radians: k * step for |k * step| <= range."""
    k = config.num_headings
    idx = torch.arange(k, dtype=torch.float32, device=device) - (k - 1) / 2
    return idx * config.heading_step_rad


@dataclass
class RotationResult:
    """What h produces for a batch: ``alpha`` (B, K) softmax over headings, ``logits``
    (B, K), ``deltas`` (B, K) heading offsets and ``headings`` (B, K) = wrap(theta0 + delta),
    radians; ``rotated`` (B, 1, N, N)
    the alpha-weighted north-up radar image, ``heading`` (B,) the argmax heading and
    ``index`` (B,) its position in the grid."""

    alpha: torch.Tensor
    logits: torch.Tensor
    deltas: torch.Tensor
    headings: torch.Tensor
    rotated: torch.Tensor
    heading: torch.Tensor
    index: torch.Tensor


class RotationSelector(nn.Module):
    """h: (forward-up radar (B, 1, N, N), satellite crop (B, C, N, N), prior heading (B,))
    -> RotationResult."""

    def __init__(self, config: NetConfig) -> None:
        super().__init__()
        cfg = config.rotation
        self.input_size = config.rotation_input_size
        self.image_size = config.image_size
        self.standardise_inputs = config.standardise_inputs
        chans = [min(cfg.base_channels * 2**i, cfg.max_channels) for i in range(cfg.num_down)]
        in_ch = 1 + config.satellite_channels
        self.down = nn.Sequential(
            *[
                conv_norm_act(c_in, c_out, 3, 2, config.norm, config.norm_groups)
                for c_in, c_out in zip([in_ch] + chans[:-1], chans, strict=True)
            ]
        )
        width = chans[-1] if chans else in_ch
        self.blocks = nn.Sequential(
            *[
                ResidualBlock(width, config.norm, config.norm_groups, padding_mode="zeros")
                for _ in range(cfg.num_res_blocks)
            ]
        )
        self.head = nn.Sequential(nn.ReLU(), nn.Conv2d(width, 1, 1))
        self.register_buffer("default_deltas", heading_grid(config), persistent=False)

    def score(self, rotated_small: torch.Tensor, satellite_small: torch.Tensor) -> torch.Tensor:
        """Logits (B, K) for rotated radar images (B, K, 1, n, n) against crops (B, C, n, n)."""
        b, k, _, n, _ = rotated_small.shape
        sat = satellite_small.unsqueeze(1).expand(b, k, *satellite_small.shape[1:])
        pair = torch.cat([rotated_small, sat], 2).reshape(b * k, -1, n, n)
        if self.standardise_inputs:
            pair = standardise(pair)
        feat = self.head(self.blocks(self.down(pair)))
        return feat.mean(dim=(1, 2, 3)).reshape(b, k)

    def grid(
        self, radar: torch.Tensor, prior_heading: torch.Tensor, deltas: torch.Tensor | None = None
    ) -> tuple[torch.Tensor, torch.Tensor]:
        """The heading offsets (B, K) and headings theta0 + delta (B, K), radians, searched for a
        batch of radar images (B, 1, N, N): ``deltas`` (K,) or (B, K), default the config's grid."""
        b = radar.shape[0]
        theta0 = torch.as_tensor(prior_heading, dtype=radar.dtype, device=radar.device).reshape(-1)
        if theta0.numel() == 1 and b > 1:
            theta0 = theta0.expand(b)
        d = self.default_deltas if deltas is None else deltas.to(radar.device, radar.dtype)
        if d.ndim == 1:
            d = d.unsqueeze(0).expand(b, -1)
        if d.shape[0] != b or theta0.shape[0] != b:
            raise ShapeError(
                f"RotationSelector: prior_heading {tuple(theta0.shape)} and deltas "
                f"{tuple(d.shape)} must have batch size {b}"
            )
        return d, theta0.unsqueeze(1) + d.to(radar.dtype)

    def forward(
        self,
        radar: torch.Tensor,
        satellite: torch.Tensor,
        prior_heading: torch.Tensor,
        deltas: torch.Tensor | None = None,
    ) -> RotationResult:
        """Score every heading theta0 + delta and soft-select the north-up radar image.

        Args:
            radar: (B, 1, N, N) forward-up Cartesian radar image.
            satellite: (B, C, N, N) north-up crop at the same resolution.
            prior_heading: (B,) theta0, radians.
            deltas: heading offsets (K,) or (B, K) radians; default the config's grid.
        """
        b = radar.shape[0]
        if radar.ndim != 4 or radar.shape[1] != 1 or satellite.ndim != 4 or satellite.shape[0] != b:
            raise ShapeError(
                f"RotationSelector: expected radar (B, 1, N, N) and satellite (B, C, N, N), got "
                f"{tuple(radar.shape)} and {tuple(satellite.shape)}"
            )
        d, headings = self.grid(radar, prior_heading, deltas)

        if self.input_size != radar.shape[-1]:
            radar_small = F.interpolate(radar, size=self.input_size, mode="area")
            sat_small = F.interpolate(satellite, size=self.input_size, mode="area")
        else:
            radar_small, sat_small = radar, satellite
        small = rotate_north_up_many(radar_small, headings)
        logits = self.score(small, sat_small)
        alpha = torch.softmax(logits, dim=1)
        full = small if radar_small is radar else rotate_north_up_many(radar, headings)
        rotated = torch.einsum("bk,bkchw->bchw", alpha, full)
        index = alpha.argmax(dim=1)
        heading = torch.gather(headings, 1, index.unsqueeze(1)).squeeze(1)
        return RotationResult(alpha, logits, d, wrap_angle(headings), rotated, wrap_angle(heading), index)
