"""RS + regression (Table I): RSL-Net's rotation selector and generator, then (x, y) regressed.

h gives the north-up radar image I_R* and the heading, g the synthetic image I in the crop's
pose (both RSL-Net's, taken from a trained RSL-Net with ``--init-from`` and frozen; without
it they are trained first with RSL-Net's stage-1 and stage-2 losses). A CNN + fully
connected head (``RegressionHead``) over [I_R*, I] regresses d / ``offset_scale_m``,
supervised by an L1 loss on the pose; it replaces RSL-Net's embeddings and correlation.
Heading = h's argmax heading.

``RotationSynthesis`` is the shared front end of this method and ``rs_stn``.
"""

from __future__ import annotations

import torch
import torch.nn.functional as F

from ..net.generator import Generator
from ..net.rotation import RotationResult, RotationSelector
from .common import (
    Baseline,
    BaselineConfig,
    BaselinePrediction,
    RegressionHead,
    frozen_context,
    generator_stage_loss,
    rotation_stage_loss,
    train_deltas,
)

__all__ = ["RotationSynthesis", "RSRegression"]


class RotationSynthesis(Baseline):
    """h and g of RSL-Net, and their two training stages; subclasses add the last stage."""

    rslnet_modules = {"rotation": "rotation", "generator": "generator"}

    def __init__(self, config: BaselineConfig) -> None:
        super().__init__(config)
        self.rotation = RotationSelector(config.net)
        self.generator = Generator(config.net)

    def rotate_and_synthesise(
        self,
        radar: torch.Tensor,
        satellite: torch.Tensor,
        prior_heading: torch.Tensor,
        deltas: torch.Tensor | None = None,
    ) -> tuple[RotationResult, torch.Tensor]:
        """h's result (its ``rotated`` is I_R*) and g's synthetic image (B, 1, N, N); no
        autograd graph when h and g are frozen."""
        with frozen_context(self.rotation, self.generator):
            rot = self.rotation(radar, satellite, prior_heading, deltas)
            return rot, self.generator(rot.rotated, satellite)

    def front_stage_loss(self, stage: str, batch: dict, gen: torch.Generator) -> torch.Tensor | None:
        """The loss of stage ``rotation`` or ``generator``; None for any other stage."""
        if stage == "rotation":
            return rotation_stage_loss(self.rotation, batch, self.config.train_headings, gen)
        if stage == "generator":
            return generator_stage_loss(self.generator, batch)
        return None

    def training_pass(self, batch: dict, gen: torch.Generator) -> tuple[RotationResult, torch.Tensor]:
        """h (on a subsampled heading grid, as RSL-Net trains) and g for a training batch."""
        deltas = train_deltas(self.rotation.default_deltas, batch, self.config.train_headings, gen)
        return self.rotate_and_synthesise(batch["radar"], batch["satellite"], batch["prior_heading"], deltas)


class RSRegression(RotationSynthesis):
    """CNN + FC([I_R*, I]) -> d, with h and g in front."""

    method = "rs_regression"
    stages = ("rotation", "generator", "regression")
    stage_modules = {"rotation": ("rotation",), "generator": ("generator",), "regression": ("head",)}
    stage_weights = {"rotation": 1.0, "generator": 1.0, "regression": 1.0}

    def __init__(self, config: BaselineConfig) -> None:
        super().__init__(config)
        self.head = RegressionHead(config, 2, 2)

    def loss(self, batch: dict, stage: str | None = None, gen: torch.Generator | None = None) -> torch.Tensor:
        stage, gen = self._stage(stage), self._gen(gen)
        front = self.front_stage_loss(stage, batch, gen)
        if front is not None:
            return front
        rot, synthetic = self.training_pass(batch, gen)
        out = self.head(torch.cat([rot.rotated, synthetic], 1))
        return F.l1_loss(out, batch["offset"] / self.config.offset_scale_m)

    @torch.no_grad()
    def predict(self, radar: torch.Tensor, satellite: torch.Tensor, prior_heading: torch.Tensor) -> BaselinePrediction:
        rot, synthetic = self.rotate_and_synthesise(radar, satellite, prior_heading)
        offset = self.head(torch.cat([rot.rotated, synthetic], 1)) * self.config.offset_scale_m
        return BaselinePrediction(offset, rot.heading)
