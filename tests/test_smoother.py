"""rslpf.estimators.smoother: the GTSAM pose graph on synthetic RSL-Net measurements."""

from __future__ import annotations

from dataclasses import replace

import gtsam
import numpy as np
import pytest
from estimation_helpers import basic_smoother_config, faulted, head, measurement_xy_errors, scenario, xy_errors

from rslpf.errors import ConfigError, ShapeError
from rslpf.estimators.gnss_bias import GnssBias
from rslpf.estimators.smoother import (
    PoseGraphSmoother,
    SmootherConfig,
    body_covariance,
    smooth_drive,
    world_covariance,
)
from rslpf.estimators.synthetic import SyntheticSensorConfig
from rslpf.geometry import wrap_angle
from rslpf.sensor.measurement import Measurement

#: The synthetic scenario's sensor is accurate and its GNSS a wandering bias, so the smoother's
#: mechanics are tested with GNSS as a weak factor (the defaults weigh GNSS as the simulated
#: drives' network needs, chosen on validation drives).
WEAK_GNSS = dict(gnss_sigma_scale=10.0)


@pytest.fixture(scope="module")
def drive_and_measurements():
    return scenario(seed=0)


def north_certain_measurement(prior: np.ndarray, offset=(10.0, 10.0)) -> Measurement:
    """A measurement certain along world north (sigma 0.3 m) and vague along east (flat)."""
    grid = np.arange(-30.0, 30.0 + 1e-9, 0.5)
    gx, gy = np.meshgrid(grid, grid)
    scores = -0.5 * ((gx - offset[0]) / 200.0) ** 2 - 0.5 * ((gy - offset[1]) / 0.3) ** 2
    heads = prior[2] + np.radians(np.arange(-22, 23, 1.0))
    return Measurement.from_scores(prior, grid, grid, scores, heads, -0.5 * ((heads - prior[2]) / 0.02) ** 2)


class TestCovarianceFrames:
    def test_body_covariance_rotates_world_axes(self) -> None:
        north_certain = np.diag([100.0, 0.01, 0.001])  # east vague, north certain
        # Heading east: the vehicle's left (body y) is north.
        np.testing.assert_allclose(body_covariance(north_certain, 0.0), north_certain, atol=1e-12)
        # Heading north: the vehicle's forward (body x) is north.
        np.testing.assert_allclose(body_covariance(north_certain, np.pi / 2), np.diag([0.01, 100.0, 0.001]), atol=1e-9)
        c = body_covariance(north_certain, 0.7)
        np.testing.assert_allclose(world_covariance(c, 0.7), north_certain, atol=1e-9)

    def test_gtsam_prior_error_is_body_frame(self) -> None:
        f = gtsam.PriorFactorPose2(0, gtsam.Pose2(0, 0, np.pi / 2), gtsam.noiseModel.Unit.Create(3))
        v = gtsam.Values()
        v.insert(0, gtsam.Pose2(1.0, 0.0, np.pi / 2))  # 1 m east of a north-facing prior
        np.testing.assert_allclose(f.unwhitenedError(v), [0.0, -1.0, 0.0], atol=1e-12)  # = 1 m right

    @pytest.mark.parametrize("heading", [0.0, np.pi / 2, 2.3])
    def test_certain_north_constrains_north_in_the_graph(self, heading: float) -> None:
        prior = np.array([0.0, 0.0, heading])
        m = north_certain_measurement(prior)
        cov = m.covariance()
        assert cov[1, 1] < 0.2 and cov[0, 0] > 20.0
        config = basic_smoother_config(
            measurement_factor="gaussian", kernel="none", anchor_sigma_xy=5.0, use_gnss=False
        )
        s = PoseGraphSmoother(config)
        s.add_frame(None, m, initial_pose=prior)
        pose, covs = s.estimate()
        # The anchor (5 m) holds east; the measurement pulls north to its 10 m.
        assert pose[0, 1] == pytest.approx(10.0, abs=0.3)
        assert abs(pose[0, 0]) < 4.0
        assert np.sqrt(covs[0, 1, 1]) < 0.8 and np.sqrt(covs[0, 0, 0]) > 3.0


