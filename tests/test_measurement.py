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


class TestBoxPrior:
    """The posterior mode under the trials' prior: a uniform box, optionally blurred."""

    def two_peaks(self) -> Measurement:
        """A strong peak 30 m east (outside a 20 m box) and a weaker one 10 m west."""
        grid = np.arange(-40.0, 40.0 + 1e-9, 1.0)
        gx, gy = np.meshgrid(grid, grid)
        strong = -0.5 * (((gx - 30.2) / 1.5) ** 2 + ((gy - 2.0) / 1.5) ** 2)
        weak = -0.5 * (((gx + 10.3) / 1.5) ** 2 + ((gy + 5.0) / 1.5) ** 2) - 3.0
        headings = PRIOR[2] + np.radians(np.arange(-22, 23, 1.0))
        return Measurement.from_scores(PRIOR, grid, grid, np.logaddexp(strong, weak), headings, np.zeros(45))

    def test_peak_inside_box_is_the_mode(self) -> None:
        m = gaussian_measurement()
        np.testing.assert_allclose(m.offset_within(20.0), m.offset, atol=1e-9)
        np.testing.assert_allclose(m.offset_within(20.0, 2.0), m.offset, atol=1e-9)
        np.testing.assert_allclose(m.pose_within(20.0), m.pose, atol=1e-9)

    def test_hard_box_takes_the_peak_inside(self) -> None:
        m = self.two_peaks()
        np.testing.assert_allclose(m.offset, [30.2, 2.0], atol=0.1)
        np.testing.assert_allclose(m.offset_within(20.0), [-10.3, -5.0], atol=0.1)
        np.testing.assert_allclose(m.pose_within(20.0)[:2], PRIOR[:2] + [-10.3, -5.0], atol=0.1)
        assert m.pose_within(20.0)[2] == m.heading

    def test_blur_reaches_just_past_the_edge(self) -> None:
        # A lone peak 1.5 m outside the box: the hard box stops at its edge; with a blur of 2 m
        # the mode lies between the edge and the peak (the prior falls by ~1.5 nats over it).
        m = gaussian_measurement(mu=(21.5, 0.0), sx=1.0, sy=1.0)
        assert m.offset_within(20.0)[0] == pytest.approx(20.0)
        assert 20.5 < m.offset_within(20.0, 2.0)[0] < 21.5
        # and a peak 10 m outside is not rescued by that blur (the prior falls as a Gaussian).
        far = self.two_peaks()
        np.testing.assert_allclose(far.offset_within(20.0, 2.0), [-10.3, -5.0], atol=0.1)

    def test_log_prior_shape_and_values(self) -> None:
        m = gaussian_measurement()
        hard = m.log_box_prior(10.0)
        assert hard.shape == m.log_surface.shape
        assert hard[40, 40] == 0.0 and hard[40, 51] == -np.inf and hard[40, 50] == 0.0
        soft = m.log_box_prior(10.0, 3.0)
        assert np.isfinite(soft).all()
        # at the edge the blurred box holds half the mass of its middle
        assert soft[40, 50] - soft[40, 40] == pytest.approx(np.log(0.5), abs=1e-3)

    @pytest.mark.parametrize("args", [(-1.0, 0.0), (10.0, -1.0), (np.inf, 0.0), (10.0, np.nan)])
    def test_bad_arguments(self, args) -> None:
        from rslpf.errors import ShapeError

        with pytest.raises(ShapeError, match="box prior"):
            gaussian_measurement().offset_within(*args)
