"""H-Nets (Table I): the Pix2Pix pipeline with a rotation-equivariant generator.

The paper used harmonic networks (continuous rotation equivariance from circular-harmonic
filters). Here the generator is equivariant to the cyclic group C_N of N quarter-turn
multiples (N = ``group_order`` in {1, 2, 4}; default C_4), built from our own group
convolutions, exact (no filter interpolation): a lifting convolution turns the input's
channels into regular C_N fields (one feature map per rotation, each computed with the
filter rotated by that element), group convolutions map fields to fields with filters
rotated and cyclically shifted over the rotation axis, and the output is the mean over the
rotations of one field, so rotating the input by 90 degrees rotates the synthetic image by
90 degrees. Norms share statistics and affine weights over whole fields, down- and
up-sampling use 4 x 4 kernels at stride 2 (a grid symmetric under rotation for even sizes),
paddings are zero or reflect (both commute with rotation). The layout follows RSL-Net's
generator (stem, ``num_down`` downs, ``num_res_blocks`` ResNet blocks, ups, output) with
widths / sqrt(N) fields, which gives about the same number of parameters (x N activations).

Feature layout: (B, F * N, H, W), channel f * N + r is field f at rotation r. Rotating the
input by one group element (``rotate_fields``) rotates every map and shifts r by one.
"""

from __future__ import annotations

import math

import torch
import torch.nn.functional as F
from torch import nn

from ..errors import ConfigError, ShapeError
from ..net.config import NetConfig
from ..net.layers import pad_to_multiple
from .common import BaselineConfig
from .pix2pix import Pix2Pix

__all__ = ["LiftingConv", "GroupConv", "FieldNorm", "EquivariantGenerator", "HNets", "rotate_fields"]

GROUP_ORDERS = (1, 2, 4)


def _check_order(n: int) -> int:
    if n not in GROUP_ORDERS:
        raise ConfigError(f"hnets: group_order must be one of {GROUP_ORDERS} (exact rotations), got {n}")
    return 4 // n  # quarter turns per group element


