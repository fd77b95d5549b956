"""rslpf.SensorModel: inputs, the surface's index-to-offset map, bad input."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest
import torch
from tiny_net import TINY

from rslpf.errors import ConfigError, OutsideMapError, ShapeError
from rslpf.geometry import RasterGeoref
from rslpf.maps.satellite import SatelliteMap
from rslpf.net.checkpoint import export_weights
from rslpf.net.rescore import HeadingMode
from rslpf.net.rslnet import RSLNet
from rslpf.radar.scan import CartesianImage, RadarScan
from rslpf.sensor.model import SensorModel


@pytest.fixture(scope="module")
def sensor() -> SensorModel:
    torch.manual_seed(0)
    return SensorModel(RSLNet(TINY))


def grey_map() -> SatelliteMap:
    g = RasterGeoref(0.0, 400.0, 0.5, 800, 800)
    img = np.random.default_rng(0).random((800, 800, 1)).astype(np.float32)
    return SatelliteMap(img, g, source="grey.tif")


def scan() -> RadarScan:
    rng = np.random.default_rng(1)
    return RadarScan(
        np.arange(400, dtype=np.int64) * 625,
        np.arange(400) * 2 * np.pi / 400,
        np.ones(400, bool),
        rng.random((400, 600)).astype(np.float32),
        0.0432 * 4,
        0.0864,
    )


class TestSensorModel:
    def test_min_range_blanks_the_near_field_of_either_radar_input(self, sensor: SensorModel) -> None:
        n, res = TINY.image_size, TINY.resolution
        near = SensorModel(sensor.model, min_range_m=10.0)
        polar = near.radar_image(scan())
        cart = near.radar_image(CartesianImage(np.ones((n, n), np.float32), res))
        c = (n - 1) / 2
        rows, cols = np.ogrid[:n, :n]
        radius = np.hypot(rows - c, cols - c) * res
        assert not cart[radius < 10.0].any() and cart[radius >= 10.0].all()
        assert not polar[radius < 10.0 - 2 * res].any() and polar[radius > 10.0 + 2 * res].any()
        assert sensor.radar_image(scan())[radius < 10.0].any()  # the default blanks nothing
        for bad in (-1.0, None, "near", float("nan")):
            with pytest.raises(ConfigError, match="min_range_m"):
                SensorModel(sensor.model, min_range_m=bad)

    def test_measure_polar_and_single_band_map(self, sensor: SensorModel) -> None:
        m = sensor.measure(scan(), grey_map(), np.array([200.0, 200.0, 0.3]))
        r = TINY.search_radius_px
        assert m.log_surface.shape == (2 * r + 1, 2 * r + 1)
        assert np.all(np.diff(m.grid_y) > 0) and np.all(np.diff(m.grid_x) > 0)
        assert m.rotation_probs.sum() == pytest.approx(1.0)
        assert m.headings[m.headings.size // 2] == pytest.approx(0.3)
        assert np.isfinite(m.log_likelihood(np.array([[201.0, 199.0, 0.31]]))).all()
        assert m.covariance().shape == (3, 3)

    def test_surface_index_to_offset(self, sensor: SensorModel, monkeypatch) -> None:
        real = sensor.model.forward

        def peaked(*args, **kw):
            out = real(*args, **kw)
            s = torch.full_like(out.surface, -50.0)
            s[:, 3, 20] = 0.0  # row 3 (north of centre), column 20 (east of centre)
            return replace(out, surface=s)

        monkeypatch.setattr(sensor.model, "forward", peaked)
        m = sensor.measure(scan(), grey_map(), np.array([200.0, 200.0, 0.0]))
        r, res = TINY.search_radius_px, TINY.resolution
        np.testing.assert_allclose(m.offset, [(20 - r) * res, -(3 - r) * res], atol=1e-6)
        np.testing.assert_allclose(m.pose[:2], [200.0 + (20 - r) * res, 200.0 - (3 - r) * res], atol=1e-6)

    def test_bad_inputs(self, sensor: SensorModel) -> None:
        with pytest.raises(ShapeError, match="needs 64 px"):
            sensor.measure(CartesianImage(np.zeros((32, 32), np.float32), 1.0), grey_map(), np.array([200, 200, 0.0]))
        with pytest.raises(ShapeError, match="NaN"):
            img = np.zeros((64, 64), np.float32)
            img[3, 3] = np.nan
            sensor.measure(CartesianImage(img, 1.0), grey_map(), np.array([200, 200, 0.0]))
        with pytest.raises(OutsideMapError, match="grey.tif"):
            sensor.measure(scan(), grey_map(), np.array([5.0, 5.0, 0.0]))

    def test_pretrained_round_trip(self, sensor: SensorModel, tmp_path) -> None:
        path = tmp_path / "w.pt"
        export_weights(sensor.model, path, {"calibration": {"temperature_xy": 2.0, "temperature_theta": 1.5}})
        loaded = SensorModel.pretrained(path)
        assert loaded.calibration.temperature_xy == 2.0 and loaded.config == TINY
        bad = tmp_path / "bad.pt"
        bad.write_bytes(b"not a checkpoint")
        with pytest.raises(Exception, match="bad.pt"):
            SensorModel.pretrained(bad)

    def test_heading_mode_comes_with_its_calibration(self, sensor: SensorModel, tmp_path) -> None:
        path = tmp_path / "modes.pt"
        cals = {"top2+volume": {"temperature_xy": 3.0, "temperature_theta": 2.5}, "argmax": {"temperature_xy": 1.5}}
        export_weights(sensor.model, path, {"heading_mode": "top2+volume", "calibrations": cals})
        volume = SensorModel.pretrained(path)
        assert volume.heading_mode == HeadingMode(2, volume=True) and volume.calibration.temperature_theta == 2.5
        paper = SensorModel.pretrained(path, heading_mode="argmax")
        assert paper.heading_mode == HeadingMode() and paper.calibration.temperature_xy == 1.5
        sat, prior = grey_map(), np.array([200.0, 200.0, 0.3])
        m = volume.measure(scan(), sat, prior)
        assert m.rotation_probs.shape == (TINY.num_headings,)
        assert np.isclose(m.rotation_probs.sum(), 1.0)
        with pytest.raises(ConfigError, match="candidates"):
            SensorModel(sensor.model, heading_mode=HeadingMode(1))
        with pytest.raises(ConfigError, match="unknown heading mode"):
            SensorModel(sensor.model, heading_mode="best")

    def test_numbered_heading_modes_of_older_weights(self, sensor: SensorModel, tmp_path) -> None:
        path = tmp_path / "numbered.pt"
        cals = {"2": {"temperature_xy": 3.0}, "0": {"temperature_xy": 1.5}}
        export_weights(sensor.model, path, {"heading_candidates": 2, "calibrations": cals})
        rescored = SensorModel.pretrained(path)
        assert rescored.heading_mode == HeadingMode(2) and rescored.calibration.temperature_xy == 3.0
        assert SensorModel.pretrained(path, heading_mode="argmax").calibration.temperature_xy == 1.5

    def test_channels_last_gives_the_same_measurement(self, tmp_path) -> None:
        torch.manual_seed(3)
        path = tmp_path / "w.pt"
        export_weights(RSLNet(TINY), path, {})
        plain = SensorModel.pretrained(path, channels_last=False)
        fast = SensorModel.pretrained(path)  # on by default on CPU
        assert fast.channels_last and not plain.channels_last
        sat, prior = grey_map(), np.array([200.0, 200.0, 0.3])
        a, b = plain.measure(scan(), sat, prior), fast.measure(scan(), sat, prior)
        np.testing.assert_allclose(a.surface, b.surface, atol=1e-4)
        np.testing.assert_allclose(a.rotation_probs, b.rotation_probs, atol=1e-5)
        np.testing.assert_allclose(a.pose, b.pose, atol=1e-3)
