"""rslpf.estimators.filter and rslpf.estimators.motion_model: the particle filter on synthetic RSL-Net measurements."""

from __future__ import annotations

import numpy as np
import pytest
from estimation_helpers import basic_filter_config, faulted, kidnapped, measurement_xy_errors, scenario, xy_errors

from rslpf.errors import ConfigError
from rslpf.estimators.filter import ParticleFilter, resample_indices, run_filter
from rslpf.estimators.gnss_bias import GnssBias
from rslpf.estimators.map_alignment import MapAlignmentConfig
from rslpf.estimators.motion_model import Motion, MotionNoise, MotionResolver, odometry_covariance, sample_odometry
from rslpf.estimators.synthetic import SyntheticSensorConfig
from rslpf.geometry import compose, relative, wrap_angle
from rslpf.sensor.measurement import Measurement


@pytest.fixture(scope="module")
def drive_and_measurements():
    return scenario(seed=0)


class TestMotionModel:
    def test_samples_match_linearised_covariance(self) -> None:
        noise = MotionNoise(alpha1=0.02, alpha2=1e-4, alpha3=0.004, alpha4=1e-3)
        motion = Motion(np.array([2.0, 0.3, 0.2]))
        start = np.tile([5.0, -3.0, 0.4], (40000, 1))
        moved = sample_odometry(start, motion, noise, np.random.default_rng(1))
        rel = relative(start, moved)
        rel[:, 2] = wrap_angle(rel[:, 2])
        np.testing.assert_allclose(rel.mean(0), motion.delta, atol=0.01)
        sample_cov = np.cov(rel.T)
        model = odometry_covariance(motion, noise, tangent=False)
        np.testing.assert_allclose(np.sqrt(np.diag(sample_cov)), np.sqrt(np.diag(model)), rtol=0.05)
        assert sample_cov[0, 1] == pytest.approx(model[0, 1], abs=0.1 * np.sqrt(model[0, 0] * model[1, 1]))

    def test_noise_grows_with_distance_and_turn(self) -> None:
        noise = MotionNoise()
        still = odometry_covariance(Motion(np.zeros(3)), noise)
        drive = odometry_covariance(Motion(np.array([3.0, 0.0, 0.0])), noise)
        turn = odometry_covariance(Motion(np.array([3.0, 0.0, 0.5])), noise)
        assert drive[0, 0] > 4 * still[0, 0] and drive[2, 2] > still[2, 2]
        assert turn[2, 2] > drive[2, 2]

    def test_inflated_scales_every_variance_and_nothing_else(self) -> None:
        noise = MotionNoise()
        wide = noise.inflated(2.0)
        for motion in (Motion(np.zeros(3)), Motion(np.array([3.0, 0.2, 0.4]))):
            np.testing.assert_allclose(odometry_covariance(motion, wide), 2.0 * odometry_covariance(motion, noise))
        assert (wide.missing_sigma_xy, wide.max_translation_m) == (noise.missing_sigma_xy, noise.max_translation_m)
        with pytest.raises(ConfigError):
            noise.inflated(0.0)

    def test_the_filter_defaults_to_the_inflated_model_the_smoother_to_the_odometry_own(self) -> None:
        from rslpf.estimators.filter import FILTER_MAP_SHIFT_SIGMA_M, FILTER_MOTION_VARIANCE_SCALE, ParticleFilterConfig
        from rslpf.estimators.presets import filter_preset
        from rslpf.estimators.smoother import SmootherConfig

        pf, sm = ParticleFilterConfig(), SmootherConfig()
        assert pf.motion == MotionNoise().inflated(FILTER_MOTION_VARIANCE_SCALE) and sm.motion == MotionNoise()
        assert pf.map_alignment.shift_sigma_m == FILTER_MAP_SHIFT_SIGMA_M < sm.map_alignment.shift_sigma_m
        assert filter_preset("no_gnss_bias").map_alignment.shift_sigma_m == FILTER_MAP_SHIFT_SIGMA_M

    def test_resolver_missing_and_spike_fall_back_to_constant_velocity(self) -> None:
        r = MotionResolver(MotionNoise(nominal_dt_s=0.25))
        assert r.resolve(np.array([2.0, 0.1, 0.02]), 0.25).status == "ok"
        gap = r.resolve(np.full(3, np.nan), 0.75)  # three frames' worth of time
        assert gap.status == "missing"
        np.testing.assert_allclose(gap.delta, [6.0, 0.3, 0.06])
        assert gap.extra_sigma_xy == pytest.approx(3.0 * MotionNoise().missing_sigma_xy)
        spike = r.resolve(np.array([80.0, -35.0, 2.5]), 0.25)
        assert spike.status == "spike"
        np.testing.assert_allclose(spike.delta, [2.0, 0.1, 0.02])
        default = MotionResolver(MotionNoise(missing_motion="default", default_motion=(1.0, 0.0, 0.0)))
        np.testing.assert_allclose(default.resolve(np.full(3, np.nan)).delta, [1.0, 0.0, 0.0])


