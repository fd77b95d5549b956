"""ParticleFilter: Monte Carlo localisation of (x, y, theta) with RSL-Net measurements,
odometry and GNSS.

State: particles (N, 3) world frame (m, m, rad) and log-weights (N,). Each frame:
``predict`` (odometry motion model), ``predicted_pose`` (where the caller crops the
satellite map), ``update`` (the measurement's log-likelihood, tempered because consecutive
frames' errors are correlated), ``update_gnss``, ``estimate``, ``resample_if_needed``.

Recovery follows Augmented MCL (Thrun et al., Probabilistic Robotics, 8.3.5): short- and
long-term averages w_fast, w_slow of the measurement likelihood; while w_fast / w_slow is low
the filter is lost and a share of the particles is re-drawn around the GNSS fix and heading
prior. The likelihood averaged is the particles' mean likelihood relative to the
likelihood at the measurement's own mode, a number in (0, 1]: unit-free, and a flat
(uninformative) measurement scores near 1, not as a lost filter. Fused GNSS fixes keep
averages of their own (a fix far from every particle says "lost" even when the truth has left
the radar's search space); the smaller ratio decides. A fix that the frame's measurement
rejects while it accepts the filter's estimate (both against the measurement's 99% region) is
taken for a GNSS outlier (multipath): it is not fused, and unless the radar says lost too
nothing is injected around it.

With ``map_alignment`` the filter also estimates the map's georeferencing error
(``rslpf.estimators.map_alignment``) from each frame's measurement mode and GNSS fix, and weighs its
particles by the measurement at their poses mapped into the map's frame (``align_map`` before
``update``); the crop centre is the prediction in the map's frame (``map_pose``). When that
alignment also models the GNSS bias (``MapAlignmentConfig.gnss_bias``), each fix is fused less
the bias it predicts for the fix's time (from the frames before), with the white part of the
reported sigma plus the bias's own uncertainty: a bias that wanders over tens of seconds then
no longer drags the particles along.
"""

from __future__ import annotations

import logging
from collections import Counter
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field

import numpy as np

from ..data.drive import Drive
from ..errors import ConfigError, ShapeError
from ..geometry import wrap_angle
from ..maps.alignment import MapAlignment
from ..sensor.measurement import Measurement
from .gnss import gnss_log_likelihood, valid_fix
from .gnss_bias import GnssBias
from .map_alignment import MapAlignmentConfig, OnlineMapAlignment
from .motion_model import MotionNoise, MotionResolver, _wrap, sample_odometry
from .particles import RESAMPLERS, LikelihoodAverages, logsumexp, resample_indices

__all__ = [
    "ParticleFilterConfig",
    "ParticleFilter",
    "FrameLog",
    "FilterRun",
    "LikelihoodAverages",
    "resample_indices",
    "run_filter",
]

log = logging.getLogger(__name__)

# An unknown time step jumps the clock so far that GnssBias.link forgets the bias, as the smoother's
# chain break does.
_UNKNOWN_GAP_S = 1e6

_CHI2_2DOF_99 = 9.21  # chi-square, 2 dof, 99%

# ParticleFilterConfig.trust_quality: the largest threshold that leaves at most 5% of the right-map
# frames untrusted, pooled over the validation drives urban:2001 and highway:2002 (GNSS on and
# off) and the ten drives of the validation suite, with the default heading mode
# (benchmarks/quality_gate.py --suite benchmarks/results/worlds_validation.json); with the shipped
# weights and the filter below, 0.6% of the suite's urban frames, 17.2% of its highway frames. The
# earlier values, one per simulator, weights and filter, are in CHANGELOG.md.
TRUST_QUALITY = 0.36

# The filter's motion noise (the odometry model's variances times this) and its map alignment's
# prior sigma on the map's shift (m): chosen together on the ten worlds of the validation suite by
# replaying each world's recorded closed-loop measurements through variants of the filter (mean
# e_xy over the worlds and two filter seeds 1.619 -> 1.547 m; docs/results.md). A looser motion
# model keeps particles around a measurement that odometry drift has moved from; the tighter
# prior lets the map alignment take less of the drive's mean GNSS bias for the map's error. The
# smoother keeps the odometry's own noise and the 10 m prior: replayed the same way, 3 m did no better
# (1.35 m over the worlds either way, better in town and worse on the highways).
FILTER_MOTION_VARIANCE_SCALE = 2.0
FILTER_MAP_SHIFT_SIGMA_M = 3.0


