"""RS + STN (Table I): RSL-Net's h and g, then a spatial transformer registers the radar.

As ``rs_regression``, h gives I_R* and the heading and g the synthetic image I (RSL-Net's,
frozen). A localisation network (CNN + FC, ``RegressionHead``) over [I_R*, I] predicts the
offset d, which a spatial transformer applies to I_R* (``rslpf.net.warp.radar_to_crop_frame``,
bilinear, differentiable in d); the loss is the L1 between the registered radar and I, with
no pose supervision. The radar is sparse, so the L1 of the full-resolution images changes
only where returns overlap; the loss averages it over a pyramid of ``stn_pyramid_levels``
2 x 2 average-poolings (still an L1 between the registered images) to widen the basin. g
stays frozen in the registration stage: trained on this loss, it could follow any shift.
"""

from __future__ import annotations

import torch
import torch.nn.functional as F

from ..net.warp import radar_to_crop_frame
from .common import BaselineConfig, BaselinePrediction, RegressionHead
from .rs_regression import RotationSynthesis

__all__ = ["RSSTN", "pyramid_l1"]


def pyramid_l1(a: torch.Tensor, b: torch.Tensor, levels: int) -> torch.Tensor:
    """Mean over ``levels`` of the L1 between (B, C, H, W) images at 1, 1/2, 1/4, ... size."""
    total = F.l1_loss(a, b)
    for _ in range(levels - 1):
        if min(a.shape[-2:]) < 2:
            break
        a, b = F.avg_pool2d(a, 2), F.avg_pool2d(b, 2)
        total = total + F.l1_loss(a, b)
    return total / levels


class RSSTN(RotationSynthesis):
    """loc([I_R*, I]) -> d; loss L1(shift(I_R*, d), I)."""

    method = "rs_stn"
    stages = ("rotation", "generator", "registration")
    stage_modules = {"rotation": ("rotation",), "generator": ("generator",), "registration": ("loc",)}
    stage_weights = {"rotation": 1.0, "generator": 1.0, "registration": 1.0}

    def __init__(self, config: BaselineConfig) -> None:
        super().__init__(config)
        self.loc = RegressionHead(config, 2, 2)

    def localise(self, rotated: torch.Tensor, synthetic: torch.Tensor) -> torch.Tensor:
        """Offset d (B, 2) metres east/north of the vehicle from the crop centre."""
        return self.loc(torch.cat([rotated, synthetic], 1)) * self.config.offset_scale_m

    def registration_loss(self, rotated: torch.Tensor, synthetic: torch.Tensor, offset: torch.Tensor) -> torch.Tensor:
        """Pyramid L1 between I_R* moved into the crop pose by ``offset`` and I."""
        registered = radar_to_crop_frame(rotated, offset, self.config.net.resolution)
        return pyramid_l1(registered, synthetic, self.config.stn_pyramid_levels)

    def loss(self, batch: dict, stage: str | None = None, gen: torch.Generator | None = None) -> torch.Tensor:
        stage, gen = self._stage(stage), self._gen(gen)
        front = self.front_stage_loss(stage, batch, gen)
        if front is not None:
            return front
        rot, synthetic = self.training_pass(batch, gen)
        return self.registration_loss(rot.rotated, synthetic, self.localise(rot.rotated, synthetic))

    @torch.no_grad()
    def predict(self, radar: torch.Tensor, satellite: torch.Tensor, prior_heading: torch.Tensor) -> BaselinePrediction:
        rot, synthetic = self.rotate_and_synthesise(radar, satellite, prior_heading)
        return BaselinePrediction(self.localise(rot.rotated, synthetic), rot.heading)
