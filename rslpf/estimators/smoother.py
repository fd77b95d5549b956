"""PoseGraphSmoother: RSL-Net measurements, odometry and GNSS in a GTSAM Pose2 factor graph.

One Pose2 variable per frame. Odometry is a BetweenFactorPose2 whose noise comes from the
shared motion model (rslpf.estimators.motion_model, growing with distance and turn); a missing or
implausible odometry becomes a constant-velocity factor with inflated noise, so the graph
stays connected. Each measurement is a PriorFactorPose2 on ``measurement.pose`` behind a
robust kernel (Huber or Cauchy). Its covariance is in the world frame (east, north, theta);
GTSAM's Pose2 error is in the body frame of the prior (x forward, y left, then theta), so it is
rotated: Sigma_body = R(theta)^T Sigma_xy R(theta). With ``measurement_factor="max_mixture"``
a measurement is instead a max-mixture factor (``rslpf.estimators.mixture_factor``) over the surface's
peaks and its uniform floor, so that a wrong peak (the other carriageway) does not drag the
graph; the robust kernel then only applies to GNSS. GNSS fixes are position-only factors
(PoseTranslationPrior2D: a world-frame error, isotropic noise) or, with ``gnss_bias``, factors
through a Gauss-Markov bias variable per fix (``rslpf.estimators.gnss_bias``), so that the receiver's
slowly wandering error is not averaged into the trajectory as if each fix were independent
of the last. Measurements below a quality threshold are down-weighted (covariance inflated) or
skipped, and counted.

With ``map_alignment`` the graph has one more Pose2 variable, the map's georeferencing error A
(``rslpf.estimators.map_alignment``; prior about identity with the config's sigmas), and every
measurement factor sees the pose in the map's frame, o + A (x - o), while GNSS and odometry
stay in the world frame: GNSS anchors the world, RSL-Net the map, and A is what reconciles them.

Batch mode optimises the whole drive with Levenberg-Marquardt (gtsam.Marginals for
covariances); incremental mode updates iSAM2 at every ``add_frame`` (with ``fixed_lag_s``, a
fixed-lag smoother whose updates stay bounded on a long drive).
"""

from __future__ import annotations

import logging
from collections import Counter
from collections.abc import Sequence
from dataclasses import dataclass, field

import gtsam
import numpy as np

from ..data.drive import Drive
from ..errors import ConfigError, ShapeError
from ..geometry import compose, wrap_angle
from ..maps.alignment import MapAlignment
from ..sensor.measurement import Measurement
from .gnss import valid_fix
from .gnss_bias import GnssBias, biased_fix_factor, gauss_markov_factor
from .map_alignment import MapAlignmentConfig, OnlineMapAlignment
from .mixture_factor import (
    MixtureComponents,
    aligned_max_mixture_factor,
    max_mixture_error,
    max_mixture_factor,
    mixture_components,
)
from .motion_model import MotionNoise, MotionResolver, odometry_covariance

__all__ = [
    "SmootherConfig",
    "SmootherFrameLog",
    "SmootherRun",
    "PoseGraphSmoother",
    "body_covariance",
    "world_covariance",
    "smooth_drive",
]

log = logging.getLogger(__name__)

KERNELS = ("huber", "cauchy", "none")
MEASUREMENT_FACTORS = ("gaussian", "max_mixture")
_KERNEL_WIDTH = {"huber": 1.345, "cauchy": 2.3849, "none": 1.0}
_CHI2_3DOF_99 = 11.345


