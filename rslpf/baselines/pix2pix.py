"""Pix2Pix (Table I): a conditional GAN generator and a 3D (x, y, theta) correlation search.

Without a rotation selector the heading is unknown, so the generator is conditioned on the
radar rotated north-up by the PRIOR heading, I_R,0, and the crop: I = g(I_R,0, I_S), the
synthetic radar image in the crop's pose and the TRUE heading. g has RSL-Net's generator
architecture; it is trained as pix2pix, against a PatchGAN discriminator D that judges
(I_R,0, I_S, image) triples, with ``gan_l1_weight`` x L1 + the non-saturating adversarial
loss. Stage 2 freezes g and learns the embeddings e_A (of I) and e_B (of I_R,0) and the
correlation temperature: e_B(I_R,0) is rotated by every heading offset delta of the grid
(making it north-up for theta0 + delta) and correlated with e_A(I) by RSL-Net's FFT
correlation, giving a volume over (delta, d_y, d_x); its soft-argmax (d, delta) is trained
with an L1 loss, and its argmax is the estimate.

Both terms of the GAN stage are one scalar: D's parameters are detached in g's adversarial
term (``torch.func.functional_call``) and g's output is detached in D's term, so one
optimiser step moves each network along its own objective only.
"""

from __future__ import annotations

import torch
import torch.nn.functional as F
from torch import nn
from torch.func import functional_call

from ..geometry import wrap_angle
from ..net.config import NetConfig
from ..net.correlation import Correlation, correlation_volume, offset_axes
from ..net.generator import Generator
from ..net.layers import make_norm
from ..net.rotation import heading_grid
from ..net.unet import UNet
from ..net.warp import rotate_north_up
from .common import Baseline, BaselineConfig, BaselinePrediction, heading_offset, train_deltas

__all__ = ["PatchDiscriminator", "Pix2Pix"]


class PatchDiscriminator(nn.Module):
    """pix2pix's PatchGAN: ``num_layers`` stride-2 4 x 4 convolutions (channels doubling from
    ``base``, capped at 8 base), a stride-1 one and a 1-channel logit map (B, 1, h, w)."""

    def __init__(self, in_channels: int, base: int, num_layers: int, norm: str, groups: int) -> None:
        super().__init__()
        layers: list[nn.Module] = [nn.Conv2d(in_channels, base, 4, 2, 1), nn.LeakyReLU(0.2, True)]
        ch = base
        for i in range(1, num_layers + 1):
            out = min(base * 2**i, base * 8)
            stride = 2 if i < num_layers else 1
            layers += [
                nn.Conv2d(ch, out, 4, stride, 1, bias=norm == "none"),
                make_norm(norm, out, groups),
                nn.LeakyReLU(0.2, True),
            ]
            ch = out
        layers.append(nn.Conv2d(ch, 1, 4, 1, 1))
        self.body = nn.Sequential(*layers)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return self.body(x)