class TestResampling:
    @pytest.mark.parametrize("method", ["systematic", "stratified"])
    def test_counts_follow_weights(self, method: str) -> None:
        w = np.array([0.5, 0.25, 0.125, 0.125])
        idx = resample_indices(w, method, np.random.default_rng(3), 800)
        counts = np.bincount(idx, minlength=4)
        tol = 1 if method == "systematic" else 40
        assert np.all(np.abs(counts - 800 * w) <= tol)

    def test_same_seed_same_indices(self) -> None:
        w = np.random.default_rng(0).random(100)
        w /= w.sum()
        a = resample_indices(w, "systematic", np.random.default_rng(5))
        b = resample_indices(w, "systematic", np.random.default_rng(5))
        np.testing.assert_array_equal(a, b)


class TestGnssLikelihood:
    def test_outlier_mixture_is_normalised_and_flattens_the_tails(self) -> None:
        from rslpf.estimators.gnss import gnss_log_likelihood

        g = np.arange(-80.0, 80.0, 0.5)
        xy = np.stack(np.meshgrid(g, g), -1).reshape(-1, 2)
        fix, sigma = np.array([1.0, -2.0]), 2.0
        plain = gnss_log_likelihood(xy, fix, sigma)
        robust = gnss_log_likelihood(xy, fix, sigma, outlier_weight=0.05, outlier_scale=10.0)
        for ll in (plain, robust):
            assert np.exp(ll).sum() * 0.25 == pytest.approx(1.0, abs=0.01)
        at = lambda d: gnss_log_likelihood(fix[None] + [d, 0.0], fix, sigma, 0.05, 10.0)[0]  # noqa: E731
        # Beyond a few sigma the mixture is nearly flat: moving a particle from 8 to 5 sigma off
        # gains 0.2 nats, not the Gaussian's 19.5.
        assert at(5 * sigma) - at(8 * sigma) < 0.5 < 0.5 * (8**2 - 5**2)
        with pytest.raises(ConfigError):
            basic_filter_config(gnss_outlier_weight=1.0)