@dataclass(frozen=True)
class SmootherConfig:
    """Smoother settings. Metres, radians. The defaults are the tuned preset
    (``rslpf.estimators.presets``, "tuned"), what ``rslpf.run`` runs: likelihood_exponent,
    measurement_factor and the GNSS weight were chosen on validation drives (urban:2000:1500,
    urban:2001:1500, highway:2001:3000, highway:2002), never on the test drives.

    likelihood_exponent: measurement covariances are divided by it (< 1 accounts for errors
        correlated between consecutive frames, as the particle filter's tempering).
    measurement_factor: "gaussian" (the mode and its covariance behind the robust kernel) or
        "max_mixture" (up to ``max_modes`` peaks ``mode_separation_m`` apart and the floor).
    kernel, kernel_width: robust kernel on Gaussian measurement factors and its width in
        sigmas (None: the usual 95%-efficiency constants, Huber 1.345, Cauchy 2.3849).
    min_sigma_xy, min_sigma_theta: floors added to every measurement's covariance.
    quality_threshold, low_quality ("inflate" | "skip"), low_quality_inflation.
    use_gnss, gnss_sigma_scale: GNSS position factors (reported sigma times the scale; with the
        bias model the scale applies to the white part: 5; without it sqrt(2), the filter's
        GNSS exponent 0.5 as a sigma).
    gnss_bias: model the fixes' error as a Gauss-Markov bias plus white noise
        (``rslpf.estimators.gnss_bias``; the white part's sigma times gnss_sigma_scale); None: every fix
        is an independent position prior.
    anchor_sigma_xy, anchor_sigma_theta: a weak prior on the first pose, so the graph is
        well-posed even if every measurement is skipped.
    map_alignment: estimate the map's georeferencing error as a graph variable, with the prior
        sigmas of this config (its online-only fields are unused here); max-mixture factors only.
    fixed_lag_s: incremental mode only: keep the frames of the last ``fixed_lag_s`` seconds in
        the smoother and marginalise older ones (gtsam.IncrementalFixedLagSmoother), so that an
        update's cost stays bounded on a long drive; a frame that leaves keeps its last estimate.
        None: the whole drive stays (iSAM2), whose updates grow with it.
    """

    motion: MotionNoise = field(default_factory=MotionNoise)
    likelihood_exponent: float = 0.25
    measurement_factor: str = "max_mixture"
    max_modes: int = 4
    mode_separation_m: float = 8.0
    kernel: str = "huber"
    kernel_width: float | None = None
    min_sigma_xy: float = 0.3
    min_sigma_theta: float = float(np.radians(0.3))
    quality_threshold: float = 0.0
    low_quality: str = "inflate"
    low_quality_inflation: float = 25.0
    use_gnss: bool = True
    gnss_sigma_scale: float = 5.0
    gnss_bias: GnssBias | None = field(default_factory=GnssBias)
    anchor_sigma_xy: float = 100.0
    anchor_sigma_theta: float = float(np.pi)
    lm_max_iterations: int = 100
    isam_relinearize_threshold: float = 0.01
    isam_extra_updates: int = 1
    map_alignment: MapAlignmentConfig | None = field(default_factory=lambda: MapAlignmentConfig(gnss_bias=GnssBias()))
    fixed_lag_s: float | None = None

    def __post_init__(self) -> None:
        if self.kernel not in KERNELS:
            raise ConfigError(f"SmootherConfig: kernel must be one of {KERNELS}, got {self.kernel!r}")
        if self.measurement_factor not in MEASUREMENT_FACTORS:
            raise ConfigError(
                f"SmootherConfig: measurement_factor must be one of {MEASUREMENT_FACTORS}, "
                f"got {self.measurement_factor!r}"
            )
        if self.low_quality not in ("inflate", "skip"):
            raise ConfigError(f"SmootherConfig: low_quality must be 'inflate' or 'skip', got {self.low_quality!r}")
        if self.map_alignment is not None and self.measurement_factor != "max_mixture":
            raise ConfigError("SmootherConfig: map_alignment needs measurement_factor='max_mixture'")
        if not 0 < self.likelihood_exponent <= 1:
            raise ConfigError("SmootherConfig: likelihood_exponent must lie in (0, 1]")
        if self.fixed_lag_s is not None and not self.fixed_lag_s > 0:
            raise ConfigError(f"SmootherConfig: fixed_lag_s must be positive or None, got {self.fixed_lag_s}")
        if (
            (self.kernel_width is not None and self.kernel_width <= 0)
            or self.gnss_sigma_scale <= 0
            or self.low_quality_inflation < 1
        ):
            raise ConfigError("SmootherConfig: kernel_width, gnss_sigma_scale > 0, inflation >= 1")


def _rotation3(theta: float) -> np.ndarray:
    c, s = np.cos(theta), np.sin(theta)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def body_covariance(cov_world: np.ndarray, theta: float) -> np.ndarray:
    """World-frame (east, north, theta) covariance -> Pose2 tangent (forward, left, theta) at
    heading ``theta``: R^T Sigma R with R = blockdiag(R(theta), 1)."""
    r = _rotation3(theta)
    out = r.T @ np.asarray(cov_world, np.float64) @ r
    return 0.5 * (out + out.T)


