"""Direct regression (Table I, "direct regression"): one CNN over the radar-satellite pair
regresses the whole pose offset (d_x, d_y, delta_theta).

The forward-up radar is rotated north-up by the PRIOR heading theta0 (the only heading known
without a search), concatenated with the north-up crop and fed to a CNN + fully connected
head (``RegressionHead``). The head outputs (d_x / s_xy, d_y / s_xy, delta / s_theta) with
s_xy = ``offset_scale_m`` and s_theta = ``heading_scale_rad``; the loss is the mean L1 of the
three in those units. heading = wrap(theta0 + delta).
"""

from __future__ import annotations

import torch
import torch.nn.functional as F

from ..geometry import wrap_angle
from ..net.warp import rotate_north_up
from .common import Baseline, BaselineConfig, BaselinePrediction, RegressionHead, heading_offset

__all__ = ["DirectRegression"]


class DirectRegression(Baseline):
    """CNN([I_R rotated by theta0, I_S]) -> (d_x, d_y, delta_theta)."""

    method = "direct_regression"
    stages = ("regression",)
    stage_modules = {"regression": ("head",)}
    stage_weights = {"regression": 1.0}

    def __init__(self, config: BaselineConfig) -> None:
        super().__init__(config)
        self.head = RegressionHead(config, 1 + config.net.satellite_channels, 3)

    def _normalised(self, radar: torch.Tensor, satellite: torch.Tensor, prior: torch.Tensor) -> torch.Tensor:
        north_up = rotate_north_up(radar, prior)
        return self.head(torch.cat([north_up, satellite], 1))

    def loss(self, batch: dict, stage: str | None = None, gen: torch.Generator | None = None) -> torch.Tensor:
        self._stage(stage)
        cfg = self.config
        out = self._normalised(batch["radar"], batch["satellite"], batch["prior_heading"])
        target = torch.cat(
            [batch["offset"] / cfg.offset_scale_m, (heading_offset(batch) / cfg.heading_scale_rad)[:, None]], 1
        )
        return F.l1_loss(out, target)

    @torch.no_grad()
    def predict(self, radar: torch.Tensor, satellite: torch.Tensor, prior_heading: torch.Tensor) -> BaselinePrediction:
        prior = torch.as_tensor(prior_heading, dtype=radar.dtype, device=radar.device).reshape(-1)
        out = self._normalised(radar, satellite, prior)
        offset = out[:, :2] * self.config.offset_scale_m
        heading = wrap_angle(prior + out[:, 2] * self.config.heading_scale_rad)
        return BaselinePrediction(offset, heading)