class TestSmoother:
    @pytest.mark.parametrize("incremental", [False, True])
    def test_accuracy_beats_single_frames(self, drive_and_measurements, incremental: bool) -> None:
        drive, meas = drive_and_measurements
        run = smooth_drive(drive, meas, basic_smoother_config(**WEAK_GNSS), incremental=incremental)
        err = xy_errors(run.estimates, drive.poses)
        per_frame = measurement_xy_errors(meas, drive.poses)
        mode = "iSAM2" if incremental else "batch LM"
        flagged = set(run.outlier_frames)
        print(
            f"\n{mode}: mean |e_xy| {err.mean():.2f} m (median {np.median(err):.2f}), "
            f"measurements {per_frame.mean():.2f} m; {len(flagged)} outliers flagged"
        )
        assert per_frame.mean() > 6.0
        assert err.mean() < 1.2 and err.mean() < 0.2 * per_frame.mean()
        heading = np.degrees(np.abs(wrap_angle(run.estimates[:, 2] - drive.poses[:, 2])))
        assert heading.mean() < 1.0
        outliers = {i for i, m in enumerate(meas) if m.extras["synthetic_kind"] == "outlier"}
        assert len(flagged & outliers) >= 0.9 * len(outliers) and len(flagged - outliers) <= 5
        eig = np.linalg.eigvalsh(run.covariances)
        assert np.all(eig > 0)

    @pytest.mark.parametrize(
        "config",
        [basic_smoother_config(), basic_smoother_config(gnss_bias=GnssBias(), gnss_sigma_scale=5.0)],
        ids=["fixes_as_priors", "gnss_bias"],
    )
    def test_batch_and_incremental_agree(self, drive_and_measurements, config: SmootherConfig) -> None:
        """iSAM2 (biases never relinearised: their factors are linear) matches batch LM."""
        drive, meas = drive_and_measurements
        d = head(drive, 60)
        batch = smooth_drive(d, meas[:60], config)
        inc = smooth_drive(d, meas[:60], config, incremental=True)
        np.testing.assert_allclose(inc.estimates[:, :2], batch.estimates[:, :2], atol=0.05)
        np.testing.assert_allclose(inc.covariances, batch.covariances, rtol=0.05, atol=1e-4)

    def test_robust_kernels_beat_plain_least_squares(self, drive_and_measurements) -> None:
        drive, meas = drive_and_measurements
        errs = {
            k: xy_errors(
                smooth_drive(
                    drive,
                    meas,
                    basic_smoother_config(measurement_factor="gaussian", kernel=k, **WEAK_GNSS),
                    covariances=False,
                ).estimates,
                drive.poses,
            ).mean()
            for k in ("huber", "cauchy", "none")
        }
        print("\nmean |e_xy| by kernel:", {k: round(float(v), 2) for k, v in errs.items()})
        assert errs["huber"] < errs["none"] and errs["cauchy"] < errs["none"]

    @pytest.mark.parametrize("policy", ["skip", "inflate"])
    def test_low_quality_measurements_are_counted(self, policy: str) -> None:
        drive, meas = scenario(seed=1, n_frames=80, sensor=SyntheticSensorConfig(flat_rate=0.25))
        threshold = 0.1
        low = sum(m.quality() < threshold for m in meas)
        flat = sum(m.extras["synthetic_kind"] == "flat" for m in meas)
        assert low >= 0.8 * flat > 5
        config = basic_smoother_config(quality_threshold=threshold, low_quality=policy, **WEAK_GNSS)
        run = smooth_drive(drive, meas, config, covariances=False)
        key = "measurement_low_quality_skipped" if policy == "skip" else "measurement_low_quality_inflated"
        assert run.counts[key] == low
        assert xy_errors(run.estimates, drive.poses).mean() < 1.5

    @pytest.mark.parametrize(
        "gnss", [WEAK_GNSS, dict(gnss_bias=GnssBias(2.5, 30.0), gnss_sigma_scale=5.0)], ids=["weak_gnss", "gnss_bias"]
    )
    def test_faults_are_skipped_and_reported(self, drive_and_measurements, gnss: dict) -> None:
        drive, meas, where = faulted(*drive_and_measurements)
        m = meas[20]
        meas[20] = Measurement(
            m.prior_pose, m.grid_x, m.grid_y, m.log_surface, m.headings, np.full(m.headings.size, np.nan)
        )
        with np.errstate(invalid="ignore"):
            run = smooth_drive(drive, meas, basic_smoother_config(**gnss), incremental=True)
        assert np.all(np.isfinite(run.estimates)) and np.all(np.isfinite(run.covariances))
        assert run.counts["odometry_missing"] == len(where["nan_odometry"])
        assert run.counts["odometry_spike"] == len(where["spike"])
        assert run.counts["gnss_outage"] == len(where["gnss_outage"])
        assert run.counts["measurement_none"] == len(where["no_measurement"])
        assert run.counts["measurement_nan"] == 1 and run.log[20].measurement == "nan"
        err = xy_errors(run.estimates, drive.poses)
        print(f"\nfaulted drive: iSAM2 mean |e_xy| {err.mean():.2f} m, max {err.max():.2f} m; {run.counts}")
        assert err.mean() < 1.5 and err.max() < 6.0

    def test_gnss_only_follows_gnss(self, drive_and_measurements) -> None:
        drive, _ = drive_and_measurements
        run = smooth_drive(drive, [None] * len(drive), basic_smoother_config(gnss_sigma_scale=1.0))
        err = xy_errors(run.estimates, drive.poses)
        gnss_err = np.hypot(*(drive.gnss - drive.poses[:, :2]).T)
        assert err.mean() < gnss_err.mean() + 0.5 and err.mean() < 5.0
        assert run.counts["measurement_none"] == len(drive)

    def test_first_frame_needs_something_and_bad_config(self) -> None:
        with pytest.raises(ConfigError):
            PoseGraphSmoother(basic_smoother_config()).add_frame(None, None)
        with pytest.raises(ConfigError):
            basic_smoother_config(kernel="tukey-ish")
        with pytest.raises(ConfigError):
            PoseGraphSmoother(basic_smoother_config()).estimate()