def world_covariance(cov_body: np.ndarray, theta: float) -> np.ndarray:
    """Inverse of :func:`body_covariance`: R Sigma R^T."""
    r = _rotation3(theta)
    out = r @ np.asarray(cov_body, np.float64) @ r.T
    return 0.5 * (out + out.T)


def _pose2(p: np.ndarray) -> gtsam.Pose2:
    return gtsam.Pose2(float(p[0]), float(p[1]), float(p[2]))


def _array(p: gtsam.Pose2) -> np.ndarray:
    return np.array([p.x(), p.y(), p.theta()])


@dataclass(frozen=True)
class SmootherFrameLog:
    """One frame: odometry "ok" / "missing" / "spike" / "first"; measurement "ok" / "none" /
    "nan" / "low_quality_inflated" / "low_quality_skipped"; gnss "ok" / "outage" / "unused"."""

    frame: int
    odometry: str
    measurement: str
    gnss: str


class PoseGraphSmoother:
    """Pose2 factor graph over a drive; batch (LM) or incremental (iSAM2). Call
    :meth:`add_frame` for every frame in order, then :meth:`estimate`."""

    def __init__(
        self,
        config: SmootherConfig | None = None,
        incremental: bool = False,
        initial_alignment: MapAlignment | None = None,
    ) -> None:
        """``initial_alignment`` seeds the map alignment variable (e.g. the particle filter's
        online estimate; identity by default): max-mixture factors are not convex, and from
        identity the far frames of a long drive may be taken for the floor."""
        self.config = config or SmootherConfig()
        self.initial_alignment = initial_alignment
        self.incremental = incremental
        self.graph = gtsam.NonlinearFactorGraph()
        self.initial = gtsam.Values()
        self.log: list[SmootherFrameLog] = []
        self.counts: Counter[str] = Counter()
        self.measurement_frames: list[int] = []
        self._measurements: dict[int, tuple[np.ndarray, np.ndarray]] = {}  # pose, world cov used
        self._mixtures: dict[int, MixtureComponents] = {}
        self._resolver = MotionResolver(self.config.motion)
        self._last_guess: np.ndarray | None = None
        self._solution: gtsam.Values | None = None  # of the frames added so far
        self.alignment_key = gtsam.symbol("a", 0) if self.config.map_alignment else None
        self.pivot = np.zeros(2)
        self.bias_keys: dict[int, int] = {}  # frame -> its GNSS bias variable
        self._time_s = 0.0  # since the first frame (s)
        self._last_bias: tuple[int, float] | None = None  # key and time of the latest fix's bias
        self._lagged = incremental and self.config.fixed_lag_s is not None
        self._settled = gtsam.Values()  # fixed lag: the last estimate of each variable that left
        self._settled_covariances: dict[int, np.ndarray] = {}  # and of each pose (body frame)
        if incremental:
            params = gtsam.ISAM2Params()
            params.setRelinearizeThreshold(_relinearize_thresholds(self.config.isam_relinearize_threshold))
            params.relinearizeSkip = 1
            self.isam = (
                gtsam.IncrementalFixedLagSmoother(self.config.fixed_lag_s, params)
                if self._lagged
                else gtsam.ISAM2(params)
            )
            self._new_graph = gtsam.NonlinearFactorGraph()
            self._new_values = gtsam.Values()

    def __len__(self) -> int:
        return len(self.log)

    # -- building the graph ---------------------------------------------------------------
    @property
    def _kernel_width(self) -> float:
        width = self.config.kernel_width
        return _KERNEL_WIDTH[self.config.kernel] if width is None else width

    def _add(self, factor: gtsam.NonlinearFactor) -> None:
        self.graph.add(factor)
        if self.incremental:
            self._new_graph.add(factor)

    def _robust(self, cov: np.ndarray) -> gtsam.noiseModel.Base:
        gauss = gtsam.noiseModel.Gaussian.Covariance(cov)
        k = self._kernel_width
        if self.config.kernel == "huber":
            return gtsam.noiseModel.Robust.Create(gtsam.noiseModel.mEstimator.Huber.Create(k), gauss)
        if self.config.kernel == "cauchy":
            return gtsam.noiseModel.Robust.Create(gtsam.noiseModel.mEstimator.Cauchy.Create(k), gauss)
        return gauss

    def add_frame(
        self,
        odometry: np.ndarray | None,
        measurement: Measurement | None,
        gnss_xy: np.ndarray | None = None,
        gnss_sigma: float | None = None,
        dt_s: float | None = None,
        initial_pose: np.ndarray | None = None,
    ) -> SmootherFrameLog:
        """Add frame i = len(self): its odometry (3,) from frame i-1 (ignored for the first
        frame), its measurement (or None), its GNSS fix (or NaN/None) and optionally an
        initial guess (3,) (default: the previous estimate moved by the odometry)."""
        i, cfg = len(self), self.config
        guess = None if initial_pose is None else np.asarray(initial_pose, np.float64)
        if guess is not None and (guess.shape != (3,) or not np.all(np.isfinite(guess))):
            guess = None
        m_ok = measurement is not None and bool(
            np.all(np.isfinite(measurement.pose)) and np.all(np.isfinite(measurement.covariance()))
        )
        if i == 0:
            odo_status = "first"
            if guess is None and m_ok:
                guess = measurement.pose
            if guess is None and valid_fix(gnss_xy, gnss_sigma):
                guess = np.array([gnss_xy[0], gnss_xy[1], 0.0])
            if guess is None:
                raise ConfigError(
                    "PoseGraphSmoother: the first frame needs an initial pose, a measurement or a GNSS fix"
                )
            anchor = np.diag([cfg.anchor_sigma_xy**2, cfg.anchor_sigma_xy**2, cfg.anchor_sigma_theta**2])
            self._add(gtsam.PriorFactorPose2(i, _pose2(guess), gtsam.noiseModel.Gaussian.Covariance(anchor)))
            if self.alignment_key is not None:
                self._add_alignment_variable(guess[:2])
        else:
            motion = self._resolver.resolve(np.full(3, np.nan) if odometry is None else odometry, dt_s)
            odo_status = motion.status
            if motion.status != "ok":
                self.counts[f"odometry_{motion.status}"] += 1
            cov = odometry_covariance(motion, cfg.motion, tangent=True)
            noise = gtsam.noiseModel.Gaussian.Covariance(cov)
            self._add(gtsam.BetweenFactorPose2(i - 1, i, _pose2(motion.delta), noise))
            if guess is None:
                assert self._last_guess is not None
                guess = compose(self._last_guess, motion.delta)
        if i > 0 and dt_s is not None and np.isfinite(dt_s) and dt_s > 0:
            self._time_s += float(dt_s)
        elif i > 0:
            self._last_bias = None  # a gap of unknown length forgets the bias (GnssBias.link): a new chain
        m_status = self._add_measurement(i, measurement, m_ok)
        g_status = "unused"
        if cfg.use_gnss:
            g_status = "ok" if valid_fix(gnss_xy, gnss_sigma) else "outage"
            if g_status == "ok":
                self._add_gnss(i, np.asarray(gnss_xy, np.float64), float(gnss_sigma))
            else:
                self.counts["gnss_outage"] += 1
        guess = np.array([guess[0], guess[1], float(wrap_angle(guess[2]))])
        self.initial.insert(i, _pose2(guess))
        self._last_guess = guess
        self._solution = None
        if self.incremental:
            self._new_values.insert(i, _pose2(guess))
            self._update_incremental()
            self._last_guess = _array(self.isam.calculateEstimatePose2(i))
        record = SmootherFrameLog(i, odo_status, m_status, g_status)
        self.log.append(record)
        return record

    def online_estimate(self) -> np.ndarray:
        """Incremental mode: the newest frame's pose (3,), world frame, right after its update
        (what an online user gets; later frames still move it)."""
        if not self.incremental or self._last_guess is None:
            raise ConfigError("PoseGraphSmoother.online_estimate: incremental mode, after the first add_frame")
        return self._last_guess.copy()

    def _update_incremental(self) -> None:
        """Hand the new factors and values to iSAM2, or to the fixed-lag smoother with this
        frame's time on every new variable and on the alignment (which never leaves)."""
        stamps: tuple[dict[int, float], ...] = ()
        if self._lagged:
            now = self._time_s
            self._settle(now - float(self.config.fixed_lag_s))
            keys = [*self._new_values.keys(), *([] if self.alignment_key is None else [self.alignment_key])]
            stamps = ({int(k): now for k in keys},)
        self.isam.update(self._new_graph, self._new_values, *stamps)
        for _ in range(self.config.isam_extra_updates):
            self.isam.update()
        self._new_graph = gtsam.NonlinearFactorGraph()
        self._new_values = gtsam.Values()

    def _settle(self, before_s: float) -> None:
        """Keep the estimate (and a pose's covariance) of every variable that the next update
        marginalises: those stamped before ``before_s``."""
        for k in [k for k, t in self.isam.timestamps().items() if t < before_s]:
            if gtsam.Symbol(k).chr() == ord("b"):
                self._settled.insert(k, self.isam.calculateEstimatePoint2(k))
            else:
                self._settled.insert(k, self.isam.calculateEstimatePose2(k))
                self._settled_covariances[k] = self.isam.marginalCovariance(k)

    def _add_alignment_variable(self, pivot: np.ndarray) -> None:
        a = self.config.map_alignment
        assert a is not None and self.alignment_key is not None
        self.pivot = np.asarray(pivot, np.float64).copy()
        sigmas = np.array([a.shift_sigma_m, a.shift_sigma_m, a.rotation_sigma_rad])
        self._add(gtsam.PriorFactorPose2(self.alignment_key, gtsam.Pose2(), gtsam.noiseModel.Diagonal.Sigmas(sigmas)))
        start = gtsam.Pose2()
        if self.initial_alignment is not None:
            seed = self.initial_alignment.at_pivot(self.pivot)
            start = gtsam.Pose2(float(seed.shift[0]), float(seed.shift[1]), seed.rotation)
        self.initial.insert(self.alignment_key, start)
        if self.incremental:
            self._new_values.insert(self.alignment_key, start)

    def _add_gnss(self, i: int, fix: np.ndarray, sigma: float) -> None:
        """Frame i's fix: a position prior, or with ``gnss_bias`` a factor through the
        fix's bias variable, linked to the previous fix's bias by the Gauss-Markov model (a new
        bias with the stationary prior when the time since then is unknown)."""
        cfg, bias = self.config, self.config.gnss_bias
        if bias is None:
            noise = gtsam.noiseModel.Isotropic.Sigma(2, sigma * cfg.gnss_sigma_scale)
            self._add(gtsam.PoseTranslationPrior2D(i, fix, self._robust_gnss(noise)))
            return
        key = gtsam.symbol("b", i)
        if self._last_bias is not None and self._settled.exists(self._last_bias[0]):
            self._last_bias = None  # marginalised by the fixed lag: a new chain, as after a gap of unknown length
        if self._last_bias is not None:
            phi, q = bias.link(self._time_s - self._last_bias[1])
            self._add(gauss_markov_factor(self._last_bias[0], key, phi, q))
        else:
            self._add(gtsam.PriorFactorPoint2(key, np.zeros(2), gtsam.noiseModel.Isotropic.Sigma(2, bias.sigma_m)))
        white = bias.white_sigma(sigma) * cfg.gnss_sigma_scale
        self._add(biased_fix_factor(i, key, fix, self._robust_gnss(gtsam.noiseModel.Isotropic.Sigma(2, white))))
        self.initial.insert(key, np.zeros(2))  # the factors are linear in the bias
        if self.incremental:
            self._new_values.insert(key, np.zeros(2))
        self._last_bias = (key, self._time_s)
        self.bias_keys[i] = key

    def gnss_biases(self) -> dict[int, np.ndarray]:
        """The estimated GNSS bias (east, north, m) at each frame with a fix (empty without
        ``gnss_bias``)."""
        if not self.bias_keys:
            return {}
        values = self._solve()
        return {i: np.asarray(values.atPoint2(k)) for i, k in self.bias_keys.items()}

    def _robust_gnss(self, noise: gtsam.noiseModel.Base) -> gtsam.noiseModel.Base:
        if self.config.kernel == "none":
            return noise
        return gtsam.noiseModel.Robust.Create(gtsam.noiseModel.mEstimator.Huber.Create(_KERNEL_WIDTH["huber"]), noise)

    def _add_measurement(self, i: int, measurement: Measurement | None, finite: bool) -> str:
        cfg = self.config
        if measurement is None:
            self.counts["measurement_none"] += 1
            return "none"
        if not finite:
            self.counts["measurement_nan"] += 1
            return "nan"
        status, inflation = "ok", 1.0
        if cfg.quality_threshold > 0 and measurement.quality() < cfg.quality_threshold:
            if cfg.low_quality == "skip":
                self.counts["measurement_low_quality_skipped"] += 1
                return "low_quality_skipped"
            inflation = cfg.low_quality_inflation
            status = "low_quality_inflated"
            self.counts["measurement_low_quality_inflated"] += 1
        self.measurement_frames.append(i)
        if cfg.measurement_factor == "max_mixture":
            comps = mixture_components(
                measurement,
                cfg.likelihood_exponent,
                cfg.min_sigma_xy,
                cfg.min_sigma_theta,
                inflation,
                cfg.max_modes,
                cfg.mode_separation_m,
            )
            if self.alignment_key is None:
                self._add(max_mixture_factor(i, comps))
            else:
                self._add(aligned_max_mixture_factor(i, self.alignment_key, self.pivot, comps))
            self._mixtures[i] = comps
            return status
        cov = measurement.covariance() / cfg.likelihood_exponent
        cov = (cov + np.diag([cfg.min_sigma_xy**2, cfg.min_sigma_xy**2, cfg.min_sigma_theta**2])) * inflation
        pose = measurement.pose
        self._add(gtsam.PriorFactorPose2(i, _pose2(pose), self._robust(body_covariance(cov, pose[2]))))
        self._measurements[i] = (pose, cov)
        return status

    # -- solving --------------------------------------------------------------------------
    def _solve(self) -> gtsam.Values:
        if self._solution is not None:
            return self._solution
        if self.incremental:
            self._solution = gtsam.Values(self._settled)
            self._solution.insert(self.isam.calculateEstimate())
        else:
            params = gtsam.LevenbergMarquardtParams()
            params.setMaxIterations(self.config.lm_max_iterations)
            optimizer = gtsam.LevenbergMarquardtOptimizer(self.graph, self.initial, params)
            self._solution = optimizer.optimize()
            log.debug("LM: %d iterations, error %.3f", optimizer.iterations(), optimizer.error())
        return self._solution

    def estimate(self, covariances: bool = True) -> tuple[np.ndarray, np.ndarray | None]:
        """Poses (F, 3) and, if asked, marginal covariances (F, 3, 3) rotated into the world
        frame (east, north, theta) like the particle filter's."""
        if len(self) == 0:
            raise ConfigError("PoseGraphSmoother.estimate: no frames added")
        values = self._solve()
        poses = np.array([_array(values.atPose2(i)) for i in range(len(self))])
        if not covariances:
            return poses, None
        if self.incremental:
            body = [
                self._settled_covariances[i] if i in self._settled_covariances else self.isam.marginalCovariance(i)
                for i in range(len(self))
            ]
        else:
            marginals = gtsam.Marginals(self.graph, values)
            body = [marginals.marginalCovariance(i) for i in range(len(self))]
        return poses, np.array([world_covariance(c, p[2]) for c, p in zip(body, poses, strict=True)])

    def map_alignment(self) -> MapAlignment | None:
        """The estimated map alignment (None without ``map_alignment``)."""
        if self.alignment_key is None or len(self) == 0:
            return None
        a = self._solve().atPose2(self.alignment_key)
        # o + A (x - o): A's translation is the shift of the pivot, its angle the rotation
        return MapAlignment(self.pivot.copy(), np.array([a.x(), a.y()]), float(a.theta()))

    def _seen(self, poses: np.ndarray) -> np.ndarray:
        """World poses as the measurements see them (in the map's frame, with map_alignment)."""
        a = self.map_alignment()
        return poses if a is None else a.to_map(poses)

    def measurement_outliers(self, poses: np.ndarray) -> list[int]:
        """Frames whose measurement lies beyond the 99% region (3-dof Mahalanobis distance, with
        the covariance the graph used) of the estimate ``poses``: the ones the kernel rejected;
        for max-mixture factors, those whose position is explained by the floor."""
        seen = self._seen(poses)
        out = [
            i for i, comps in self._mixtures.items() if max_mixture_error(seen[i], comps)[2][0] == comps.means.shape[0]
        ]
        for i, (pose, cov) in self._measurements.items():
            d = pose - poses[i]
            d[2] = wrap_angle(d[2])
            if float(d @ np.linalg.solve(cov, d)) > _CHI2_3DOF_99:
                out.append(i)
        return sorted(out)

    def secondary_peak_frames(self, poses: np.ndarray) -> list[int]:
        """Max-mixture frames whose estimate ``poses`` sits on a peak other than the global mode."""
        seen = self._seen(poses)
        return sorted(
            i
            for i, comps in self._mixtures.items()
            if 0 < max_mixture_error(seen[i], comps)[2][0] < comps.means.shape[0]
        )