class TestParticleFilter:
    def test_initialise_and_circular_estimate(self) -> None:
        pf = ParticleFilter(basic_filter_config(n_particles=20000))
        pf.initialise(np.array([10.0, 20.0]), 2.0, np.pi - 0.01, 0.1, np.random.default_rng(0))
        mean, cov = pf.estimate()
        np.testing.assert_allclose(mean[:2], [10.0, 20.0], atol=0.05)
        assert abs(wrap_angle(mean[2] - (np.pi - 0.01))) < 0.005  # not pulled to 0 across +-pi
        np.testing.assert_allclose(np.sqrt(np.diag(cov)), [2.0, 2.0, 0.1], rtol=0.03)
        assert pf.effective_sample_size == pytest.approx(20000)

    def test_not_initialised_and_bad_config(self) -> None:
        with pytest.raises(ConfigError):
            ParticleFilter(basic_filter_config()).predict(np.zeros(3), np.random.default_rng(0))
        with pytest.raises(ConfigError):
            basic_filter_config(resampler="roulette")
        with pytest.raises(ConfigError):
            ParticleFilter(basic_filter_config()).initialise(
                np.array([np.nan, 0.0]), 1.0, 0.0, 0.1, np.random.default_rng(0)
            )

    def test_predict_moves_along_heading_and_predicted_pose_is_the_mean(self) -> None:
        pf = ParticleFilter(basic_filter_config())
        rng = np.random.default_rng(1)
        pf.initialise(np.array([0.0, 0.0]), 0.01, np.pi / 2, 0.001, rng)
        assert pf.predict(np.array([2.0, 0.0, 0.1]), rng) == "ok"
        np.testing.assert_allclose(pf.predicted_pose(), compose(np.array([0, 0, np.pi / 2]), [2.0, 0, 0.1]), atol=0.02)
        np.testing.assert_allclose(pf.predicted_pose(), pf.estimate()[0])

    def test_tempered_update_and_skips_never_reach_weights(self, drive_and_measurements) -> None:
        drive, meas = drive_and_measurements
        rng = np.random.default_rng(2)
        pf = ParticleFilter(basic_filter_config(likelihood_exponent=0.5))
        pf.initialise(drive.gnss[3], 5.0, drive.poses[3, 2], 0.1, rng)
        before = pf.log_weights.copy()
        assert pf.update(meas[3]) == "ok"
        expected = 0.5 * meas[3].log_likelihood(pf.particles)
        expected -= np.log(np.exp(before + expected).sum())
        np.testing.assert_allclose(pf.log_weights, before + expected, atol=1e-9)
        weights = pf.log_weights.copy()
        m = meas[4]
        bad = Measurement(m.prior_pose, m.grid_x, m.grid_y, m.log_surface, m.headings, np.full(m.headings.size, np.nan))
        with np.errstate(invalid="ignore"):
            assert pf.update(bad) == "nan"
        assert pf.update(None) == "none"
        assert pf.update_gnss(np.array([np.nan, np.nan]), np.nan) == "outage"
        np.testing.assert_array_equal(pf.log_weights, weights)
        assert pf.counts == {"measurement_nan": 1, "measurement_none": 1, "gnss_outage": 1}

    def test_low_quality_measurement_is_skipped(self) -> None:
        flat = SyntheticSensorConfig(flat_rate=1.0, outlier_rate=0.0)
        drive, meas = scenario(seed=4, n_frames=30, sensor=flat)
        pf = ParticleFilter(basic_filter_config(quality_threshold=0.1))
        pf.initialise(drive.gnss[0], 3.0, drive.poses[0, 2], 0.1, np.random.default_rng(0))
        assert meas[0].quality() < 0.1 and pf.update(meas[0]) == "low_quality"
        assert pf.counts["measurement_low_quality"] == 1

    def test_map_trust_follows_the_averaged_quality(self) -> None:
        drive, good = scenario(seed=4, n_frames=40)
        _, flat = scenario(seed=4, n_frames=40, sensor=SyntheticSensorConfig(flat_rate=1.0, outlier_rate=0.0))
        config = basic_filter_config(trust_quality=0.3, trust_alpha=0.25)
        pf = ParticleFilter(config)
        pf.initialise(drive.gnss[0], 3.0, drive.poses[0, 2], 0.1, np.random.default_rng(0))
        assert np.isnan(pf.map_quality) and not pf.map_trusted  # nothing measured yet
        pf.update(good[0])
        assert pf.map_quality == pytest.approx(good[0].quality()) and pf.map_trusted
        expected = good[0].quality()
        for m in flat[1:12]:  # a map the scans do not match: the average decays geometrically
            pf.update(m)
            expected += 0.25 * (m.quality() - expected)
        assert pf.map_quality == pytest.approx(expected) and not pf.map_trusted
        pf.update(None)  # no measurement leaves the average as it is
        assert pf.map_quality == pytest.approx(expected)

    def test_run_logs_map_trust(self, drive_and_measurements) -> None:
        drive, meas = drive_and_measurements
        run = run_filter(drive, meas, basic_filter_config(), seed=7)
        quality = np.array([r.map_quality for r in run.log])
        trusted = np.array([r.map_trusted for r in run.log])
        assert np.all(np.isfinite(quality[1:])) and np.all((quality[1:] >= 0) & (quality[1:] <= 1))
        np.testing.assert_array_equal(trusted, quality >= basic_filter_config().trust_quality)

    @pytest.mark.parametrize("field, value", [("trust_quality", 1.5), ("trust_alpha", 0.0)])
    def test_bad_trust_settings_are_refused(self, field: str, value: float) -> None:
        with pytest.raises(ConfigError, match=field):
            basic_filter_config(**{field: value})

    def test_accuracy_beats_single_frames(self, drive_and_measurements) -> None:
        drive, meas = drive_and_measurements
        run = run_filter(drive, meas, basic_filter_config(), seed=7)
        err = xy_errors(run.estimates, drive.poses)
        per_frame = measurement_xy_errors(meas, drive.poses)
        print(
            f"\nfilter mean |e_xy| {err.mean():.2f} m (median {np.median(err):.2f}), "
            f"measurements {per_frame.mean():.2f} m (median {np.median(per_frame):.2f})"
        )
        assert per_frame.mean() > 6.0  # 3 m errors and 10% outliers: the test is not trivial
        assert err.mean() < 1.5 and err.mean() < 0.25 * per_frame.mean()
        assert np.median(err) < 0.4 * np.median(per_frame)
        heading = np.degrees(np.abs(wrap_angle(run.estimates[:, 2] - drive.poses[:, 2])))
        assert heading.mean() < 1.5
        # The reported covariance is of the right size: most errors within 3 sigma.
        sd = np.sqrt(0.5 * (run.covariances[:, 0, 0] + run.covariances[:, 1, 1]))
        assert np.mean(err < 3 * np.sqrt(2) * sd) > 0.8
        again = run_filter(drive, meas, basic_filter_config(), seed=7)
        np.testing.assert_array_equal(run.estimates, again.estimates)

    @pytest.mark.parametrize("bias_model", [False, True])
    def test_faults_are_skipped_and_reported(self, drive_and_measurements, bias_model: bool) -> None:
        drive, meas, where = faulted(*drive_and_measurements)
        config = basic_filter_config()
        if bias_model:  # the pipeline's filter: map alignment with the GNSS bias, GNSS at full weight
            config = basic_filter_config(gnss_exponent=1.0, map_alignment=MapAlignmentConfig(gnss_bias=GnssBias()))
        run = run_filter(drive, meas, config, seed=3)
        assert np.all(np.isfinite(run.estimates)) and np.all(np.isfinite(run.covariances))
        skipped = run.skipped()
        assert skipped["odometry_missing"] == len(where["nan_odometry"])
        assert skipped["odometry_spike"] == len(where["spike"])
        assert skipped["gnss_outage"] == len(where["gnss_outage"])
        assert skipped["measurement_none"] == len(where["no_measurement"])
        assert [r.frame for r in run.log if r.odometry == "spike"] == where["spike"]
        err = xy_errors(run.estimates, drive.poses)
        print(f"\nfaulted drive: filter mean |e_xy| {err.mean():.2f} m, max {err.max():.2f} m; {skipped}")
        assert err.max() < 10.0
        if not bias_model:
            assert err.mean() < 2.0
        else:
            # With no map error to find, the alignment takes up this 50 s drive's GNSS bias (3.4 m
            # east): the faults must cost little beyond what the same filter has on the clean drive.
            clean = run_filter(*drive_and_measurements, config, seed=3)
            assert err.mean() < xy_errors(clean.estimates, drive_and_measurements[0].poses).mean() + 0.5


