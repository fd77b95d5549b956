"""rslpf.sensor.multicrop: one scan against several crops, combined on the first crop's grid."""

from __future__ import annotations

import numpy as np
import pytest
import torch
from tiny_net import TINY

from rslpf.errors import ConfigError, ShapeError
from rslpf.geometry import RasterGeoref
from rslpf.maps.satellite import SatelliteMap
from rslpf.net.rslnet import RSLNet
from rslpf.radar.scan import RadarScan
from rslpf.sensor.measurement import Measurement
from rslpf.sensor.model import SensorModel
from rslpf.sensor.multicrop import combine_crops, crop_offsets, measure_multicrop

HEADINGS = 0.4 + np.radians(np.arange(-22, 23, 1.0))


def world_gaussian(prior_xy, peak_xy=(103.0, 196.0), sigma=1.5, theta=0.45) -> Measurement:
    """A measurement whose surface is one Gaussian at a fixed world point, seen from ``prior_xy``."""
    grid = np.arange(-30.0, 30.0 + 1e-9, 1.0)
    gx, gy = np.meshgrid(grid + prior_xy[0], grid + prior_xy[1])
    scores = -0.5 * ((gx - peak_xy[0]) ** 2 + (gy - peak_xy[1]) ** 2) / sigma**2
    hs = -0.5 * ((HEADINGS - theta) / 0.03) ** 2
    return Measurement.from_scores(np.array([*prior_xy, 0.4]), grid, grid, scores, HEADINGS, hs)


class TestCropOffsets:
    def test_centre_then_ring(self) -> None:
        off = crop_offsets(5, 10.0)
        assert off.shape == (5, 2) and np.all(off[0] == 0.0)
        np.testing.assert_allclose(np.hypot(*off[1:].T), 10.0)
        np.testing.assert_allclose(off[1], [10.0, 0.0], atol=1e-12)
        assert crop_offsets(1, 3.0).tolist() == [[0.0, 0.0]]

    @pytest.mark.parametrize("args", [(0, 5.0), (3, 0.0), (3, np.nan)])
    def test_bad(self, args) -> None:
        with pytest.raises(ConfigError, match="crop_offsets"):
            crop_offsets(*args)


class TestCombine:
    def test_one_measurement_is_itself(self) -> None:
        m = world_gaussian((100.0, 200.0))
        for rule in ("mean", "product"):
            c = combine_crops([m], rule)
            np.testing.assert_allclose(c.log_surface, m.log_surface, atol=1e-9)
            np.testing.assert_allclose(c.rotation_probs, m.rotation_probs, atol=1e-12)
            np.testing.assert_allclose(c.pose, m.pose)

    @pytest.mark.parametrize("rule", ["mean", "product"])
    def test_crops_agreeing_on_a_world_point(self, rule: str) -> None:
        ms = [world_gaussian((100.0 + dx, 200.0 + dy)) for dx, dy in crop_offsets(5, 7.0)]
        c = combine_crops(ms, rule)
        np.testing.assert_allclose(c.prior_pose, ms[0].prior_pose)
        np.testing.assert_allclose(c.pose[:2], [103.0, 196.0], atol=0.05)
        assert (c.surface * c.cell_area).sum() == pytest.approx(1.0)
        assert c.extras["crops"] == 5 and c.extras["crop_rule"] == rule

    def test_product_keeps_what_every_crop_agrees_on(self) -> None:
        # Two crops share a peak at (103, 196); the second also has a stronger one at (120, 210)
        # that the first does not see: the mean keeps both, the product only the shared one.
        a = world_gaussian((100.0, 200.0))
        grid = a.grid_x
        gx, gy = np.meshgrid(grid + 105.0, grid + 200.0)
        shared = -0.5 * ((gx - 103.0) ** 2 + (gy - 196.0) ** 2) / 1.5**2
        other = -0.5 * ((gx - 120.0) ** 2 + (gy - 210.0) ** 2) / 1.5**2 + 2.0
        b = Measurement.from_scores(np.array([105.0, 200.0, 0.4]), grid, grid, np.logaddexp(shared, other),
                                    HEADINGS, np.zeros(HEADINGS.size))  # fmt: skip
        np.testing.assert_allclose(combine_crops([a, b], "product").pose[:2], [103.0, 196.0], atol=0.05)
        mixed = combine_crops([a, b], "mean").surface
        i, j = np.searchsorted(a.grid_y, 10.0), np.searchsorted(a.grid_x, 20.0)
        assert mixed[i, j] > 0.1 * mixed.max()  # the second crop's peak survives the mixture

    def test_refusals(self) -> None:
        m = world_gaussian((100.0, 200.0))
        turned = Measurement.from_scores(m.prior_pose, m.grid_x, m.grid_y, m.log_surface, HEADINGS + 0.1,
                                         np.zeros(HEADINGS.size))  # fmt: skip
        with pytest.raises(ShapeError, match="heading grids"):
            combine_crops([m, turned])
        with pytest.raises(ConfigError, match="unknown rule"):
            combine_crops([m], "median")
        with pytest.raises(ShapeError, match="no measurements"):
            combine_crops([])


class TestMeasureMulticrop:
    def test_one_measurement_per_radar_on_the_priors_grid(self) -> None:
        torch.manual_seed(0)
        sensor = SensorModel(RSLNet(TINY))
        georef = RasterGeoref(0.0, 400.0, 0.5, 800, 800)
        sat = SatelliteMap(np.random.default_rng(0).random((800, 800, 1)).astype(np.float32), georef, source="grey")
        rng = np.random.default_rng(1)
        scan = RadarScan(np.arange(400, dtype=np.int64) * 625, np.arange(400) * 2 * np.pi / 400, np.ones(400, bool),
                         rng.random((400, 600)).astype(np.float32), 0.0432 * 4, 0.0864)  # fmt: skip
        priors = np.array([[200.0, 200.0, 0.3], [210.0, 190.0, 0.1]])
        out = measure_multicrop(sensor, [scan, scan], sat, priors, crop_offsets(3, 5.0))
        assert len(out) == 2 and all(m.extras["crops"] == 3 for m in out)
        np.testing.assert_allclose(out[1].prior_pose, priors[1])
        single = sensor.measure(scan, sat, priors[0])
        alone = measure_multicrop(sensor, [scan], sat, priors[:1], np.zeros((1, 2)))[0]
        np.testing.assert_allclose(alone.log_surface, single.log_surface, atol=1e-6)
        with pytest.raises(ShapeError, match="offsets_m"):
            measure_multicrop(sensor, [scan], sat, priors[:1], np.zeros(2))