class TestMeasurementSummary:
    """The smoother on measurement summaries (no surfaces) gives exactly what it gives on the
    measurements themselves."""

    def test_same_estimates_without_the_surfaces(self, drive_and_measurements) -> None:
        drive, meas = drive_and_measurements
        drive, meas = head(drive, 80), meas[:80]
        config = SmootherConfig()  # the tuned preset: max-mixture factors, map alignment, GNSS bias
        summaries = [None if m is None else m.summary(config.max_modes, config.mode_separation_m) for m in meas]
        full = smooth_drive(drive, meas, config, covariances=False)
        light = smooth_drive(drive, summaries, config, covariances=False)
        np.testing.assert_array_equal(full.estimates, light.estimates)
        assert full.counts == light.counts

    def test_summary_holds_the_measurements_values(self, drive_and_measurements) -> None:
        m = drive_and_measurements[1][5]
        s = m.summary(3, 6.0)
        np.testing.assert_array_equal(s.pose, m.pose)
        np.testing.assert_array_equal(s.covariance(), m.covariance())
        assert s.quality() == m.quality() and s.heading_variance() == m.heading_variance()
        for a, b in zip(s.position_modes(3, 6.0), m.position_modes(max_modes=3, separation_m=6.0), strict=True):
            np.testing.assert_array_equal(a, b)
        with pytest.raises(ShapeError, match="made with position_modes"):
            s.position_modes(4, 8.0)


class TestFixedLag:
    """``fixed_lag_s``: gtsam.IncrementalFixedLagSmoother keeps the last seconds only."""

    CONFIG = basic_smoother_config(gnss_bias=GnssBias(2.5, 30.0), gnss_sigma_scale=5.0)

    def test_a_lag_longer_than_the_drive_is_plain_isam2(self, drive_and_measurements) -> None:
        drive, meas = drive_and_measurements
        d = head(drive, 60)
        plain = smooth_drive(d, meas[:60], self.CONFIG, incremental=True)
        lagged = smooth_drive(d, meas[:60], replace(self.CONFIG, fixed_lag_s=1e3), incremental=True)
        np.testing.assert_allclose(lagged.estimates, plain.estimates, atol=1e-6)
        np.testing.assert_allclose(lagged.covariances, plain.covariances, rtol=1e-4, atol=1e-8)

    def test_the_window_stays_bounded_and_left_frames_keep_estimates(self, drive_and_measurements) -> None:
        drive, meas = drive_and_measurements
        lag_s = 5.0  # 20 frames at 4 Hz
        sm = PoseGraphSmoother(replace(self.CONFIG, fixed_lag_s=lag_s), incremental=True)
        dts = np.diff(drive.timestamps.astype(np.float64)) * 1e-6
        sizes = []
        for i in range(len(drive)):
            sm.add_frame(
                drive.odometry[i], meas[i], drive.gnss[i], float(drive.gnss_sigma[i]), dts[i - 1] if i else None
            )
            sizes.append(len(sm.isam.timestamps()))
        assert max(sizes) <= 2 * (lag_s * 4 + 2)  # a pose and a bias per frame in the window
        poses, covs = sm.estimate()
        assert np.all(np.isfinite(poses)) and np.all(np.isfinite(covs))
        err = xy_errors(poses, drive.poses)
        gnss_err = np.hypot(*(drive.gnss - drive.poses[:, :2]).T)
        per_frame = measurement_xy_errors(meas, drive.poses)
        print(
            f"\nfixed lag 5 s: mean |e_xy| {err.mean():.2f} m; GNSS {gnss_err.mean():.2f}; measurements "
            f"{np.nanmean(per_frame):.2f}; window {max(sizes)} variables"
        )
        assert err.mean() < min(gnss_err.mean(), 0.5 * np.nanmean(per_frame))
        assert len(sm.gnss_biases()) == len(drive)

    def test_faults_and_an_outage_longer_than_the_lag(self, drive_and_measurements) -> None:
        drive, meas, where = faulted(*drive_and_measurements)  # a 15 s GNSS outage
        run = smooth_drive(drive, meas, replace(self.CONFIG, fixed_lag_s=5.0), incremental=True)
        assert np.all(np.isfinite(run.estimates)) and np.all(np.isfinite(run.covariances))
        assert run.counts["gnss_outage"] == len(where["gnss_outage"])
        assert xy_errors(run.estimates, drive.poses).mean() < 2.0

    def test_lag_must_be_positive(self) -> None:
        with pytest.raises(ConfigError):
            basic_smoother_config(fixed_lag_s=0.0)