class Pix2Pix(Baseline):
    """g(I_R,0, I_S) trained as a cGAN, then e_A, e_B and a 3D correlation search."""

    method = "pix2pix"
    stages = ("generator", "embedding")
    training_only = ("discriminator",)
    stage_modules = {"generator": ("generator", "discriminator"), "embedding": ("embed_a", "embed_b", "correlation")}
    stage_weights = {"generator": 1.0, "embedding": 1.0}

    def __init__(self, config: BaselineConfig) -> None:
        super().__init__(config)
        net = config.net
        self.generator = self.make_generator(net)
        self.discriminator = PatchDiscriminator(
            2 + net.satellite_channels, config.disc_base_channels, config.disc_num_layers, net.norm, net.norm_groups
        )
        self.embed_a = UNet(net, in_channels=1)
        self.embed_b = UNet(net, in_channels=1)
        self.correlation = Correlation(net)
        self.register_buffer("default_deltas", heading_grid(net), persistent=False)

    def make_generator(self, net: NetConfig) -> nn.Module:
        """The generator: (I_R,0 (B, 1, N, N), I_S (B, C, N, N)) -> (B, 1, N, N) in [0, 1]."""
        return Generator(net)

    def make_optimizer(self, stage: str, lr: float, weight_decay: float) -> torch.optim.Optimizer:
        opt = super().make_optimizer(stage, lr, weight_decay)
        if stage == "generator":  # pix2pix's Adam momentum for the adversarial game
            for group in opt.param_groups:
                group["betas"] = (0.5, 0.999)
        return opt

    def _discriminate(
        self, cond: torch.Tensor, sat: torch.Tensor, image: torch.Tensor, detach_params: bool = False
    ) -> torch.Tensor:
        x = torch.cat([cond, sat, image], 1)
        if not detach_params:
            return self.discriminator(x)
        state = {k: v.detach() for k, v in self.discriminator.named_parameters()}
        state.update(dict(self.discriminator.named_buffers()))
        return functional_call(self.discriminator, state, (x,))

    def gan_loss(self, batch: dict) -> torch.Tensor:
        """gan_l1_weight * L1(g, target) + g's adversarial term + D's loss (see module doc)."""
        cond = rotate_north_up(batch["radar"], batch["prior_heading"])
        sat, real = batch["satellite"], batch["target_shifted"]
        fake = self.generator(cond, sat)
        logit_g = self._discriminate(cond, sat, fake, detach_params=True)
        adv = F.binary_cross_entropy_with_logits(logit_g, torch.ones_like(logit_g))
        logit_real = self._discriminate(cond, sat, real)
        logit_fake = self._discriminate(cond, sat, fake.detach())
        d_loss = 0.5 * (
            F.binary_cross_entropy_with_logits(logit_real, torch.ones_like(logit_real))
            + F.binary_cross_entropy_with_logits(logit_fake, torch.zeros_like(logit_fake))
        )
        return self.config.gan_l1_weight * F.l1_loss(fake, real) + adv + d_loss

    def volume(
        self, radar: torch.Tensor, satellite: torch.Tensor, prior_heading: torch.Tensor, deltas: torch.Tensor
    ) -> torch.Tensor:
        """Correlation-volume logits (B, K, S, S) for heading offsets ``deltas`` (B, K)."""
        cond = rotate_north_up(radar, prior_heading)
        with torch.set_grad_enabled(
            torch.is_grad_enabled() and any(p.requires_grad for p in self.generator.parameters())
        ):
            synthetic = self.generator(cond, satellite)
        return correlation_volume(self.correlation, self.embed_a(synthetic), self.embed_b(cond), deltas)

    def embedding_loss(self, batch: dict, gen: torch.Generator) -> torch.Tensor:
        """L1 of the volume's soft-argmax (d / offset_scale, delta / heading_scale)."""
        cfg = self.config
        deltas = train_deltas(self.default_deltas, batch, cfg.train_headings, gen)
        logits = self.volume(batch["radar"], batch["satellite"], batch["prior_heading"], deltas)
        b, k, s, _ = logits.shape
        prob = torch.softmax(logits.reshape(b, -1), 1).reshape(b, k, s, s)
        east, north = offset_axes(self.correlation.radius_px, self.correlation.resolution, logits.device)
        soft = torch.stack([(prob.sum((1, 2)) * east).sum(1), (prob.sum((1, 3)) * north).sum(1)], -1)
        soft_delta = (prob.sum((2, 3)) * deltas).sum(1)
        est = torch.cat([soft / cfg.offset_scale_m, (soft_delta / cfg.heading_scale_rad)[:, None]], 1)
        target = torch.cat(
            [batch["offset"] / cfg.offset_scale_m, (heading_offset(batch) / cfg.heading_scale_rad)[:, None]], 1
        )
        return F.l1_loss(est, target)

    def loss(self, batch: dict, stage: str | None = None, gen: torch.Generator | None = None) -> torch.Tensor:
        stage = self._stage(stage)
        if stage == "generator":
            return self.gan_loss(batch)
        return self.embedding_loss(batch, self._gen(gen))

    @torch.no_grad()
    def predict(self, radar: torch.Tensor, satellite: torch.Tensor, prior_heading: torch.Tensor) -> BaselinePrediction:
        prior = torch.as_tensor(prior_heading, dtype=radar.dtype, device=radar.device).reshape(-1)
        if prior.numel() == 1 and radar.shape[0] > 1:
            prior = prior.expand(radar.shape[0])
        deltas = self.default_deltas.unsqueeze(0).expand(radar.shape[0], -1)
        logits = self.volume(radar, satellite, prior, deltas)
        b, k, s, _ = logits.shape
        flat = logits.reshape(b, -1).argmax(1)
        kk, ij = flat // (s * s), flat % (s * s)
        east, north = offset_axes(self.correlation.radius_px, self.correlation.resolution, radar.device)
        offset = torch.stack([east[ij % s], north[ij // s]], -1)
        heading = wrap_angle(prior + deltas.gather(1, kk[:, None]).squeeze(1))
        return BaselinePrediction(offset, heading)
