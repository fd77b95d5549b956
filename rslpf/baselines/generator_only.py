"""RSL-Net with g(I_S) (Table I): RSL-Net whose generator does not see the radar.

Everything is RSL-Net's (rotation selector h, U-Net embeddings e_A and e_B, FFT correlation
p, the three training stages and their losses) except the generator: the same ResNet
encoder-decoder with its stem taking the C satellite channels only, so the synthetic image
is a function of the crop alone, I = g(I_S). It shows what conditioning g on the live radar
buys. With ``--init-from`` an RSL-Net checkpoint, h is RSL-Net's own (frozen: the paper's
table gives both the same e_theta) and the rotation stage is skipped.
"""

from __future__ import annotations

import torch
import torch.nn.functional as F

from ..errors import ShapeError
from ..net.config import NetConfig
from ..net.generator import Generator
from ..net.layers import conv_norm_act
from ..net.rslnet import RSLNet
from .common import (
    Baseline,
    BaselineConfig,
    BaselinePrediction,
    generator_stage_loss,
    rotation_stage_loss,
    train_deltas,
)

__all__ = ["SatelliteOnlyGenerator", "GeneratorOnly"]


class SatelliteOnlyGenerator(Generator):
    """RSL-Net's generator with a stem over the satellite channels only; ``forward(rotated,
    satellite)`` keeps RSL-Net's signature and ignores ``rotated`` (only its shape is checked)."""

    def __init__(self, config: NetConfig) -> None:
        super().__init__(config)
        cfg = config.generator
        self.stem = conv_norm_act(
            config.satellite_channels,
            cfg.base_channels,
            cfg.stem_kernel,
            1,
            config.norm,
            config.norm_groups,
            padding_mode="reflect",
        )

    def forward(self, rotated: torch.Tensor | None, satellite: torch.Tensor) -> torch.Tensor:
        """Synthetic radar image (B, 1, N, N) in the crop's pose from the crop alone."""
        if satellite.ndim != 4 or satellite.shape[1] != self.satellite_channels:
            raise ShapeError(
                f"SatelliteOnlyGenerator: expected satellite (B, {self.satellite_channels}, "
                f"N, N), got {tuple(satellite.shape)}"
            )
        if rotated is not None and rotated.shape[0] != satellite.shape[0]:
            raise ShapeError(
                f"SatelliteOnlyGenerator: batch sizes differ: {tuple(rotated.shape)} and {tuple(satellite.shape)}"
            )
        return self.synthesise(satellite)


class GeneratorOnly(Baseline):
    """RSL-Net (``self.net``) with ``SatelliteOnlyGenerator`` in place of g."""

    method = "generator_only"
    stages = ("rotation", "generator", "end_to_end")
    rslnet_modules = {"net.rotation": "rotation"}
    stage_modules = {
        "rotation": ("net.rotation",),
        "generator": ("net.generator",),
        "end_to_end": ("net.rotation", "net.generator", "net.embed_a", "net.embed_b", "net.correlation"),
    }
    stage_weights = {"rotation": 1.0, "generator": 1.0, "end_to_end": 2.0}

    def __init__(self, config: BaselineConfig) -> None:
        super().__init__(config)
        self.net = RSLNet(config.net)
        self.net.generator = SatelliteOnlyGenerator(config.net)

    def loss(self, batch: dict, stage: str | None = None, gen: torch.Generator | None = None) -> torch.Tensor:
        stage, gen = self._stage(stage), self._gen(gen)
        k = self.config.train_headings
        if stage == "rotation":
            return rotation_stage_loss(self.net.rotation, batch, k, gen)
        if stage == "generator":
            return generator_stage_loss(self.net.generator, batch)
        deltas = train_deltas(self.net.rotation.default_deltas, batch, k, gen)
        out = self.net(batch["radar"], batch["satellite"], batch["prior_heading"], deltas)
        return F.l1_loss(out.offset_soft, batch["offset"])

    @torch.no_grad()
    def predict(self, radar: torch.Tensor, satellite: torch.Tensor, prior_heading: torch.Tensor) -> BaselinePrediction:
        out = self.net(radar, satellite, prior_heading)
        return BaselinePrediction(out.offset_argmax, out.heading)
