"""rslpf.estimators.mixture_factor: the max-mixture measurement factor, against numerical Jacobians and
in a GTSAM graph; the smoother with it on ambiguous (two-peak) measurements."""

from __future__ import annotations

import gtsam
import numpy as np
import pytest
from estimation_helpers import basic_smoother_config, scenario, xy_errors

from rslpf.estimators.mixture_factor import max_mixture_error, max_mixture_factor, mixture_components
from rslpf.estimators.smoother import smooth_drive
from rslpf.estimators.synthetic import SyntheticSensorConfig
from rslpf.sensor.measurement import Measurement

PRIOR = np.array([100.0, -50.0, 0.7])
PEAKS = ((8.0, -4.0, 2.0, 0.65), (-15.0, 12.0, 1.5, 0.35))  # offset x, y (m), sigma (m), mass


def two_peak_measurement(peaks=PEAKS, prior: np.ndarray = PRIOR) -> Measurement:
    """A surface with two Gaussian peaks around ``prior`` and a sharp heading at prior + 3 deg."""
    grid = np.arange(-40.0, 40.0 + 1e-9, 1.0)
    gx, gy = np.meshgrid(grid, grid)
    dens = np.zeros_like(gx)
    for x, y, s, w in peaks:
        g = np.exp(-0.5 * ((gx - x) ** 2 + (gy - y) ** 2) / s**2)
        dens += w * g / g.sum()
    heads = prior[2] + np.radians(np.arange(-22.0, 23.0))
    h = -0.5 * ((heads - prior[2] - np.radians(3.0)) / np.radians(1.5)) ** 2
    return Measurement.from_scores(prior, grid, grid, np.log(dens + 1e-12), heads, h)


def numerical_jacobian(pose: np.ndarray, comps, eps: float = 1e-6) -> np.ndarray:
    """Central differences of the error along GTSAM's Pose2 retraction (tangent: forward, left, theta)."""
    base = gtsam.Pose2(*pose)
    cols = []
    for j in range(3):
        step = np.zeros(3)
        step[j] = eps
        plus, minus = base.retract(step), base.retract(-step)
        e_plus = max_mixture_error(np.array([plus.x(), plus.y(), plus.theta()]), comps)[0]
        e_minus = max_mixture_error(np.array([minus.x(), minus.y(), minus.theta()]), comps)[0]
        cols.append((e_plus - e_minus) / (2 * eps))
    return np.stack(cols, 1)


class TestComponents:
    def test_modes_find_both_peaks_with_their_mass(self) -> None:
        m = two_peak_measurement()
        weights, means, covs = m.position_modes()
        assert weights.shape[0] == 2
        np.testing.assert_allclose(means - PRIOR[:2], [p[:2] for p in PEAKS], atol=0.1)
        np.testing.assert_allclose(weights, [p[3] for p in PEAKS], atol=0.02)
        np.testing.assert_allclose(np.sqrt(np.diagonal(covs, axis1=1, axis2=2)), [[2.0, 2.0], [1.5, 1.5]], atol=0.15)
        np.testing.assert_allclose(means[0], m.pose[:2], atol=1e-9)  # the first is the global mode

    def test_tiny_peaks_are_dropped_but_never_the_first(self) -> None:
        m = two_peak_measurement(peaks=((0.0, 0.0, 2.0, 0.99), (20.0, 20.0, 2.0, 0.01)))
        assert m.position_modes(min_weight=0.02)[0].shape == (1,)
        assert m.position_modes(min_weight=1.5)[0].shape == (1,)