class TestRecovery:
    @pytest.mark.parametrize("seed", [0, 3])
    def test_kidnapped_vehicle_is_found_again(self, seed: int) -> None:
        k = 100
        drive, sensor = kidnapped(seed, frame=k)
        config = basic_filter_config(fuse_gnss=False)  # GNSS only seeds the recovery
        run = run_filter(drive, sensor, config, seed=seed)
        err = xy_errors(run.estimates, drive.poses)
        assert err[k - 20 : k].mean() < 2.5 and err[k] > 55.0
        found = int(np.flatnonzero(err[k:] < 5.0)[0])
        injected = sum(r.injected for r in run.log[k:])
        after = err[k + 15 :].mean()
        print(f"\nkidnapped by 59.4 m: under 5 m after {found} frames, then {after:.2f} m; {injected} injected")
        assert found <= 10
        assert after < 2.5
        lost = run_filter(drive, sensor, basic_filter_config(fuse_gnss=False, recovery=False), seed=seed)
        assert xy_errors(lost.estimates, drive.poses)[k + 15 :].mean() > 40.0

    def test_kidnapped_beyond_the_search_space_is_found_by_gnss(self) -> None:
        # 162 m: the truth leaves the measurement's +-64 m search space, whose surface is then
        # only background (nothing disagrees with the particles); the fused GNSS does.
        k = 100
        drive, sensor = kidnapped(2, frame=k, jump_xy=(150.0, -60.0))
        run = run_filter(drive, sensor, basic_filter_config(), seed=2)
        err = xy_errors(run.estimates, drive.poses)
        assert sensor(k + 1, run.predicted[k + 1]).extras["synthetic_kind"] == "outside"
        found = int(np.flatnonzero(err[k:] < 5.0)[0])
        print(f"\nkidnapped by 162 m: under 5 m after {found} frames, then {err[k + 15 :].mean():.2f} m")
        assert found <= 6 and err[k + 15 :].mean() < 2.5