@dataclass(frozen=True)
class ParticleFilterConfig:
    """Particle filter settings. Metres, radians, shares of the particle count.

    The defaults are the tuned preset (``rslpf.estimators.presets``, "tuned"): what
    ``rslpf.run`` runs and its figures measure, chosen on validation worlds only.

    likelihood_exponent: the measurement log-likelihood is multiplied by it (< 1 tempers a
        likelihood whose errors are correlated between consecutive frames).
    fuse_gnss / gnss_sigma_scale / gnss_exponent: GNSS as a likelihood every frame. Its errors
        are a slowly wandering bias: with the map alignment's GNSS bias model each fix counts
        fully (exponent 1), less its predicted bias; without it, correlated fixes are tempered
        (0.5). gnss_outlier_weight / gnss_outlier_scale: its Gaussian mixed with a wider one
        (multipath outliers: the reported sigma is optimistic exactly then).
    quality_threshold: measurements whose quality() is below it are skipped.
    trust_quality, trust_alpha: the filter trusts its map while the exponential average (weight
        ``trust_alpha`` per measurement) of its measurements' quality() is at least
        ``trust_quality`` (``map_trusted``). A map of the wrong place, or a radar that sees
        nothing the map has, gives flat or multimodal surfaces; the particles may still look
        converged, since odometry and the last good measurements hold them together, but a
        converged filter on an untrusted map is no answer to be confident in. Chosen on
        validation worlds (``benchmarks/quality_gate.py``).
    resample_threshold: resample when ESS < resample_threshold * N.
    alpha_slow, alpha_fast, recovery_ratio, max_inject_fraction: Augmented MCL; inject
        min(max_inject_fraction, 1 - w_fast / w_slow) of the particles while the ratio is
        below recovery_ratio.
    inject_sigma_scale, inject_min_sigma_xy, inject_heading_sigma: spread of injected
        particles around the GNSS fix (reported sigma times the scale, at least the minimum)
        and the heading prior (or the current mean heading when none is known).
    recovery_from_measurement: also inject around the measurement's mode (sensor resetting).
    gnss_gate: a fix that the frame's measurement rejects while accepting the estimate is
        neither fused nor, unless the radar says lost too, a reason to inject (a multipath
        outlier would otherwise pull the particles, and injected ones, to itself).
    recovery_min_speed_mps: no injection while the odometry says the vehicle moves slower than
        this: standing still it cannot get lost, its scans repeat (so do their errors) and the
        GNSS course over ground, the injected particles' heading prior, is meaningless.
    motion: the odometry model, by default with its variances times ``FILTER_MOTION_VARIANCE_SCALE``.
    map_alignment: estimate the map's georeferencing error online with these settings, by
        default with the GNSS bias in its state and a ``FILTER_MAP_SHIFT_SIGMA_M`` prior on the
        map's shift (None: off).
    """

    n_particles: int = 2000
    motion: MotionNoise = field(default_factory=lambda: MotionNoise().inflated(FILTER_MOTION_VARIANCE_SCALE))
    likelihood_exponent: float = 0.5
    quality_threshold: float = 0.0
    trust_quality: float = TRUST_QUALITY
    trust_alpha: float = 0.25
    fuse_gnss: bool = True
    gnss_sigma_scale: float = 1.0
    gnss_exponent: float = 1.0
    gnss_outlier_weight: float = 0.05
    gnss_outlier_scale: float = 10.0
    resample_threshold: float = 0.5
    resampler: str = "systematic"
    recovery: bool = True
    alpha_slow: float = 0.01
    alpha_fast: float = 0.25
    recovery_ratio: float = 0.5
    max_inject_fraction: float = 0.25
    inject_sigma_scale: float = 2.0
    inject_min_sigma_xy: float = 3.0
    inject_heading_sigma: float = 0.15
    recovery_from_measurement: bool = False
    recovery_min_speed_mps: float = 0.5  # urban:2001 (validation): fewer heading slips at standstill
    gnss_gate: bool = True
    map_alignment: MapAlignmentConfig | None = field(
        default_factory=lambda: MapAlignmentConfig(shift_sigma_m=FILTER_MAP_SHIFT_SIGMA_M, gnss_bias=GnssBias())
    )

    def __post_init__(self) -> None:
        if self.n_particles < 2:
            raise ConfigError(f"ParticleFilterConfig: n_particles must be >= 2, got {self.n_particles}")
        if self.resampler not in RESAMPLERS:
            raise ConfigError(f"ParticleFilterConfig: resampler must be one of {RESAMPLERS}")
        if not 0 < self.likelihood_exponent <= 1 or not 0 <= self.gnss_exponent <= 1:
            raise ConfigError("ParticleFilterConfig: exponents must lie in (0, 1]")
        if not 0 < self.alpha_slow < self.alpha_fast <= 1:
            raise ConfigError("ParticleFilterConfig: need 0 < alpha_slow < alpha_fast <= 1")
        if not 0 <= self.gnss_outlier_weight < 1 or self.gnss_outlier_scale <= 1:
            raise ConfigError("ParticleFilterConfig: need 0 <= gnss_outlier_weight < 1 and gnss_outlier_scale > 1")
        if not 0 <= self.trust_quality <= 1 or not 0 < self.trust_alpha <= 1:
            raise ConfigError(
                f"ParticleFilterConfig: need trust_quality in [0, 1] and trust_alpha in (0, 1], got "
                f"{self.trust_quality}, {self.trust_alpha}"
            )
        if not 0 <= self.max_inject_fraction <= 1 or not 0 < self.resample_threshold <= 1:
            raise ConfigError("ParticleFilterConfig: fractions must lie in [0, 1]")


