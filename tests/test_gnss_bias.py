"""rslpf.estimators.gnss_bias: the biased-fix and Gauss-Markov factors against numerical Jacobians, and the
bias model in the smoother, the online map alignment and the particle filter, on a synthetic
drive whose GNSS error is a wandering bias (2.5 m, 30 s) plus 0.5 m of white noise."""

from __future__ import annotations

import math

import gtsam
import numpy as np
import pytest
from estimation_helpers import basic_filter_config, basic_smoother_config, xy_errors

from rslpf.errors import ConfigError, ShapeError
from rslpf.estimators.filter import run_filter
from rslpf.estimators.gnss_bias import (
    GnssBias,
    biased_fix_error,
    biased_fix_factor,
    gauss_markov_factor,
)
from rslpf.estimators.map_alignment import MapAlignmentConfig, OnlineMapAlignment
from rslpf.estimators.smoother import smooth_drive
from rslpf.estimators.synthetic import (
    SyntheticDriveConfig,
    SyntheticSensorConfig,
    synthetic_drive,
    synthetic_measurements,
)

DRIVE_BIAS = GnssBias(sigma_m=2.5, tau_s=30.0)  # SyntheticDriveConfig's defaults


@pytest.fixture(scope="module")
def biased_drive():
    """600 frames (150 s) with measurements of 1 m error and no outliers: the radar is better
    than GNSS at every time scale, so a fused estimate should not follow the GNSS bias."""
    rng = np.random.default_rng(3)
    drive = synthetic_drive(SyntheticDriveConfig(n_frames=600), rng)
    sensor = SyntheticSensorConfig(error_sigma_m=1.0, peak_sigma_m=1.5, outlier_rate=0.0, error_correlation=0.3)
    return drive, synthetic_measurements(drive.poses, sensor, rng)


class TestFactors:
    @pytest.mark.parametrize("theta", [0.0, 0.7, -2.5])
    def test_biased_fix_jacobians_match_numerical(self, theta: float) -> None:
        pose, bias, fix = np.array([3.0, -2.0, theta]), np.array([0.4, -1.1]), np.array([2.0, 1.0])
        err, jac_pose, jac_bias = biased_fix_error(pose, bias, fix)
        np.testing.assert_allclose(err, pose[:2] + bias - fix)
        base, eps, cols = gtsam.Pose2(*pose), 1e-6, []
        for j in range(3):
            step = np.zeros(3)
            step[j] = eps
            plus, minus = base.retract(step), base.retract(-step)
            e_plus = biased_fix_error(np.array([plus.x(), plus.y(), plus.theta()]), bias, fix)[0]
            e_minus = biased_fix_error(np.array([minus.x(), minus.y(), minus.theta()]), bias, fix)[0]
            cols.append((e_plus - e_minus) / (2 * eps))
        np.testing.assert_allclose(jac_pose, np.stack(cols, 1), atol=1e-6)
        np.testing.assert_allclose(jac_bias, np.eye(2))

    def test_shapes_are_checked(self) -> None:
        with pytest.raises(ShapeError):
            biased_fix_error(np.zeros(2), np.zeros(2), np.zeros(2))

    def test_gauss_markov_link_keeps_the_variance_stationary(self) -> None:
        bias = GnssBias(sigma_m=1.5, tau_s=40.0)
        phi, q = bias.link(10.0)
        assert phi == pytest.approx(math.exp(-0.25))
        assert phi**2 * 1.5**2 + q**2 == pytest.approx(1.5**2)
        assert bias.link(1e6) == pytest.approx((0.0, 1.5))
        for unknown in (None, math.nan, math.inf):  # an unknown gap forgets the bias
            assert bias.link(unknown) == (0.0, 1.5)
        with pytest.raises(ConfigError):
            bias.link(-1.0)
        with pytest.raises(ConfigError):
            GnssBias(sigma_m=0.0)

    def test_white_sigma_takes_out_the_bias_share_with_a_floor(self) -> None:
        assert GnssBias(sigma_m=1.5).white_sigma(math.hypot(1.0, 1.5)) == pytest.approx(1.0)
        assert GnssBias(sigma_m=1.5).white_sigma(1.0) == pytest.approx(0.5)  # reported less than the bias: the floor

    def test_factors_in_a_graph_split_a_constant_offset_by_the_priors(self) -> None:
        """A pose known to 0.1 m, two fixes 2 m east of it: the biases take the offset."""
        graph, values = gtsam.NonlinearFactorGraph(), gtsam.Values()
        graph.add(gtsam.PriorFactorPose2(0, gtsam.Pose2(0, 0, 0.3), gtsam.noiseModel.Isotropic.Sigma(3, 0.1)))
        b0, b1 = gtsam.symbol("b", 0), gtsam.symbol("b", 1)
        graph.add(gtsam.PriorFactorPoint2(b0, np.zeros(2), gtsam.noiseModel.Isotropic.Sigma(2, 3.0)))
        phi, q = GnssBias(sigma_m=3.0, tau_s=40.0).link(1.0)
        graph.add(gauss_markov_factor(b0, b1, phi, q))
        for key in (b0, b1):
            graph.add(biased_fix_factor(0, key, np.array([2.0, 0.0]), gtsam.noiseModel.Isotropic.Sigma(2, 0.2)))
            values.insert(key, np.zeros(2))
        values.insert(0, gtsam.Pose2(0.5, 0.5, 0.0))
        result = gtsam.LevenbergMarquardtOptimizer(graph, values).optimize()
        assert np.hypot(result.atPose2(0).x(), result.atPose2(0).y()) < 0.1
        np.testing.assert_allclose(result.atPoint2(b1), [2.0, 0.0], atol=0.1)