@dataclass(frozen=True)
class SmootherRun:
    """A smoothed drive: ``estimates`` (F, 3), ``covariances`` (F, 3, 3) world frame, the
    per-frame ``log``, event ``counts`` and the frames whose measurement was an outlier."""

    estimates: np.ndarray
    covariances: np.ndarray | None
    log: list[SmootherFrameLog]
    counts: dict[str, int]
    outlier_frames: list[int]
    config: SmootherConfig
    secondary_peak_frames: list[int] = field(default_factory=list)
    map_alignment: MapAlignment | None = None


def _relinearize_thresholds(threshold: float) -> gtsam.ISAM2ThresholdMap:
    """iSAM2's relinearisation thresholds per variable type: ``threshold`` for the poses
    (integer keys) and the map alignment ("a"); never for the GNSS biases ("b"), in which every
    factor is linear, so that relinearising them would only cost time."""
    thresholds = gtsam.ISAM2ThresholdMap()
    thresholds.insert(("\x00", np.full(3, threshold)))
    thresholds.insert(("a", np.full(3, threshold)))
    thresholds.insert(("b", np.full(2, np.inf)))
    return thresholds


def smooth_drive(
    drive: Drive,
    measurements: Sequence[Measurement | None],
    config: SmootherConfig | None = None,
    incremental: bool = False,
    initial_poses: np.ndarray | None = None,
    covariances: bool = True,
    initial_alignment: MapAlignment | None = None,
) -> SmootherRun:
    """Smooth a whole drive: one Measurement (or None) per frame; ``initial_poses`` (F, 3)
    (e.g. the particle filter's estimates) seed the optimisation, else dead reckoning from
    the first frame's measurement or GNSS fix. With ``map_alignment`` the alignment variable
    starts at ``initial_alignment``, else at an online estimate over the drive's measurement
    modes and GNSS fixes (``rslpf.estimators.map_alignment.OnlineMapAlignment``)."""
    n = len(drive)
    if len(measurements) != n:
        raise ShapeError(f"{drive.name}: {len(measurements)} measurements for {n} frames")
    if initial_poses is not None and np.shape(initial_poses) != (n, 3):
        raise ShapeError(f"{drive.name}: initial_poses has shape {np.shape(initial_poses)}, expected ({n}, 3)")
    config = config or SmootherConfig()
    if config.map_alignment is not None and initial_alignment is None:
        online = OnlineMapAlignment(config.map_alignment)
        times = (drive.timestamps - drive.timestamps[0]).astype(np.float64) * 1e-6
        for m, fix, sigma, t in zip(measurements, drive.gnss, drive.gnss_sigma, times, strict=True):
            online.add_measurement(m, fix, float(sigma), float(t))
        initial_alignment = online.estimate
    smoother = PoseGraphSmoother(config, incremental, initial_alignment)
    dts = np.diff(drive.timestamps.astype(np.float64)) * 1e-6
    course = drive.gnss_course()
    for i in range(n):
        guess = None if initial_poses is None else initial_poses[i]
        if i == 0 and guess is None and measurements[0] is None and valid_fix(drive.gnss[0], drive.gnss_sigma[0]):
            guess = np.array([*drive.gnss[0], course[0] if np.isfinite(course[0]) else 0.0])
        smoother.add_frame(
            drive.odometry[i],
            measurements[i],
            drive.gnss[i],
            float(drive.gnss_sigma[i]),
            dts[i - 1] if i else None,
            guess,
        )
    poses, covs = smoother.estimate(covariances)
    run = SmootherRun(
        poses,
        covs,
        smoother.log,
        dict(smoother.counts),
        smoother.measurement_outliers(poses),
        smoother.config,
        smoother.secondary_peak_frames(poses),
        smoother.map_alignment(),
    )
    log.info("%s: smoothed %d frames; %s; %d measurement outliers", drive.name, n, run.counts, len(run.outlier_frames))
    return run
