"""rslpf.training.augment: clutter and blanked sectors on training radar images."""

from __future__ import annotations

import math

import pytest
import torch

from rslpf.training.augment import RadarAugment, augment_radar


def _gen(seed: int = 0) -> torch.Generator:
    return torch.Generator().manual_seed(seed)


class TestAugmentRadar:
    def test_nothing_asked_nothing_changed(self) -> None:
        radar = torch.rand(2, 1, 32, 32)
        assert augment_radar(radar, 1.0, RadarAugment(), _gen()) is radar

    def test_clutter_adds_returns_near_the_sensor_within_range(self) -> None:
        radar = torch.zeros(64, 1, 128, 128)
        aug = RadarAugment(clutter_per_image=30.0, clutter_range_m=(5.0, 20.0))
        out = augment_radar(radar, 1.0, aug, _gen())
        assert out.shape == radar.shape and float(out.max()) <= 1.0 and float(out.min()) >= 0.0
        assert torch.equal(radar, torch.zeros_like(radar))  # the input is left alone
        axis = torch.arange(128, dtype=torch.float32) - 63.5
        r = torch.hypot(*torch.meshgrid(axis, axis, indexing="ij"))
        bright = out[:, 0] > 0.2
        assert bright.any() and float(r[bright.any(0)].max()) < 20.0 + 5.0 and float(r[bright.any(0)].min()) > 5.0 - 5.0
        peaks = (out[:, 0] > 0.25).flatten(1).any(1)
        assert float(peaks.float().mean()) > 0.9  # Poisson(30) returns: every image gets some
        again = augment_radar(radar, 1.0, aug, _gen())
        assert torch.equal(out, again)  # deterministic by the generator

    def test_sector_dropout_blanks_a_wedge_of_the_given_width(self) -> None:
        radar = torch.ones(200, 1, 65, 65)
        out = augment_radar(radar, 1.0, RadarAugment(sector_dropout=0.5, sector_width_deg=(30.0, 30.0)), _gen(3))
        blanked = (out[:, 0] == 0).flatten(1).float().mean(1)
        hit = blanked > 0
        assert 0.35 < float(hit.float().mean()) < 0.65
        assert float(blanked[hit].mean()) == pytest.approx(30.0 / 360.0, abs=0.02)
        assert torch.equal(out[~hit], radar[~hit])

    def test_shape_is_checked(self) -> None:
        with pytest.raises(ValueError, match="B, 1, N, N"):
            augment_radar(torch.zeros(1, 2, 8, 8), 1.0, RadarAugment(sector_dropout=1.0), _gen())
        assert math.isclose(RadarAugment(clutter_per_image=1.0).clutter_range_m[0], 3.0)