def rotate_fields(x: torch.Tensor, r: int, group_order: int) -> torch.Tensor:
    """The action of rotation element r (r * 360 / N degrees, counter-clockwise as seen) on
    regular fields (B, F * N, H, W): every map rotated, rotation index shifted by r."""
    quarter = _check_order(group_order)
    b, c = x.shape[:2]
    y = torch.rot90(x, r * quarter, dims=(-2, -1))
    side = y.shape[-2:]
    y = torch.roll(y.reshape(b, c // group_order, group_order, *side), r, dims=2)
    return y.reshape(b, c, *side)


def _pad(x: torch.Tensor, p: int, mode: str) -> tuple[torch.Tensor, int]:
    """Reflect padding done explicitly (returns conv padding 0); zeros left to the conv."""
    if mode == "reflect" and p:
        return F.pad(x, (p, p, p, p), mode="reflect"), 0
    return x, p


class LiftingConv(nn.Module):
    """Plain channels (B, C_in, H, W) -> regular fields (B, F * N, H', W')."""

    def __init__(
        self,
        in_channels: int,
        out_fields: int,
        kernel: int,
        group_order: int,
        stride: int = 1,
        padding: int = 0,
        padding_mode: str = "zeros",
    ) -> None:
        super().__init__()
        self.quarter, self.n = _check_order(group_order), group_order
        self.stride, self.padding, self.padding_mode = stride, padding, padding_mode
        self.weight = nn.Parameter(torch.empty(out_fields, in_channels, kernel, kernel))
        self.bias = nn.Parameter(torch.zeros(out_fields))
        nn.init.kaiming_uniform_(self.weight, a=math.sqrt(5))

    def full_weight(self) -> torch.Tensor:
        w = torch.stack([torch.rot90(self.weight, r * self.quarter, (-2, -1)) for r in range(self.n)], 1)
        return w.flatten(0, 1)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        x, p = _pad(x, self.padding, self.padding_mode)
        return F.conv2d(x, self.full_weight(), self.bias.repeat_interleave(self.n), self.stride, p)


class GroupConv(nn.Module):
    """Regular fields (B, F_in * N, H, W) -> regular fields (B, F_out * N, H', W'); with
    ``transposed`` a transposed convolution (the adjoint of an equivariant one, equivariant)."""

    def __init__(
        self,
        in_fields: int,
        out_fields: int,
        kernel: int,
        group_order: int,
        stride: int = 1,
        padding: int = 0,
        padding_mode: str = "zeros",
        transposed: bool = False,
    ) -> None:
        super().__init__()
        self.quarter, self.n = _check_order(group_order), group_order
        self.stride, self.padding, self.padding_mode = stride, padding, padding_mode
        self.transposed = transposed
        rows, cols = (in_fields, out_fields) if transposed else (out_fields, in_fields)
        self.weight = nn.Parameter(torch.empty(rows, cols, group_order, kernel, kernel))
        self.bias = nn.Parameter(torch.zeros(out_fields))
        nn.init.kaiming_uniform_(self.weight, a=math.sqrt(5))

    def full_weight(self) -> torch.Tensor:
        """(rows * N, cols * N, k, k): output rotation r uses the base filter rotated by r
        and shifted by r along the input rotation axis."""
        w = torch.stack(
            [torch.rot90(torch.roll(self.weight, r, dims=2), r * self.quarter, (-2, -1)) for r in range(self.n)], 1
        )
        return w.flatten(0, 1).flatten(1, 2)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        bias = self.bias.repeat_interleave(self.n)
        if self.transposed:
            return F.conv_transpose2d(x, self.full_weight(), bias, self.stride, self.padding)
        x, p = _pad(x, self.padding, self.padding_mode)
        return F.conv2d(x, self.full_weight(), bias, self.stride, p)


class FieldNorm(nn.Module):
    """Normalisation of regular fields: "group" (GroupNorm whose groups hold whole fields),
    "instance" (per map) or "none"; affine weights shared by a field's N maps."""

    def __init__(self, kind: str, fields: int, group_order: int, groups: int = 8) -> None:
        super().__init__()
        if kind not in ("group", "instance", "none"):
            raise ConfigError(f"hnets: norm {kind!r} is not rotation-equivariant here; use group, instance or none")
        self.kind, self.n = kind, group_order
        g = min(groups, fields)
        while fields % g:
            g -= 1
        self.groups = fields * group_order if kind == "instance" else g
        self.weight = nn.Parameter(torch.ones(fields))
        self.bias = nn.Parameter(torch.zeros(fields))

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        if self.kind == "none":
            return x
        y = F.group_norm(x, self.groups, eps=1e-5)
        w, b = self.weight.repeat_interleave(self.n), self.bias.repeat_interleave(self.n)
        return y * w[:, None, None] + b[:, None, None]


def _block(conv: nn.Module, fields: int, n: int, norm: str, groups: int) -> nn.Sequential:
    return nn.Sequential(conv, FieldNorm(norm, fields, n, groups), nn.ReLU(inplace=True))


class EquivariantResidualBlock(nn.Module):
    """x + [gconv3 -> norm -> ReLU -> gconv3 -> norm](x), reflect padding."""

    def __init__(self, fields: int, n: int, norm: str, groups: int) -> None:
        super().__init__()
        self.body = nn.Sequential(
            GroupConv(fields, fields, 3, n, padding=1, padding_mode="reflect"),
            FieldNorm(norm, fields, n, groups),
            nn.ReLU(inplace=True),
            GroupConv(fields, fields, 3, n, padding=1, padding_mode="reflect"),
            FieldNorm(norm, fields, n, groups),
        )

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return x + self.body(x)


class EquivariantGenerator(nn.Module):
    """C_N-equivariant g: (I_R,0 (B, 1, N, N), I_S (B, C, N, N)) -> (B, 1, N, N) in [0, 1].

    Exactly equivariant to rotations by multiples of 360 / N degrees when the image side is
    a multiple of 2**num_down (otherwise the bottom/right zero padding breaks the symmetry).
    """

    def __init__(self, net: NetConfig, config: BaselineConfig) -> None:
        super().__init__()
        n = config.group_order
        _check_order(n)
        g = net.generator
        root = math.sqrt(n)
        base = config.equivariant_base_fields or max(1, round(g.base_channels / root))
        cap = config.equivariant_max_fields or max(base, round(g.max_channels / root))
        fields = [min(base * 2**i, cap) for i in range(g.num_down + 1)]
        norm, groups, k = net.norm, net.norm_groups, g.stem_kernel
        self.group_order, self.num_down = n, g.num_down
        self.satellite_channels = net.satellite_channels
        self.output_activation = g.output_activation
        self.fields = fields
        self.stem = _block(
            LiftingConv(1 + net.satellite_channels, fields[0], k, n, padding=k // 2, padding_mode="reflect"),
            fields[0],
            n,
            norm,
            groups,
        )
        self.down = nn.Sequential(
            *[
                _block(GroupConv(fields[i], fields[i + 1], 4, n, stride=2, padding=1), fields[i + 1], n, norm, groups)
                for i in range(g.num_down)
            ]
        )
        self.blocks = nn.Sequential(
            *[EquivariantResidualBlock(fields[-1], n, norm, groups) for _ in range(g.num_res_blocks)]
        )
        self.up = nn.Sequential(
            *[
                _block(
                    GroupConv(fields[i + 1], fields[i], 4, n, stride=2, padding=1, transposed=True),
                    fields[i],
                    n,
                    norm,
                    groups,
                )
                for i in reversed(range(g.num_down))
            ]
        )
        self.out = GroupConv(fields[0], 1, k, n, padding=k // 2, padding_mode="reflect")

    def features(self, x: torch.Tensor) -> torch.Tensor:
        """The last regular fields (B, fields[0] * N, H, W) before the output convolution."""
        return self.up(self.blocks(self.down(self.stem(x))))

    def forward(self, rotated: torch.Tensor, satellite: torch.Tensor) -> torch.Tensor:
        if (
            rotated.ndim != 4
            or rotated.shape[1] != 1
            or satellite.ndim != 4
            or satellite.shape[1] != self.satellite_channels
            or satellite.shape[0] != rotated.shape[0]
            or satellite.shape[-2:] != rotated.shape[-2:]
        ):
            raise ShapeError(
                f"EquivariantGenerator: expected (B, 1, N, N) and "
                f"(B, {self.satellite_channels}, N, N), got {tuple(rotated.shape)} and "
                f"{tuple(satellite.shape)}"
            )
        x, (h, w) = pad_to_multiple(torch.cat([rotated, satellite], 1), 2**self.num_down)
        y = self.out(self.features(x)).mean(1, keepdim=True)[..., :h, :w]
        if self.output_activation == "sigmoid":
            return torch.sigmoid(y)
        return y.clamp(0.0, 1.0)


class HNets(Pix2Pix):
    """Pix2Pix with ``EquivariantGenerator`` as g."""

    method = "hnets"

    def make_generator(self, net: NetConfig) -> nn.Module:
        return EquivariantGenerator(net, self.config)
