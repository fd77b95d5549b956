"""rslpf.sensor.measurement: the likelihood contract on an analytic Gaussian surface."""

from __future__ import annotations

import numpy as np
import pytest

from rslpf.sensor.measurement import Measurement

PRIOR = np.array([100.0, 200.0, 0.5])


def gaussian_measurement(mu=(3.3, -4.6), sx=1.5, sy=2.5, th_mu=0.58, th_sigma=0.035, floor=0.02):
    grid = np.arange(-40.0, 40.0 + 1e-9, 1.0)
    gx, gy = np.meshgrid(grid, grid)
    scores = -0.5 * (((gx - mu[0]) / sx) ** 2 + ((gy - mu[1]) / sy) ** 2)
    headings = PRIOR[2] + np.radians(np.arange(-22, 23, 1.0))
    hs = -0.5 * ((headings - th_mu) / th_sigma) ** 2
    return Measurement.from_scores(PRIOR, grid, grid, scores, headings, hs, floor=floor)


class TestMeasurement:
    def test_mode_and_covariance(self) -> None:
        m = gaussian_measurement()
        np.testing.assert_allclose(m.offset, [3.3, -4.6], atol=0.05)
        np.testing.assert_allclose(m.pose, [103.3, 195.4, 0.58], atol=0.05)
        c = m.covariance(window_m=15.0)
        np.testing.assert_allclose(np.sqrt([c[0, 0], c[1, 1]]), [1.5, 2.5], rtol=0.1)
        assert np.sqrt(c[2, 2]) == pytest.approx(np.radians(2.0), rel=0.15)
        np.testing.assert_allclose(m.offset_expectation, [3.3, -4.6], atol=0.05)

    def test_density_integrates_to_one(self) -> None:
        m = gaussian_measurement()
        g = np.arange(-39.75, 39.76, 0.5)
        xy = np.stack(np.meshgrid(g, g), -1).reshape(-1, 2) + PRIOR[:2]
        # Bilinear on log-densities is a geometric mean between cells: a few % below 1 for a
        # peak only 1.5 cells wide.
        assert np.exp(m.log_likelihood_xy(xy)).sum() * 0.25 == pytest.approx(1.0, rel=0.07)
        th = np.linspace(m.headings[0], m.headings[-1], 2001)
        dth = th[1] - th[0]
        assert np.exp(m.log_likelihood_theta(th)).sum() * dth == pytest.approx(1.0, rel=0.05)

    def test_floor_outside_and_nan(self) -> None:
        m = gaussian_measurement(floor=0.05)
        far = m.log_likelihood(np.array([[1e4, 1e4, 3.0], [np.nan, 0.0, 0.0]]))
        expected = np.log(0.05 / m.search_area) + np.log(0.05 / m.heading_span)
        np.testing.assert_allclose(far, expected)
        # The floor is a mixture: an unlikely pose inside still scores at least the floor.
        inside = m.log_likelihood(np.array([[130.0, 230.0, 0.5]]))
        assert inside[0] >= np.log(0.05 / m.search_area) + m.log_likelihood_theta(np.array([0.5]))[0] - 1e-9

    def test_peak_beats_elsewhere_and_quality(self) -> None:
        m = gaussian_measurement()
        ll = m.log_likelihood(np.array([[103.3, 195.4, 0.58], [110.0, 205.0, 0.58], [103.3, 195.4, 0.3]]))
        assert ll[0] > ll[1] and ll[0] > ll[2]
        assert 0.5 < m.quality(radius_m=4.0) <= 1.0
        flat = gaussian_measurement(sx=1e3, sy=1e3)
        assert flat.quality() < 0.05 < m.quality()

    def test_temperature_broadens(self) -> None:
        m = gaussian_measurement()
        grid, scores = m.grid_x, m.log_surface
        hot = Measurement.from_scores(PRIOR, grid, grid, scores, m.headings, np.log(m.rotation_probs), 4.0, 1.0)
        assert hot.covariance(15)[0, 0] > 3 * m.covariance(15)[0, 0]