class TestSmoother:
    def test_bias_model_does_not_follow_the_wandering_bias(self, biased_drive) -> None:
        drive, meas = biased_drive
        white = smooth_drive(drive, meas, basic_smoother_config(), covariances=False)
        biased = smooth_drive(
            drive, meas, basic_smoother_config(gnss_bias=DRIVE_BIAS, gnss_sigma_scale=1.0), covariances=False
        )
        e_white, e_bias = xy_errors(white.estimates, drive.poses), xy_errors(biased.estimates, drive.poses)
        assert e_bias.mean() < 0.5 * e_white.mean()  # measured 0.21 m against 0.86 m
        assert e_bias.mean() < 0.4

    def test_estimated_biases_track_the_gnss_error(self, biased_drive) -> None:
        from rslpf.estimators.smoother import PoseGraphSmoother

        drive, meas = biased_drive
        sm = PoseGraphSmoother(basic_smoother_config(gnss_bias=DRIVE_BIAS, gnss_sigma_scale=1.0))
        for i in range(len(drive)):
            sm.add_frame(drive.odometry[i], meas[i], drive.gnss[i], float(drive.gnss_sigma[i]), 0.25 if i else None)
        est = sm.gnss_biases()
        assert len(est) == len(drive)
        bias = np.array([est[i] for i in range(len(drive))])
        error = drive.gnss - drive.poses[:, :2]  # bias plus 0.5 m of white noise
        assert np.sqrt(np.mean((bias - error) ** 2)) < 0.9
        for axis in range(2):
            assert np.corrcoef(bias[:, axis], error[:, axis])[0, 1] > 0.9

    def test_gap_of_unknown_length_restarts_the_bias(self, biased_drive) -> None:
        from rslpf.estimators.smoother import PoseGraphSmoother

        drive, meas = biased_drive
        sm = PoseGraphSmoother(basic_smoother_config(gnss_bias=DRIVE_BIAS))
        for i in range(6):
            sm.add_frame(
                drive.odometry[i], meas[i], drive.gnss[i], float(drive.gnss_sigma[i]), None if i in (0, 3) else 0.25
            )
        links = [
            f
            for f in (sm.graph.at(k) for k in range(sm.graph.size()))
            if isinstance(f, gtsam.CustomFactor)
            and len(f.keys()) == 2
            and all(gtsam.Symbol(k).chr() == ord("b") for k in f.keys())
        ]
        assert len(links) == 4  # 0-1, 1-2, then 3-4, 4-5: none across the unknown gap


