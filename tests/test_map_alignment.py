"""rslpf.estimators.map_alignment: the map's georeferencing error as an SE(2) transform, its online
estimate, the smoother's alignment variable (numerical Jacobians) and both estimators on a
drive whose map is misregistered."""

from __future__ import annotations

import gtsam
import numpy as np
import pytest
from estimation_helpers import basic_filter_config, basic_smoother_config, xy_errors

from rslpf.errors import ConfigError
from rslpf.estimators.filter import run_filter
from rslpf.estimators.map_alignment import MapAlignmentConfig, OnlineMapAlignment
from rslpf.estimators.mixture_factor import aligned_max_mixture_error, mixture_components
from rslpf.estimators.smoother import smooth_drive
from rslpf.estimators.synthetic import (
    SyntheticDriveConfig,
    SyntheticSensorConfig,
    synthetic_drive,
    synthetic_measurements,
)
from rslpf.geometry import RasterGeoref
from rslpf.maps.alignment import MapAlignment, alignment_from_georef_error
from rslpf.maps.satellite import SatelliteMap
from rslpf.sim.satellite import world_to_image_point

TRUE = MapAlignment(np.array([1000.0, 2000.0]), np.array([3.0, -2.0]), float(np.radians(1.0)))


def misregistered_scenario(seed: int = 0, n_frames: int = 600):
    """A 1.2 km synthetic drive whose measurements see the world through TRUE: a 1 degree
    rotation about the start and a 3.6 m shift, up to ~20 m at the far end. GNSS has a 1 m
    bias wandering over 30 s (a larger bias over a short drive is confounded with the
    alignment: both are slowly varying offsets)."""
    rng = np.random.default_rng(seed)
    drive = synthetic_drive(SyntheticDriveConfig(n_frames=n_frames, yaw_rate_sigma=0.03, gnss_bias_sigma_m=1.0), rng)
    sensor = SyntheticSensorConfig(outlier_rate=0.05, error_sigma_m=1.5, error_correlation=0.3)
    return drive, synthetic_measurements(TRUE.to_map(drive.poses), sensor, rng)


class TestMapAlignment:
    def test_to_world_inverts_to_map(self) -> None:
        poses = np.array([[1000.0, 2000.0, 0.1], [1500.0, 1800.0, 3.1], [0.0, 0.0, -3.0]])
        back = TRUE.to_world(TRUE.to_map(poses))
        np.testing.assert_allclose(back[:, :2], poses[:, :2], atol=1e-9)
        np.testing.assert_allclose(np.angle(np.exp(1j * (back[:, 2] - poses[:, 2]))), 0.0, atol=1e-12)
        # the pivot moves by the shift only; headings turn by the rotation
        np.testing.assert_allclose(TRUE.to_map(TRUE.pivot), TRUE.pivot + TRUE.shift)
        assert TRUE.to_map(poses)[0, 2] == pytest.approx(0.1 + np.radians(1.0))

    def test_another_pivot_is_the_same_transform(self) -> None:
        moved = TRUE.at_pivot(np.array([-300.0, 50.0]))
        pts = np.random.default_rng(0).uniform(-3000, 3000, (20, 2))
        np.testing.assert_allclose(moved.to_map(pts), TRUE.to_map(pts), atol=1e-9)

    def test_matches_the_simulators_georeferencing_error(self) -> None:
        error = {"centre_xy": [10.0, -20.0], "dtheta_rad": 0.004, "dx_m": 1.2, "dy_m": -0.7}
        georef = RasterGeoref(-500.0, 500.0, 1.0, 1000, 1000)
        sat = SatelliteMap(
            np.zeros((1000, 1000, 3), np.float32),
            georef,
            crs="local",
            source="test",
            meta={"georef_error": error, "parallax_m_per_m": [0.0, 0.0]},
        )
        pts = np.array([[0.0, 0.0], [400.0, -300.0], [-450.0, 420.0]])
        expected = world_to_image_point(sat, pts)
        np.testing.assert_allclose(georef.pixel_from_world(alignment_from_georef_error(error).to_map(pts)), expected)


class TestOnlineMapAlignment:
    def test_recovers_rotation_and_shift_and_gates_wrong_peaks(self) -> None:
        rng = np.random.default_rng(1)
        world = np.column_stack([np.linspace(1000, 3000, 600), 2000 + 40 * np.sin(np.linspace(0, 6, 600))])
        seen = TRUE.to_map(world) + rng.normal(0, 1.0, world.shape)
        wrong = rng.random(600) < 0.15
        seen[wrong, 1] += 12.0  # the other carriageway
        gnss = world + rng.normal(0, 2.0, world.shape)
        est = OnlineMapAlignment(MapAlignmentConfig(exponent=1.0))
        for z, g in zip(seen, gnss, strict=True):
            est.add(z, np.eye(2), g, 2.0)
        a = est.estimate
        assert np.degrees(a.rotation) == pytest.approx(1.0, abs=0.05)
        np.testing.assert_allclose(a.to_map(world), TRUE.to_map(world), atol=0.8)
        assert est.gated >= 0.7 * wrong.sum() and est.used >= 450

    def test_prior_alone_is_identity_and_bad_input_is_ignored(self) -> None:
        est = OnlineMapAlignment()
        assert est.estimate.rotation == 0.0 and np.all(est.estimate.shift == 0.0)
        assert not est.add(np.array([np.nan, 0.0]), np.eye(2), np.zeros(2), 2.0)
        assert not est.add_measurement(None, np.zeros(2), 2.0)
        assert est.used == 0 and est.pivot is None
        np.testing.assert_allclose(np.sqrt(np.diag(est.covariance)), [10.0, 10.0, np.radians(0.5)])
        with pytest.raises(ConfigError):
            MapAlignmentConfig(exponent=0.0)