class ParticleFilter:
    """Monte Carlo localisation; see the module docstring. ``counts`` records every update
    skipped and why (missing/spike odometry, None/NaN/low-quality measurement, GNSS outage)."""

    def __init__(self, config: ParticleFilterConfig | None = None) -> None:
        self.config = config or ParticleFilterConfig()
        self.particles = np.zeros((0, 3))
        self.log_weights = np.zeros(0)
        self.counts: Counter[str] = Counter()
        self._resolver = MotionResolver(self.config.motion)
        self._radar_average = LikelihoodAverages(self.config.alpha_slow, self.config.alpha_fast)
        self._gnss_average = LikelihoodAverages(self.config.alpha_slow, self.config.alpha_fast)
        self._recovery_prior: tuple[np.ndarray, float, float, float] | None = None
        self._last_measurement: Measurement | None = None
        self._gnss_gated = False  # this frame's fix was rejected by its measurement
        self._predicted: np.ndarray | None = None
        self._peak: tuple[Measurement | None, float] = (None, 0.0)
        self._speed = np.inf  # m/s by the last odometry; unknown before the first predict
        self._quality_average = np.nan  # of the measurements' quality(); NaN before the first
        self.alignment = OnlineMapAlignment(self.config.map_alignment) if self.config.map_alignment else None
        self.time_s = 0.0  # since initialisation, by the predicts' dt (s)

    # -- set-up ---------------------------------------------------------------------------
    @property
    def initialised(self) -> bool:
        return self.particles.shape[0] > 0

    def initialise(
        self,
        gnss_xy: np.ndarray,
        gnss_sigma: float,
        heading: float,
        heading_sigma: float,
        rng: np.random.Generator,
    ) -> None:
        """Draw N particles around a GNSS fix (m, world) with ``gnss_sigma`` per axis and a
        heading prior (rad; NaN: uniform heading); equal weights."""
        if not valid_fix(gnss_xy, gnss_sigma):
            raise ConfigError(f"ParticleFilter.initialise: invalid GNSS fix {gnss_xy} +- {gnss_sigma}")
        n = self.config.n_particles
        self.particles = self._draw(n, np.asarray(gnss_xy, np.float64), gnss_sigma, heading, heading_sigma, rng)
        self.log_weights = np.full(n, -np.log(n))
        self._predicted = self._mean()

    @staticmethod
    def _draw(
        n: int, xy: np.ndarray, sigma: float, heading: float, heading_sigma: float, rng: np.random.Generator
    ) -> np.ndarray:
        out = np.empty((n, 3))
        out[:, :2] = xy[None, :] + sigma * rng.standard_normal((n, 2))
        if np.isfinite(heading) and np.isfinite(heading_sigma):
            out[:, 2] = wrap_angle(heading + heading_sigma * rng.standard_normal(n))
        else:
            out[:, 2] = rng.uniform(-np.pi, np.pi, n)
        return out

    # -- motion ---------------------------------------------------------------------------
    def predict(self, odometry: np.ndarray, rng: np.random.Generator, dt_s: float | None = None) -> str:
        """Move every particle by the odometry (3,) (previous vehicle frame) with sampled
        noise; NaN or implausible odometry falls back to the motion model's default with
        inflated noise. Returns the motion's status ("ok", "missing", "spike")."""
        self._require_init("predict")
        motion = self._resolver.resolve(odometry, dt_s)
        if motion.status != "ok":
            self.counts[f"odometry_{motion.status}"] += 1
            log.debug("odometry %s: moving by %s with inflated noise", motion.status, motion.delta)
        self.particles = sample_odometry(self.particles, motion, self.config.motion, rng)
        self._speed = float(np.hypot(*motion.delta[:2])) / (dt_s if dt_s and dt_s > 0 else 0.25)
        known = dt_s is not None and np.isfinite(dt_s) and dt_s > 0
        self.time_s += float(dt_s) if known else _UNKNOWN_GAP_S
        self._recovery_prior = None
        self._last_measurement = None
        self._gnss_gated = False
        self._predicted = self._mean()
        return motion.status

    def predicted_pose(self) -> np.ndarray:
        """(3,) the weighted mean pose after the last predict (or initialise): where the
        caller should crop the satellite map for this frame's measurement."""
        self._require_init("predicted_pose")
        assert self._predicted is not None
        return self._predicted.copy()

    # -- measurements ---------------------------------------------------------------------
    def update(self, measurement: Measurement | None) -> str:
        """Weight the particles by the measurement's tempered log-likelihood. Returns "ok",
        or why it was skipped: "none", "nan" (a non-finite likelihood), "low_quality"."""
        self._require_init("update")
        if measurement is None:
            return self._skip("measurement_none", "none")
        quality = measurement.quality()
        self._average_quality(quality)
        if self.config.quality_threshold > 0 and quality < self.config.quality_threshold:
            return self._skip("measurement_low_quality", "low_quality")
        ll = measurement.log_likelihood(self.map_pose(self.particles))
        peak = self._peak_log_likelihood(measurement)
        if not (np.all(np.isfinite(ll)) and np.isfinite(peak)):
            return self._skip("measurement_nan", "nan")
        # Log-weights stay normalised, so their log-sum after the update is the log of the
        # particle set's mean likelihood; relative to the mode's it lies in (0, ~1].
        log_w = self.log_weights + self.config.likelihood_exponent * ll
        total = logsumexp(log_w)
        self._radar_average.add(min(total - self.config.likelihood_exponent * peak, 0.0))
        self.log_weights = log_w - total
        self._last_measurement = measurement
        return "ok"

    def _average_quality(self, quality: float) -> None:
        if not np.isfinite(quality):
            return
        if np.isnan(self._quality_average):
            self._quality_average = quality
        else:
            self._quality_average += self.config.trust_alpha * (quality - self._quality_average)

    @property
    def map_quality(self) -> float:
        """The exponential average of the measurements' quality() in [0, 1]; NaN before the first."""
        return float(self._quality_average)

    @property
    def map_trusted(self) -> bool:
        """Whether the recent measurements agree with the map well enough to trust the filter's
        estimate (``map_quality`` >= ``trust_quality``); False before any measurement."""
        return bool(self._quality_average >= self.config.trust_quality)

    def map_pose(self, poses: np.ndarray) -> np.ndarray:
        """World poses (..., 3) in the map's frame under the current alignment estimate (as is
        without ``map_alignment``)."""
        return poses if self.alignment is None else self.alignment.estimate.to_map(poses)

    def world_pose(self, poses: np.ndarray) -> np.ndarray:
        """Map-frame poses (..., 3), e.g. a measurement's mode, in the world frame under the
        current alignment estimate (the inverse of ``map_pose``)."""
        return poses if self.alignment is None else self.alignment.estimate.to_world(poses)

    def align_map(self, measurement: Measurement | None, xy: np.ndarray | None, sigma: float | None) -> bool:
        """Feed one frame's measurement mode and GNSS fix to the map alignment; whether it was
        used (False without ``map_alignment``, a measurement, a fix, or when gated)."""
        if self.alignment is None or measurement is None:
            return False
        if self.config.quality_threshold > 0 and measurement.quality() < self.config.quality_threshold:
            return False
        return self.alignment.add_measurement(measurement, xy, sigma, self.time_s)

    def update_gnss(
        self,
        xy: np.ndarray | None,
        sigma: float | None,
        heading: float = np.nan,
        heading_sigma: float = np.nan,
    ) -> str:
        """Remember a GNSS fix (and heading prior, e.g. its course over ground) for recovery
        and, if ``fuse_gnss``, weight the particles by its Gaussian likelihood. Returns
        "fused", "stored" (not fused), "gated" (rejected by the frame's measurement, see
        ``gnss_gate``) or "outage" (NaN fix, skipped)."""
        self._require_init("update_gnss")
        if not valid_fix(xy, sigma):
            return self._skip("gnss_outage", "outage")
        fix = np.asarray(xy, np.float64)
        self._recovery_prior = (fix, float(sigma), float(heading), float(heading_sigma))
        if not self.config.fuse_gnss or self.config.gnss_exponent == 0:
            return "stored"
        cfg = self.config
        sigma_used = float(sigma)
        bias = None if self.alignment is None else self.alignment.gnss_bias(self.time_s)
        if bias is not None:  # the fix less its bias as the alignment's model predicts it
            assert cfg.map_alignment is not None and cfg.map_alignment.gnss_bias is not None
            fix = fix - bias[0]
            sigma_used = float(
                np.sqrt(cfg.map_alignment.gnss_bias.white_sigma(sigma_used) ** 2 + 0.5 * np.trace(bias[1]))
            )
        if cfg.gnss_gate and self._measurement_rejects_fix(fix):
            self._gnss_gated = True
            return self._skip("gnss_gated", "gated")
        sigma_used *= cfg.gnss_sigma_scale
        ll = cfg.gnss_exponent * gnss_log_likelihood(
            self.particles[:, :2], fix, sigma_used, cfg.gnss_outlier_weight, cfg.gnss_outlier_scale
        )
        log_w = self.log_weights + ll
        total = logsumexp(log_w)
        # A GNSS fix far from every particle also says "lost", even when the radar's search
        # space no longer holds the truth (its surface then has no peak to disagree with).
        peak = cfg.gnss_exponent * float(
            gnss_log_likelihood(fix[None, :], fix, sigma_used, cfg.gnss_outlier_weight, cfg.gnss_outlier_scale)[0]
        )
        self._gnss_average.add(min(total - peak, 0.0))
        self.log_weights = log_w - total
        return "fused"

    def _peak_log_likelihood(self, measurement: Measurement) -> float:
        """The measurement's log-likelihood at its own mode (cached per measurement)."""
        if self._peak[0] is not measurement:
            self._peak = (measurement, float(measurement.log_likelihood(measurement.pose[None, :])[0]))
        return self._peak[1]

    def _set_log_weights(self, log_weights: np.ndarray) -> None:
        self.log_weights = log_weights - logsumexp(log_weights)

    def _skip(self, key: str, status: str) -> str:
        self.counts[key] += 1
        return status

    # -- lost-filter detection and resampling ---------------------------------------------
    @property
    def recovery_ratio(self) -> float:
        """w_fast / w_slow, the smaller of the measurements' and (when fused) GNSS's; 1 before
        any update; low means lost."""
        return min(self._radar_average.ratio, self._gnss_average.ratio)

    @property
    def effective_sample_size(self) -> float:
        """1 / sum(w^2) of the normalised weights, in [1, N]."""
        return float(np.exp(-logsumexp(2.0 * self.log_weights)))

    def resample_if_needed(self, rng: np.random.Generator) -> tuple[bool, int]:
        """Resample when the ESS is below the threshold or particles are to be injected;
        returns (resampled, number of particles injected)."""
        self._require_init("resample")
        n = self.particles.shape[0]
        inject = self._inject_count(n)
        if inject == 0 and self.effective_sample_size >= self.config.resample_threshold * n:
            return False, 0
        weights = np.exp(self.log_weights)
        keep = resample_indices(weights / weights.sum(), self.config.resampler, rng, n - inject)
        fresh = self._injected(inject, rng)
        self.particles = np.concatenate([self.particles[keep], fresh], 0)
        self.log_weights = np.full(n, -np.log(n))
        if inject:
            self.counts["particles_injected"] += inject
            # Judge the injected particles afresh: without this reset, the broader cloud they
            # make keeps w_fast low and the filter keeps injecting after it has recovered.
            self._radar_average.restart_fast()
            self._gnss_average.restart_fast()
        return True, inject

    def _inject_count(self, n: int) -> int:
        ratio = self.recovery_ratio
        if not self.config.recovery or ratio >= self.config.recovery_ratio:
            return 0
        if self._speed < self.config.recovery_min_speed_mps:
            self.counts["recovery_while_stationary"] += 1
            return 0
        if self._gnss_gated and self._radar_average.ratio >= self.config.recovery_ratio:
            self.counts["recovery_gnss_outlier"] += 1
            return 0
        if self._recovery_prior is None and not (self.config.recovery_from_measurement and self._last_measurement):
            self.counts["recovery_without_prior"] += 1
            return 0
        return int(round(n * min(self.config.max_inject_fraction, 1.0 - ratio)))

    def _measurement_rejects_fix(self, fix: np.ndarray) -> bool:
        """Whether this frame's measurement puts the GNSS ``fix`` outside its 99% position
        region and the filter's estimate inside it (world frame)."""
        m = self._last_measurement
        if m is None:
            return False
        mode = self.world_pose(m.pose)
        cov = m.covariance()[:2, :2]
        if not (np.all(np.isfinite(cov)) and np.all(np.isfinite(mode))):
            return False

        def outside(xy: np.ndarray) -> bool:
            d = xy - mode[:2]
            return float(d @ np.linalg.solve(cov, d)) > _CHI2_2DOF_99

        return outside(fix) and not outside(self.estimate()[0][:2])

    def _injected(self, count: int, rng: np.random.Generator) -> np.ndarray:
        if count == 0:
            return np.zeros((0, 3))
        sources: list[tuple[np.ndarray, float, float, float]] = []
        if self._recovery_prior is not None:
            xy, sigma, heading, heading_sigma = self._recovery_prior
            if not np.isfinite(heading):
                heading, heading_sigma = self.estimate()[0][2], self.config.inject_heading_sigma
            spread = max(sigma * self.config.inject_sigma_scale, self.config.inject_min_sigma_xy)
            sources.append((xy, spread, heading, heading_sigma))
        m = self._last_measurement
        if self.config.recovery_from_measurement and m is not None:
            cov = m.covariance()
            spread = max(float(np.sqrt(0.5 * (cov[0, 0] + cov[1, 1]))), self.config.inject_min_sigma_xy)
            mode = self.world_pose(m.pose)
            sources.append((mode[:2], spread, mode[2], float(np.sqrt(cov[2, 2]))))
        split = np.array_split(np.arange(count), len(sources))
        return np.concatenate([self._draw(len(s), *src, rng) for s, src in zip(split, sources, strict=True)])

    # -- estimates ------------------------------------------------------------------------
    def _normalised_weights(self) -> np.ndarray:
        w = np.exp(self.log_weights - self.log_weights.max())
        return w / w.sum()

    def _mean(self, w: np.ndarray | None = None) -> np.ndarray:
        w = self._normalised_weights() if w is None else w
        p = self.particles
        theta = float(np.arctan2(w @ np.sin(p[:, 2]), w @ np.cos(p[:, 2])))
        return np.array([w @ p[:, 0], w @ p[:, 1], theta])

    def estimate(self) -> tuple[np.ndarray, np.ndarray]:
        """Weighted mean pose (3,) (circular mean heading) and its 3 x 3 covariance (world
        frame: east, north, theta; heading deviations wrapped about the mean)."""
        self._require_init("estimate")
        w = self._normalised_weights()
        mean = self._mean(w)
        d = self.particles - mean[None, :]
        d[:, 2] = _wrap(d[:, 2])
        cov = (d * w[:, None]).T @ d
        return mean, 0.5 * (cov + cov.T)

    def _require_init(self, what: str) -> None:
        if not self.initialised:
            raise ConfigError(f"ParticleFilter.{what}: call initialise() first")
        if self.particles.ndim != 2 or self.particles.shape[1] != 3:
            raise ShapeError(f"ParticleFilter: particles have shape {self.particles.shape}")