class TestRecoveryAtStandstill:
    def test_no_injection_while_the_odometry_says_stationary(self) -> None:
        """A vehicle standing still whose measurements disagree with the particles: with the
        default speed gate the filter waits (and counts it); without it, it injects."""
        prior = np.array([0.0, 0.0, 0.3])
        grid = np.arange(-20.0, 20.0 + 1e-9, 1.0)
        gx, gy = np.meshgrid(grid, grid)
        heads = prior[2] + np.radians(np.arange(-22.0, 23.0))

        def peak_at(east: float) -> Measurement:
            surface = np.log(np.exp(-0.5 * ((gx - east) ** 2 + gy**2) / 1.5**2) + 1e-12)
            return Measurement.from_scores(prior, grid, grid, surface, heads, -0.5 * ((heads - prior[2]) / 0.02) ** 2)

        agree, far = peak_at(0.0), peak_at(15.0)  # then 15 m east of the particles
        counts = {}
        for gate in (0.5, 0.0):
            pf = ParticleFilter(basic_filter_config(n_particles=300, recovery_min_speed_mps=gate))
            rng = np.random.default_rng(0)
            pf.initialise(prior[:2], 1.0, prior[2], 0.05, rng)
            injected = 0
            for k in range(60):
                pf.predict(np.zeros(3), rng, 0.25)
                pf.update(agree if k < 30 else far)
                pf.update_gnss(prior[:2], 1.0, prior[2], 0.05)
                injected += pf.resample_if_needed(rng)[1]
            counts[gate] = (injected, pf.counts["recovery_while_stationary"])
        assert counts[0.5][0] == 0 and counts[0.5][1] > 0
        assert counts[0.0][0] > 0 and counts[0.0][1] == 0


class TestRecoveryFromGnssOutliers:
    def test_a_fix_the_measurement_rejects_is_not_fused_and_draws_no_particles(self) -> None:
        """Multipath: the fixes jump 12 m east while every measurement agrees with the particles.
        With the gate the filter fuses none of them, injects nothing and stays put; without it
        the fixes pull it over and particles are drawn around them."""
        prior = np.array([0.0, 0.0, 0.3])
        grid = np.arange(-20.0, 20.0 + 1e-9, 1.0)
        gx, gy = np.meshgrid(grid, grid)
        heads = prior[2] + np.radians(np.arange(-22.0, 23.0))
        surface = np.log(np.exp(-0.5 * (gx**2 + gy**2) / 1.5**2) + 1e-12)
        agree = Measurement.from_scores(prior, grid, grid, surface, heads, -0.5 * ((heads - prior[2]) / 0.02) ** 2)
        outcome = {}
        for gate in (True, False):
            config = basic_filter_config(n_particles=300, gnss_exponent=0.5, recovery_min_speed_mps=0.0, gnss_gate=gate)
            pf = ParticleFilter(config)
            rng = np.random.default_rng(0)
            pf.initialise(prior[:2], 1.0, prior[2], 0.05, rng)
            injected = 0
            for k in range(60):
                pf.predict(np.zeros(3), rng, 0.25)
                pf.update(agree)
                fix = prior[:2] + (np.array([12.0, 0.0]) if k >= 30 else 0.0)
                pf.update_gnss(fix, 1.0, prior[2], 0.05)
                injected += pf.resample_if_needed(rng)[1]
            outcome[gate] = (injected, pf.counts["gnss_gated"], float(np.hypot(*pf.estimate()[0][:2])))
        assert outcome[True][0] == 0 and outcome[False][0] > 0 and outcome[False][1] == 0
        assert outcome[True][1] == 30 and outcome[True][2] < 1.0 and outcome[False][2] > 10.0  # m from the truth