def _numerical(fn, pose: gtsam.Pose2, eps: float = 1e-6) -> np.ndarray:
    cols = []
    for j in range(3):
        step = np.zeros(3)
        step[j] = eps
        cols.append((fn(pose.retract(step)) - fn(pose.retract(-step))) / (2 * eps))
    return np.stack(cols, 1)


class TestAlignedMixtureFactor:
    @pytest.mark.parametrize("offset", [(0.0, 0.0, 0.0), (2.0, -1.5, 0.02), (-6.0, 3.0, -0.05)])
    def test_jacobians_match_numerical(self, offset) -> None:
        from test_mixture_factor import PRIOR, two_peak_measurement

        comps = mixture_components(two_peak_measurement())
        pivot = np.array([90.0, -40.0])
        pose = gtsam.Pose2(PRIOR[0] + 8.5 + offset[0], PRIOR[1] - 3.0 + offset[1], PRIOR[2] + offset[2])
        align = gtsam.Pose2(0.7, -0.4, 0.01)
        _, (j_pose, j_align) = aligned_max_mixture_error(pose, align, pivot, comps, jacobian=True)
        np.testing.assert_allclose(
            j_pose, _numerical(lambda p: aligned_max_mixture_error(p, align, pivot, comps)[0], pose), atol=1e-5
        )
        np.testing.assert_allclose(
            j_align, _numerical(lambda a: aligned_max_mixture_error(pose, a, pivot, comps)[0], align), atol=1e-5
        )

    def test_identity_alignment_is_the_plain_factor(self) -> None:
        from test_mixture_factor import PRIOR, two_peak_measurement

        from rslpf.estimators.mixture_factor import max_mixture_error

        comps = mixture_components(two_peak_measurement())
        pose = gtsam.Pose2(PRIOR[0] + 7.0, PRIOR[1] - 4.5, PRIOR[2])
        e, _ = aligned_max_mixture_error(pose, gtsam.Pose2(), np.array([5.0, 5.0]), comps)
        np.testing.assert_allclose(e, max_mixture_error(np.array([pose.x(), pose.y(), pose.theta()]), comps)[0])


class TestEstimatorsOnAMisregisteredMap:
    def test_smoother_estimates_the_alignment_and_keeps_the_measurements(self) -> None:
        drive, meas = misregistered_scenario()
        plain = smooth_drive(drive, meas, basic_smoother_config(), covariances=False)
        cfg = basic_smoother_config(
            map_alignment=MapAlignmentConfig(shift_sigma_m=5.0, rotation_sigma_rad=np.radians(2.0))
        )
        aligned = smooth_drive(drive, meas, cfg, covariances=False)
        e_plain, e_aligned = xy_errors(plain.estimates, drive.poses), xy_errors(aligned.estimates, drive.poses)
        # GNSS alone holds the plain smoother near the truth, but it has to take a quarter of the
        # measurements for outliers; aligned, only about the 5% that are.
        assert e_aligned.mean() <= 1.02 * e_plain.mean(), (e_aligned.mean(), e_plain.mean())
        assert len(aligned.outlier_frames) < 0.3 * len(plain.outlier_frames) and len(aligned.outlier_frames) < 45
        a = aligned.map_alignment
        assert np.degrees(a.rotation) == pytest.approx(1.0, abs=0.25)
        np.testing.assert_allclose(a.to_map(drive.poses[:, :2]), TRUE.to_map(drive.poses[:, :2]), atol=4.0)
        assert plain.map_alignment is None
        with pytest.raises(ConfigError, match="max_mixture"):
            basic_smoother_config(measurement_factor="gaussian", map_alignment=MapAlignmentConfig())

    def test_incremental_smoother_agrees(self) -> None:
        drive, meas = misregistered_scenario(seed=2, n_frames=150)
        cfg = basic_smoother_config(
            map_alignment=MapAlignmentConfig(shift_sigma_m=5.0, rotation_sigma_rad=np.radians(2.0))
        )
        batch = smooth_drive(drive, meas, cfg, covariances=False)
        inc = smooth_drive(drive, meas, cfg, incremental=True)
        np.testing.assert_allclose(inc.estimates[-1, :2], batch.estimates[-1, :2], atol=0.5)
        assert np.all(np.isfinite(inc.covariances))

    def test_particle_filter_with_online_alignment(self) -> None:
        drive, meas = misregistered_scenario(seed=3)
        base = basic_filter_config(n_particles=500)
        plain = run_filter(drive, meas, base, seed=0)
        cfg = basic_filter_config(
            n_particles=500, map_alignment=MapAlignmentConfig(shift_sigma_m=5.0, rotation_sigma_rad=0.035)
        )
        aligned = run_filter(drive, meas, cfg, seed=0)
        e_plain, e_aligned = xy_errors(plain.estimates, drive.poses), xy_errors(aligned.estimates, drive.poses)
        assert e_aligned[200:].mean() < 0.5 * e_plain[200:].mean(), (e_aligned[200:].mean(), e_plain[200:].mean())
        assert np.degrees(aligned.map_alignment.rotation) == pytest.approx(1.0, abs=0.3)
        assert plain.map_alignment is None
