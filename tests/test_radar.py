"""rslpf.radar: the polar scan type and the Oxford-SDK Cartesian conversion."""

from __future__ import annotations

import numpy as np
import pytest

from rslpf.errors import ConfigError, ShapeError
from rslpf.geometry import radar_pixel_from_vehicle
from rslpf.radar.scan import RadarScan, polar_to_cartesian, without_near_returns


def point_scan(x: float, y: float, azimuths: int = 400, bins: int = 800, res: float = 0.1) -> RadarScan:
    """A scan with one bright return at vehicle-frame (x forward, y left)."""
    phi = np.mod(np.arctan2(-y, x), 2 * np.pi)  # azimuth clockwise from forward
    r = np.hypot(x, y)
    az = np.arange(azimuths) * 2 * np.pi / azimuths
    power = np.zeros((azimuths, bins), np.float32)
    a = int(round(phi / (2 * np.pi / azimuths))) % azimuths
    b = int(round((r - res / 2) / res))
    rows = np.arange(a - 2, a + 3) % azimuths  # 5 azimuths x 2.5 m: wider than a test pixel
    power[rows, b - 12 : b + 13] = 1.0
    return RadarScan(np.arange(azimuths, dtype=np.int64), az, np.ones(azimuths, bool), power, res, res / 2)


class TestPolarToCartesian:
    @pytest.mark.parametrize("x,y", [(30.0, 0.0), (0.0, 25.0), (-20.0, -20.0), (15.0, -35.0)])
    def test_point_lands_at_the_convention_pixel(self, x: float, y: float) -> None:
        scan = point_scan(x, y)
        cart = polar_to_cartesian(scan, 128, 1.0)
        peak = np.unravel_index(np.argmax(cart.image), cart.image.shape)
        np.testing.assert_allclose(peak, radar_pixel_from_vehicle(np.array([x, y]), 128, 1.0), atol=1.0)

    def test_wraparound_has_no_seam(self) -> None:
        az = np.arange(400) * 2 * np.pi / 400
        power = np.ones((400, 500), np.float32) * 0.5
        scan = RadarScan(np.arange(400, dtype=np.int64), az, np.ones(400, bool), power, 0.1, 0.05)
        img = polar_to_cartesian(scan, 64, 0.5).image
        inside = img[:32, 30:34]  # straight ahead: the azimuth 0 / 2 pi seam
        np.testing.assert_allclose(inside, 0.5, atol=1e-5)

    def test_beyond_range_is_zero(self) -> None:
        scan = point_scan(5.0, 0.0, bins=100)
        img = polar_to_cartesian(scan, 64, 1.0).image
        assert img[0, 0] == 0.0

    def test_rejects_nan(self) -> None:
        s = point_scan(5.0, 0.0)
        bad = s.power.copy()
        bad[0, 0] = np.nan
        with pytest.raises(ShapeError, match="NaN"):
            RadarScan(s.timestamps, s.azimuths, s.valid, bad, 0.1, 0.05, source="x.png")


class TestFusedMotionCompensation:
    def test_matches_polar_compensation(self) -> None:
        from rslpf.radar.motion import motion_compensate

        rng = np.random.default_rng(4)
        power = np.zeros((400, 1500), np.float32)
        for _ in range(60):  # bright blobs at random places
            a, b = rng.integers(0, 400), rng.integers(100, 1400)
            power[np.arange(a - 2, a + 3) % 400, b - 20 : b + 20] = rng.uniform(0.3, 1.0)
        t = 1_000_000 + np.arange(400, dtype=np.int64) * 625  # a 250 ms sweep
        scan = RadarScan(t, np.arange(400) * 2 * np.pi / 400, np.ones(400, bool), power, 0.0432 * 2, 0.0432)
        v = np.array([25.0, 0.5, 0.3])
        ref = polar_to_cartesian(motion_compensate(scan, v), 128, 1.0).image
        fused = polar_to_cartesian(scan, 128, 1.0, velocity=v).image
        raw = polar_to_cartesian(scan, 128, 1.0).image

        def corr(x: np.ndarray, y: np.ndarray) -> float:
            x, y = x - x.mean(), y - y.mean()
            return float((x * y).sum() / np.sqrt((x * x).sum() * (y * y).sum()))

        assert corr(fused, ref) > 0.95
        assert corr(fused, ref) > corr(raw, ref) + 0.1


class TestWithoutNearReturns:
    def test_blanks_only_the_bins_nearer_than_the_range(self) -> None:
        near, far = point_scan(8.0, 0.0), point_scan(30.0, 0.0)
        both = RadarScan(near.timestamps, near.azimuths, near.valid, np.maximum(near.power, far.power), 0.1, 0.05)
        out = without_near_returns(both, 15.0)
        ranges = both.bin_ranges()
        assert not out.power[:, ranges < 15.0].any()
        np.testing.assert_array_equal(out.power[:, ranges >= 15.0], both.power[:, ranges >= 15.0])
        assert both.power[:, ranges < 15.0].any()  # the input is left as it was
        assert without_near_returns(both, 0.0) is both

    @pytest.mark.parametrize("bad", [-1.0, float("nan"), float("inf")])
    def test_a_bad_range_is_one_error(self, bad: float) -> None:
        with pytest.raises(ConfigError, match="min_range_m"):
            without_near_returns(point_scan(8.0, 0.0), bad)
