"""Radar augmentations for training: what a real street puts in a scan and its map does not.

Measured on real Navtech scans against their OpenStreetMap map (``docs/sim_vs_real.md``): the
real near field holds several times the simulated strong returns (vehicles, street furniture,
front walls), and fewer real strong returns lie near mapped structure than chance within 60 m.
``augment_radar`` adds such returns to a training batch's Cartesian radar images, point-like
blobs most of them within a few tens of metres of the sensor, and blanks random sectors (what a
passing vehicle hides), so that the embeddings learn to match what the map holds despite them.
Applied to the radar input of the end-to-end stage only; the targets stay clean.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import torch

__all__ = ["RadarAugment", "augment_radar"]


@dataclass(frozen=True)
class RadarAugment:
    """How strongly ``augment_radar`` perturbs a radar image (0 and 0: not at all)."""

    clutter_per_image: float = 0.0  # mean number of added returns (Poisson)
    clutter_range_m: tuple[float, float] = (3.0, 40.0)  # their range from the sensor, log-uniform
    clutter_sigma_px: tuple[float, float] = (0.5, 1.5)  # their blur
    clutter_power: tuple[float, float] = (0.3, 0.9)  # their peak, on the [0, 1] image scale
    sector_dropout: float = 0.0  # probability of a blanked sector per image
    sector_width_deg: tuple[float, float] = (15.0, 60.0)

    @property
    def active(self) -> bool:
        return self.clutter_per_image > 0 or self.sector_dropout > 0


def _uniform(n: tuple[int, ...], lo: float, hi: float, gen: torch.Generator) -> torch.Tensor:
    return lo + (hi - lo) * torch.rand(n, generator=gen)


def augment_radar(radar: torch.Tensor, resolution_m: float, aug: RadarAugment, gen: torch.Generator) -> torch.Tensor:
    """``radar`` (B, 1, N, N) Cartesian images in [0, 1], sensor at the centre, ``resolution_m``
    m/px: a copy with Poisson-many blurred point returns added (clipped to 1) and, with
    probability ``aug.sector_dropout`` each, one angular sector blanked. Deterministic by
    ``gen`` (a CPU generator: only the few random parameters are drawn on the CPU, the images
    stay on ``radar``'s device)."""
    if radar.ndim != 4 or radar.shape[1] != 1 or radar.shape[2] != radar.shape[3]:
        raise ValueError(f"augment_radar: need (B, 1, N, N), got {tuple(radar.shape)}")
    if not aug.active:
        return radar
    b, _, n, _ = radar.shape
    dev = radar.device
    axis = (torch.arange(n, dtype=torch.float32, device=dev) - (n - 1) / 2.0) * resolution_m  # m from the centre
    yy, xx = torch.meshgrid(axis, axis, indexing="ij")
    out = radar.detach().clone()
    if aug.clutter_per_image > 0:
        counts = torch.poisson(torch.full((b,), float(aug.clutter_per_image)), generator=gen).long()
        k = max(int(counts.max()), 1)
        lo, hi = (math.log(v) for v in aug.clutter_range_m)
        rng_m = torch.exp(_uniform((b, k), lo, hi, gen))
        angle = _uniform((b, k), 0.0, 2 * math.pi, gen)
        sigma_m = _uniform((b, k), *aug.clutter_sigma_px, gen) * resolution_m
        power = _uniform((b, k), *aug.clutter_power, gen) * (torch.arange(k)[None] < counts[:, None])
        rng_m, angle, sigma_m, power = (t.to(dev) for t in (rng_m, angle, sigma_m, power))
        cx, cy = rng_m * torch.cos(angle), rng_m * torch.sin(angle)
        d2 = (xx[None, None] - cx[..., None, None]) ** 2 + (yy[None, None] - cy[..., None, None]) ** 2
        blobs = (power[..., None, None] * torch.exp(-0.5 * d2 / sigma_m[..., None, None] ** 2)).sum(1)
        out[:, 0] = torch.clamp(out[:, 0] + blobs, max=1.0)
    if aug.sector_dropout > 0:
        drop = torch.rand(b, generator=gen) < aug.sector_dropout
        centre = _uniform((b,), -math.pi, math.pi, gen)
        half = torch.deg2rad(_uniform((b,), *aug.sector_width_deg, gen)) / 2
        drop, centre, half = drop.to(dev), centre.to(dev), half.to(dev)
        theta = torch.atan2(yy, xx)
        off = torch.remainder(theta[None] - centre[:, None, None] + math.pi, 2 * math.pi) - math.pi
        blank = drop[:, None, None] & (off.abs() < half[:, None, None])
        out[:, 0] = out[:, 0].masked_fill(blank, 0.0)
    return out