class TestError:
    @pytest.mark.parametrize("where", [(9.0, -3.0), (-14.0, 13.5), (60.0, 60.0)])
    @pytest.mark.parametrize("dtheta_deg", [2.0, 25.0])
    def test_jacobian_matches_numerical(self, where, dtheta_deg: float) -> None:
        comps = mixture_components(two_peak_measurement())
        pose = np.array([PRIOR[0] + where[0], PRIOR[1] + where[1], PRIOR[2] + np.radians(dtheta_deg)])
        error, jac, _ = max_mixture_error(pose, comps, jacobian=True)
        assert error.shape == (5,) and jac.shape == (5, 3)
        np.testing.assert_allclose(jac, numerical_jacobian(pose, comps), atol=1e-5)

    def test_chooses_the_nearest_peak_or_the_floor(self) -> None:
        comps = mixture_components(two_peak_measurement())
        near = lambda dx, dy, dth=3.0: np.array([PRIOR[0] + dx, PRIOR[1] + dy, PRIOR[2] + np.radians(dth)])  # noqa: E731
        assert max_mixture_error(near(8.0, -4.0), comps)[2] == (0, 0)
        assert max_mixture_error(near(-15.0, 12.0), comps)[2] == (1, 0)
        assert max_mixture_error(near(60.0, 60.0, 40.0), comps)[2] == (2, 1)  # floor: position and heading

    def test_cost_is_the_tempered_negative_log_likelihood_near_a_peak(self) -> None:
        """0.5 |e|^2 differences equal a x the differences of -log p(pose) (Gaussian peak; whole
        cells, where the bilinear log-surface is exact)."""
        m, a = two_peak_measurement(), 0.5
        comps = mixture_components(m, exponent=a, min_sigma_xy=0.0, min_sigma_theta=0.0)
        poses = np.array(
            [
                [PRIOR[0] + 8.0 + dx, PRIOR[1] - 4.0 + dy, m.heading]
                for dx, dy in [(0.0, 0.0), (1.0, 0.0), (0.0, -2.0), (2.0, 1.0)]
            ]
        )
        cost = np.array([0.5 * np.sum(max_mixture_error(p, comps)[0] ** 2) for p in poses])
        nll = -a * m.log_likelihood_xy(poses[:, :2])
        np.testing.assert_allclose(cost - cost[0], nll - nll[0], atol=0.03)

    def test_factor_in_a_graph_settles_on_the_peak_it_starts_near(self) -> None:
        factor = max_mixture_factor(0, mixture_components(two_peak_measurement()))
        for start, expected in (((6.0, -2.0), PEAKS[0]), ((-12.0, 10.0), PEAKS[1])):
            graph = gtsam.NonlinearFactorGraph()
            graph.add(factor)
            initial = gtsam.Values()
            initial.insert(0, gtsam.Pose2(PRIOR[0] + start[0], PRIOR[1] + start[1], PRIOR[2]))
            result = gtsam.LevenbergMarquardtOptimizer(graph, initial).optimize().atPose2(0)
            np.testing.assert_allclose([result.x() - PRIOR[0], result.y() - PRIOR[1]], expected[:2], atol=0.1)
            assert result.theta() == pytest.approx(PRIOR[2] + np.radians(3.0), abs=np.radians(0.2))


class TestSmootherWithMixtures:
    def test_ambiguous_frames_do_not_drag_the_graph(self) -> None:
        """Many frames put most of their mass on a decoy peak 12 m to the vehicle's left (the
        other carriageway): the Gaussian factor at the global mode follows the decoys far more
        than the max-mixture, which keeps the true (weaker) peak, and says which frames it took
        a secondary peak for."""
        sensor = SyntheticSensorConfig(
            outlier_rate=0.0, ambiguous_rate=0.35, decoy_share=0.6, decoy_offset_m=(0.0, 12.0)
        )
        drive, meas = scenario(seed=3, n_frames=150, sensor=sensor)
        errs = {}
        for factor in ("gaussian", "max_mixture"):
            cfg = basic_smoother_config(
                measurement_factor=factor, gnss_sigma_scale=10.0
            )  # GNSS weak: the decoys matter
            run = smooth_drive(drive, meas, cfg, covariances=False)
            errs[factor] = xy_errors(run.estimates, drive.poses).mean()
        ambiguous = {i for i, m in enumerate(meas) if m.extras["synthetic_kind"] == "ambiguous"}
        assert errs["max_mixture"] < 0.7 * errs["gaussian"], errs
        assert errs["max_mixture"] < 3.0, errs
        secondary = set(run.secondary_peak_frames)
        assert len(secondary & ambiguous) >= 0.6 * len(ambiguous)

    def test_batch_and_incremental_agree(self) -> None:
        drive, meas = scenario(seed=4, n_frames=60)
        cfg = basic_smoother_config(measurement_factor="max_mixture")
        batch = smooth_drive(drive, meas, cfg)
        inc = smooth_drive(drive, meas, cfg, incremental=True)
        np.testing.assert_allclose(batch.estimates[-1, :2], inc.estimates[-1, :2], atol=0.5)
        assert np.all(np.isfinite(inc.covariances))
