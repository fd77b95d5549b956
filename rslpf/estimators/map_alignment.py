"""Map alignment: the overhead image's georeferencing error as one SE(2) transform.

Satellite and aerial imagery is misregistered against the world frame that GNSS reports in
(shifts of metres, small rotations). RSL-Net locates the vehicle in the map's nominal
coordinates, so its measurements carry that error; GNSS does not. With A the map alignment,

    p_map = o + R(phi) (p_world - o) + t,        heading_map = heading_world + phi,

o a fixed pivot near the drive (keeps phi and t decoupled; a rotation about a far origin would
look like a huge shift). The simulator's maps have such an error (``rslpf.sim.satellite``: a
rotation of 0.05-0.4 deg about the world's centre, moving no point by more than 8 m, and a
shift of 0.5-2 m).

:class:`OnlineMapAlignment` estimates A causally from pairs (RSL-Net position mode in the map,
GNSS fix in the world): Gaussian prior, linearised in phi (|phi| << 1), a Kalman filter,
innovation gating against wrong peaks, and a tempering exponent because consecutive frames'
errors (GNSS bias, map content) are correlated; optionally the GNSS bias itself is a state
(``MapAlignmentConfig.gnss_bias``). The particle filter uses it; the smoother estimates A as
one more Pose2 variable of its graph instead.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..errors import ConfigError, ShapeError
from ..maps.alignment import MapAlignment
from ..sensor.measurement import Measurement
from .gnss import valid_fix
from .gnss_bias import GnssBias

__all__ = ["MapAlignmentConfig", "OnlineMapAlignment"]


@dataclass(frozen=True)
class MapAlignmentConfig:
    """Prior and evidence weighting of the map alignment (m, rad).

    shift_sigma_m, rotation_sigma_rad: the prior about no error, at the pivot (imagery
        georeferencing: metres and a fraction of a degree; a rotation about a far centre adds
        a shift at the drive, hence the loose 10 m, chosen on the validation drives).
    exponent: each frame's pair counts this much (< 1: errors correlated between frames).
    gate_chi2: pairs whose innovation exceeds this (2-dof chi-square; 9.21 = 99%) are ignored
        (a measurement on a wrong peak, a GNSS outlier).
    min_sigma_m: floor on each pair's per-axis noise.
    gnss_bias: the fixes' error as a Gauss-Markov bias (``rslpf.estimators.gnss_bias``), estimated along
        with the alignment; None: each fix's error is independent of the others'.
    """

    shift_sigma_m: float = 10.0
    rotation_sigma_rad: float = float(np.radians(0.5))
    exponent: float = 0.25
    gate_chi2: float = 9.21
    min_sigma_m: float = 0.5
    gnss_bias: GnssBias | None = None

    def __post_init__(self) -> None:
        if min(self.shift_sigma_m, self.rotation_sigma_rad, self.gate_chi2, self.min_sigma_m) <= 0:
            raise ConfigError("MapAlignmentConfig: sigmas, gate and noise floor must be positive")
        if not 0 < self.exponent <= 1:
            raise ConfigError("MapAlignmentConfig: exponent must lie in (0, 1]")


class OnlineMapAlignment:
    """Causal estimate of the map alignment from (map position, world position) pairs.

    With theta = (t_x, t_y, phi) and v = g - o (the GNSS fix relative to the pivot), a pair
    gives r = z - g = t + phi (-v_y, v_x) + noise, linear in theta: a Kalman filter (noise
    divided by ``exponent``) unless the innovation fails the gate. With ``gnss_bias`` the state
    also holds the fixes' bias b (r = ... - b + noise), which follows its Gauss-Markov model
    between pairs: a bias that wanders with time is then not taken for the map's error, and
    the alignment's covariance stays honest (correlated fixes are not independent evidence)."""

    def __init__(self, config: MapAlignmentConfig | None = None) -> None:
        self.config = config or MapAlignmentConfig()
        c = self.config
        prior = [c.shift_sigma_m**2, c.shift_sigma_m**2, c.rotation_sigma_rad**2]
        if c.gnss_bias is not None:
            prior += [c.gnss_bias.sigma_m**2] * 2
        self._mean = np.zeros(len(prior))
        self._cov = np.diag(prior)
        self._time_s: float | None = None  # of the latest pair, for the bias's model
        self._bias_before: tuple[float, np.ndarray, np.ndarray] | None = None  # at that time, before the pair
        self.pivot: np.ndarray | None = None
        self.used = 0
        self.gated = 0

    @property
    def theta(self) -> np.ndarray:
        """(t_x, t_y, phi): metres, metres, radians."""
        return self._mean[:3].copy()

    @property
    def covariance(self) -> np.ndarray:
        """3 x 3 covariance of (t_x, t_y, phi)."""
        return self._cov[:3, :3].copy()

    @property
    def estimate(self) -> MapAlignment:
        t = self._mean
        return MapAlignment(np.zeros(2) if self.pivot is None else self.pivot, t[:2].copy(), float(t[2]))

    def _bias_moved(self, time_s: float | None) -> tuple[np.ndarray, np.ndarray]:
        """Mean and covariance of the whole state with the bias moved to ``time_s`` by its
        Gauss-Markov model (forgotten, as ``GnssBias.link`` does, when the time since the last
        pair is unknown)."""
        bias = self.config.gnss_bias
        if bias is None:
            return self._mean.copy(), self._cov.copy()
        known = self._time_s is not None and time_s is not None and np.isfinite(time_s) and time_s >= self._time_s
        phi, q = bias.link(time_s - self._time_s if known else None)
        f = np.array([1.0, 1.0, 1.0, phi, phi])
        cov = f[:, None] * self._cov * f[None, :]
        cov[3:, 3:] += q * q * np.eye(2)
        return f * self._mean, cov

    def gnss_bias(self, time_s: float | None) -> tuple[np.ndarray, np.ndarray] | None:
        """The fixes' bias (2,) m and its covariance (2, 2) at ``time_s`` s from the pairs
        before that instant (a pair added at ``time_s`` itself is left out, so that a fix
        corrected by it is not counted twice); None without ``gnss_bias``."""
        if self.config.gnss_bias is None:
            return None
        if self._bias_before is not None and time_s is not None and self._bias_before[0] == time_s:
            return self._bias_before[1].copy(), self._bias_before[2].copy()
        mean, cov = self._bias_moved(time_s)
        return mean[3:], cov[3:, 3:]

    def add_measurement(
        self,
        measurement: Measurement | None,
        gnss_xy: np.ndarray | None,
        gnss_sigma: float | None,
        time_s: float | None = None,
    ) -> bool:
        """One frame's measurement mode (map frame) and GNSS fix (world) at ``time_s`` s (for
        the bias's model; None: unknown); False when either is missing or invalid, or the
        pair is gated."""
        if measurement is None or not valid_fix(gnss_xy, gnss_sigma) or not np.all(np.isfinite(measurement.pose)):
            return False
        return self.add(
            measurement.pose[:2],
            measurement.covariance()[:2, :2],
            np.asarray(gnss_xy, np.float64),
            float(gnss_sigma),
            time_s,
        )

    def add(
        self,
        map_xy: np.ndarray,
        map_cov: np.ndarray,
        world_xy: np.ndarray,
        world_sigma: float,
        time_s: float | None = None,
    ) -> bool:
        """One pair: a position in the map (2,) with covariance (2, 2) and the same instant's
        world position (2,) with per-axis sigma, at ``time_s`` s. Returns whether it was used
        (not gated)."""
        z, g = np.asarray(map_xy, np.float64), np.asarray(world_xy, np.float64)
        cov = np.asarray(map_cov, np.float64)
        if z.shape != (2,) or g.shape != (2,) or cov.shape != (2, 2):
            raise ShapeError(f"OnlineMapAlignment.add: need (2,), (2, 2), (2,); got {z.shape}, {cov.shape}, {g.shape}")
        if not (
            np.all(np.isfinite(z)) and np.all(np.isfinite(g)) and np.all(np.isfinite(cov)) and np.isfinite(world_sigma)
        ):
            return False
        c = self.config
        if self.pivot is None:
            self.pivot = g.copy()
        mean, p = self._bias_moved(time_s)
        self._mean, self._cov = mean, p
        if c.gnss_bias is not None:
            self._time_s = time_s if time_s is not None and np.isfinite(time_s) else None
            self._bias_before = None if self._time_s is None else (self._time_s, mean[3:].copy(), p[3:, 3:].copy())
        v = g - self.pivot
        h = np.zeros((2, mean.size))
        h[:, :3] = [[1.0, 0.0, -v[1]], [0.0, 1.0, v[0]]]
        white = world_sigma if c.gnss_bias is None else c.gnss_bias.white_sigma(world_sigma)
        if c.gnss_bias is not None:
            h[:, 3:] = -np.eye(2)
        noise = cov + (white**2 + c.min_sigma_m**2) * np.eye(2)
        innovation = (z - g) - h @ mean
        spread = h @ p @ h.T
        if float(innovation @ np.linalg.solve(noise + spread, innovation)) > c.gate_chi2:
            self.gated += 1
            return False
        gain = np.linalg.solve(spread + noise / c.exponent, h @ p).T
        self._mean = mean + gain @ innovation
        keep = np.eye(mean.size) - gain @ h
        self._cov = keep @ p @ keep.T + gain @ (noise / c.exponent) @ gain.T  # Joseph form
        self.used += 1
        return True