# -- stepping a whole drive -----------------------------------------------------------------
MeasurementSource = Sequence[Measurement | None] | Callable[[int, np.ndarray], Measurement | None]


@dataclass(frozen=True)
class FrameLog:
    """What the filter did in one frame: odometry "ok" / "missing" / "spike" / "initialised"
    / "not_initialised"; measurement "ok" / "none" / "nan" / "low_quality" / "not_initialised";
    gnss "fused" / "stored" / "outage" / "not_initialised"; the ESS after the updates; whether
    it resampled and how many particles it injected; w_fast / w_slow; the averaged measurement
    quality and whether the filter trusted its map (``ParticleFilter.map_trusted``)."""

    frame: int
    odometry: str
    measurement: str
    gnss: str
    ess: float
    resampled: bool
    injected: int
    recovery_ratio: float
    map_quality: float = np.nan
    map_trusted: bool = False


@dataclass(frozen=True)
class FilterRun:
    """A filtered drive: posterior ``estimates`` (F, 3) and ``covariances`` (F, 3, 3) (world
    frame; NaN before initialisation), ``predicted`` (F, 3) poses (the crop centres, mapped into the
    map's frame with ``map_alignment``), the per-frame ``log``, the config and seed it ran with,
    and the final map alignment estimate (None without ``map_alignment``)."""

    estimates: np.ndarray
    covariances: np.ndarray
    predicted: np.ndarray
    log: list[FrameLog]
    config: ParticleFilterConfig
    seed: int | None = None
    map_alignment: MapAlignment | None = None

    def skipped(self) -> dict[str, int]:
        """Counts of every non-nominal event, e.g. {"measurement_none": 3, "gnss_outage": 40}."""
        out: Counter[str] = Counter()
        for r in self.log:
            for key, value, ok in (
                ("odometry", r.odometry, ("ok", "initialised")),
                ("measurement", r.measurement, ("ok",)),
                ("gnss", r.gnss, ("fused", "stored")),
            ):
                if value not in ok:
                    out[f"{key}_{value}"] += 1
            out["particles_injected"] += r.injected
        return {k: v for k, v in sorted(out.items()) if v}