class TestAlignmentAndFilter:
    def test_online_alignment_separates_a_constant_shift_from_the_bias(self) -> None:
        """Map shifted by (3, -2) m; GNSS with a wandering bias: the bias-aware estimate of the
        shift is better than the independent-fix one and its covariance is honest."""
        rng = np.random.default_rng(0)
        drive = synthetic_drive(SyntheticDriveConfig(n_frames=2000), rng)
        shift = np.array([3.0, -2.0])
        results = {}
        for name, bias in (("white", None), ("bias", DRIVE_BIAS)):
            est = OnlineMapAlignment(MapAlignmentConfig(gnss_bias=bias, exponent=1.0, gate_chi2=1e9))
            noise = np.random.default_rng(1).standard_normal((len(drive), 2)) * 0.5
            for i in range(len(drive)):
                est.add(
                    drive.poses[i, :2] + shift + noise[i],
                    0.25 * np.eye(2),
                    drive.gnss[i],
                    float(drive.gnss_sigma[i]),
                    0.25 * i,
                )
            results[name] = (est.theta[:2], est.covariance[:2, :2])
        err_bias = np.hypot(*(results["bias"][0] - shift))
        # the truth within 3 sigma of the bias-aware estimate; the white one is overconfident
        assert err_bias < 3 * np.sqrt(results["bias"][1][0, 0])
        assert np.sqrt(results["bias"][1][0, 0]) > 3 * np.sqrt(results["white"][1][0, 0])
        est_bias = OnlineMapAlignment(MapAlignmentConfig(gnss_bias=DRIVE_BIAS))
        assert est_bias.gnss_bias(0.0)[0] == pytest.approx(np.zeros(2))
        assert OnlineMapAlignment().gnss_bias(0.0) is None

    def test_gnss_bias_before_a_pair_leaves_that_pair_out(self) -> None:
        est = OnlineMapAlignment(MapAlignmentConfig(gnss_bias=DRIVE_BIAS))
        est.add(np.array([1.0, 0.0]), 0.01 * np.eye(2), np.array([0.0, 0.0]), 1.0, 0.0)
        before = est.gnss_bias(5.0)[0]
        est.add(np.array([11.0, 0.0]), 0.01 * np.eye(2), np.array([10.0, 3.0]), 1.0, 5.0)
        np.testing.assert_allclose(est.gnss_bias(5.0)[0], before)
        assert not np.allclose(est.gnss_bias(5.25)[0], before)

    def test_filter_with_the_bias_model_is_better_on_a_biased_drive(self, biased_drive) -> None:
        drive, meas = biased_drive
        errors = {}
        for name, bias, exponent in (("white", None, 0.5), ("bias", DRIVE_BIAS, 1.0)):
            cfg = basic_filter_config(
                n_particles=500, gnss_exponent=exponent, map_alignment=MapAlignmentConfig(gnss_bias=bias)
            )
            run = run_filter(drive, meas, cfg, seed=0)
            errors[name] = xy_errors(run.estimates, drive.poses)[20:].mean()
        assert errors["bias"] < 0.85 * errors["white"]  # measured 1.13 m against 1.61 m

    @pytest.mark.parametrize("jump_xy", [None, (150.0, -60.0)])
    def test_kidnapped_filter_with_the_bias_model_is_found_again(self, jump_xy) -> None:
        """The pipeline's filter (alignment and bias model on, GNSS at full weight): the bias
        estimate must not absorb a teleport, neither within the search space nor beyond it."""
        from estimation_helpers import kidnapped

        k = 100
        drive, sensor = kidnapped(2, frame=k, **({} if jump_xy is None else {"jump_xy": jump_xy}))
        cfg = basic_filter_config(gnss_exponent=1.0, map_alignment=MapAlignmentConfig(gnss_bias=GnssBias()))
        run = run_filter(drive, sensor, cfg, seed=2)
        err = xy_errors(run.estimates, drive.poses)
        assert err[k] > 50.0
        assert int(np.flatnonzero(err[k:] < 5.0)[0]) <= 10 and err[k + 15 :].mean() < 2.5