def run_filter(
    drive: Drive,
    measurements: MeasurementSource,
    config: ParticleFilterConfig | None = None,
    rng: np.random.Generator | None = None,
    init_heading_sigma: float = 0.3,
    seed: int | None = None,
) -> FilterRun:
    """Step a particle filter through ``drive``.

    ``measurements`` is either one Measurement (or None) per frame, or a callable
    ``(frame, predicted_pose) -> Measurement | None`` that measures around the filter's
    prediction (closed loop, as the real system crops the map). The filter starts at the
    first valid GNSS fix with the GNSS course over ground as heading prior
    (``init_heading_sigma`` rad; uniform if no course is known). ``rng`` defaults to
    ``np.random.default_rng(seed)``.
    """
    config = config or ParticleFilterConfig()
    rng = rng if rng is not None else np.random.default_rng(seed)
    n = len(drive)
    if not callable(measurements) and len(measurements) != n:
        raise ShapeError(f"{drive.name}: {len(measurements)} measurements for {n} frames")
    course = drive.gnss_course()
    dts = np.diff(drive.timestamps.astype(np.float64)) * 1e-6
    pf = ParticleFilter(config)
    est, cov, pred = np.full((n, 3), np.nan), np.full((n, 3, 3), np.nan), np.full((n, 3), np.nan)
    logs: list[FrameLog] = []
    for i in range(n):
        fix, sigma = drive.gnss[i], float(drive.gnss_sigma[i])
        if not pf.initialised:
            if not valid_fix(fix, sigma):
                logs.append(FrameLog(i, "not_initialised", "not_initialised", "outage", 0.0, False, 0, 1.0))
                continue
            pf.initialise(fix, sigma, course[i], init_heading_sigma, rng)
            odo_status = "initialised"
        else:
            odo_status = pf.predict(drive.odometry[i], rng, dts[i - 1])
        pred[i] = pf.predicted_pose()
        m = measurements(i, pf.map_pose(pred[i])) if callable(measurements) else measurements[i]
        pf.align_map(m, fix, sigma)
        m_status = pf.update(m)
        g_status = pf.update_gnss(fix, sigma, course[i], init_heading_sigma)
        est[i], cov[i] = pf.estimate()
        ess = pf.effective_sample_size
        resampled, injected = pf.resample_if_needed(rng)
        logs.append(
            FrameLog(
                i,
                odo_status,
                m_status,
                g_status,
                ess,
                resampled,
                injected,
                pf.recovery_ratio,
                pf.map_quality,
                pf.map_trusted,
            )  # fmt: skip
        )
    run = FilterRun(est, cov, pred, logs, config, seed, None if pf.alignment is None else pf.alignment.estimate)
    log.info("%s: filtered %d frames; skipped %s", drive.name, n, run.skipped())
    return run
