"""The odometry motion model shared by the estimators (particle filter, smoother, EKF).

Odometry is the relative pose (dx, dy, dtheta) from frame i-1 to frame i in frame i-1's
vehicle frame (x forward, y left). Its noise follows the odometry model of Thrun, Burgard and
Fox (Probabilistic Robotics, 5.4; ROS AMCL's "diff" model): the motion is split into a
rotation rot1 towards the displacement, a translation trans and a final rotation rot2, each
perturbed with a variance that grows with the turn and the distance:

    var(rot1)  = alpha1 rot1^2 + alpha2 trans^2
    var(trans) = alpha3 trans^2 + alpha4 (rot1^2 + rot2^2)
    var(rot2)  = alpha1 rot2^2 + alpha2 trans^2

plus a small per-frame floor. A missing odometry (NaN, a time gap) or an implausible one (a
spike beyond ``max_translation_m`` / ``max_rotation_rad`` per nominal frame) is replaced by a
constant-velocity extrapolation (or a configured default motion) with inflated noise, so
that estimators keep going; :class:`MotionResolver` makes that decision in one place.
"""

from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np

from ..errors import ConfigError, ShapeError
from ..geometry import rotation_matrix, wrap_angle

__all__ = ["MotionNoise", "Motion", "MotionResolver", "decompose", "sample_odometry", "odometry_covariance"]

_MIN_TRANS = 1e-3  # m: below this, rot1 is undefined and the whole turn goes to rot2
_TWO_PI = 2.0 * np.pi


@dataclass(frozen=True)
class MotionNoise:
    """Odometry noise and fault handling.

    alpha1 (rad^2/rad^2): turn noise from turning; alpha2 (rad^2/m^2): turn noise from
    driving; alpha3 (m^2/m^2): distance noise from driving; alpha4 (m^2/rad^2): distance noise
    from turning. ``min_sigma_xy`` (m) and ``min_sigma_theta`` (rad) are per-frame floors.
    A frame whose odometry is NaN or exceeds the plausibility limits (per ``nominal_dt_s``)
    moves by ``missing_motion`` ("constant_velocity": the last valid rate times the frame's
    dt; "default": ``default_motion`` per nominal frame) with extra noise
    ``missing_sigma_xy`` / ``missing_sigma_theta`` per nominal frame of the gap.
    """

    alpha1: float = 0.01
    alpha2: float = 1e-5
    alpha3: float = 0.001
    alpha4: float = 1e-4
    min_sigma_xy: float = 0.05
    min_sigma_theta: float = 0.003
    max_translation_m: float = 12.0
    max_rotation_rad: float = 0.8
    nominal_dt_s: float = 0.25
    missing_motion: str = "constant_velocity"
    default_motion: tuple[float, float, float] = (0.0, 0.0, 0.0)
    missing_sigma_xy: float = 1.0
    missing_sigma_theta: float = 0.03

    def __post_init__(self) -> None:
        if min(self.alpha1, self.alpha2, self.alpha3, self.alpha4) < 0:
            raise ConfigError(f"MotionNoise: alphas must be >= 0, got {self}")
        if self.min_sigma_xy <= 0 or self.min_sigma_theta <= 0:
            raise ConfigError("MotionNoise: min_sigma_xy and min_sigma_theta must be > 0")
        if self.missing_motion not in ("constant_velocity", "default"):
            raise ConfigError(
                f"MotionNoise: missing_motion must be 'constant_velocity' or 'default', got {self.missing_motion!r}"
            )
        if self.nominal_dt_s <= 0:
            raise ConfigError("MotionNoise: nominal_dt_s must be > 0")

    def inflated(self, variance_scale: float) -> MotionNoise:
        """The same model with every per-frame variance (the alphas' terms and the floors) times
        ``variance_scale``; the handling of missing and implausible odometry unchanged."""
        if variance_scale <= 0:
            raise ConfigError(f"MotionNoise.inflated: variance_scale must be > 0, got {variance_scale}")
        k, root = variance_scale, variance_scale**0.5
        return replace(
            self,
            alpha1=self.alpha1 * k,
            alpha2=self.alpha2 * k,
            alpha3=self.alpha3 * k,
            alpha4=self.alpha4 * k,
            min_sigma_xy=self.min_sigma_xy * root,
            min_sigma_theta=self.min_sigma_theta * root,
        )


@dataclass(frozen=True)
class Motion:
    """A resolved frame-to-frame motion: ``delta`` (3,) in the previous vehicle frame,
    ``extra_sigma_xy`` (m) and ``extra_sigma_theta`` (rad) added to the model's noise, and
    ``status``: "ok", "missing" (NaN odometry) or "spike" (implausible odometry)."""

    delta: np.ndarray
    extra_sigma_xy: float = 0.0
    extra_sigma_theta: float = 0.0
    status: str = "ok"


class MotionResolver:
    """Turns raw odometry into a :class:`Motion`, remembering the last valid rate for the
    constant-velocity fallback. One per estimator run."""

    def __init__(self, noise: MotionNoise) -> None:
        self.noise = noise
        self._rate: np.ndarray | None = None  # last valid motion per second

    def resolve(self, odometry: np.ndarray, dt_s: float | None = None) -> Motion:
        """Motion for a frame ``dt_s`` seconds after the previous one (nominal if None)."""
        odo = np.asarray(odometry, dtype=np.float64)
        if odo.shape != (3,):
            raise ShapeError(f"odometry: expected shape (3,), got {odo.shape}")
        nominal = self.noise.nominal_dt_s
        dt = nominal if dt_s is None or not np.isfinite(dt_s) or dt_s <= 0 else float(dt_s)
        scale = dt / nominal
        if np.all(np.isfinite(odo)):
            limit = max(scale, 1.0)
            spike = (
                np.hypot(odo[0], odo[1]) > self.noise.max_translation_m * limit
                or abs(wrap_angle(odo[2])) > self.noise.max_rotation_rad * limit
            )
            if not spike:
                self._rate = odo / dt
                return Motion(odo.copy())
            status = "spike"
        else:
            status = "missing"
        if self.noise.missing_motion == "constant_velocity" and self._rate is not None:
            delta = self._rate * dt
        else:
            delta = np.asarray(self.noise.default_motion, dtype=np.float64) * scale
        delta[2] = wrap_angle(delta[2])
        return Motion(delta, self.noise.missing_sigma_xy * scale, self.noise.missing_sigma_theta * scale, status)


def decompose(delta: np.ndarray) -> tuple[float, float, float]:
    """(rot1, trans, rot2) of a relative pose (3,): turn, drive forward, turn."""
    trans = float(np.hypot(delta[0], delta[1]))
    rot1 = float(np.arctan2(delta[1], delta[0])) if trans > _MIN_TRANS else 0.0
    rot2 = float(wrap_angle(delta[2] - rot1))
    return rot1, trans, rot2


def _sigmas(rot1: float, trans: float, rot2: float, noise: MotionNoise) -> tuple[float, float, float]:
    # Reversing is a small turn, not a half turn (as in AMCL).
    r1 = min(abs(rot1), abs(float(wrap_angle(rot1 - np.pi))))
    r2 = min(abs(rot2), abs(float(wrap_angle(rot2 - np.pi))))
    s_rot1 = np.sqrt(noise.alpha1 * r1**2 + noise.alpha2 * trans**2)
    s_trans = np.sqrt(noise.alpha3 * trans**2 + noise.alpha4 * (r1**2 + r2**2))
    s_rot2 = np.sqrt(noise.alpha1 * r2**2 + noise.alpha2 * trans**2)
    return float(s_rot1), float(s_trans), float(s_rot2)


def _wrap(angle: np.ndarray) -> np.ndarray:
    """wrap_angle for the hot path: into (-pi, pi], without np.mod."""
    out = angle - _TWO_PI * np.rint(angle / _TWO_PI)
    return np.where(out <= -np.pi, out + _TWO_PI, out)


def sample_odometry(poses: np.ndarray, motion: Motion, noise: MotionNoise, rng: np.random.Generator) -> np.ndarray:
    """Move poses (N, 3) (world frame) by ``motion`` with sampled noise; returns (N, 3).

    The per-frame floors are folded into the model's terms (heading floor into rot2, the
    along-track part of the position floor into trans): four normal draws per particle.
    """
    rot1, trans, rot2 = decompose(motion.delta)
    s_rot1, s_trans, s_rot2 = _sigmas(rot1, trans, rot2, noise)
    s_xy = np.hypot(noise.min_sigma_xy, motion.extra_sigma_xy)
    s_th = np.hypot(noise.min_sigma_theta, motion.extra_sigma_theta)
    z = rng.standard_normal((4, poses.shape[0]))
    heading = poses[:, 2] + (rot1 + s_rot1 * z[0])
    t = trans + np.hypot(s_trans, s_xy) * z[1]
    lateral = s_xy * z[3]
    c, s = np.cos(heading), np.sin(heading)
    out = np.empty_like(poses)
    out[:, 0] = poses[:, 0] + t * c - lateral * s
    out[:, 1] = poses[:, 1] + t * s + lateral * c
    out[:, 2] = _wrap(heading + rot2 + np.hypot(s_rot2, s_th) * z[2])
    return out


def odometry_covariance(motion: Motion, noise: MotionNoise, tangent: bool = True) -> np.ndarray:
    """3 x 3 covariance of a motion, linearised from the (rot1, trans, rot2) model.

    With ``tangent`` False it is in the previous vehicle frame (dx, dy, dtheta), as an EKF
    composes it; with ``tangent`` True it is in the tangent space of the relative pose (its
    own body frame), the frame of a GTSAM BetweenFactorPose2 error.
    """
    rot1, trans, rot2 = decompose(motion.delta)
    s = np.array(_sigmas(rot1, trans, rot2, noise))
    c, sn = np.cos(rot1), np.sin(rot1)
    jac = np.array([[-trans * sn, c, 0.0], [trans * c, sn, 0.0], [1.0, 0.0, 1.0]])
    cov = jac @ np.diag(s**2) @ jac.T
    s_xy2 = noise.min_sigma_xy**2 + motion.extra_sigma_xy**2
    cov += np.diag([s_xy2, s_xy2, noise.min_sigma_theta**2 + motion.extra_sigma_theta**2])
    if tangent:
        a = np.eye(3)
        a[:2, :2] = rotation_matrix(motion.delta[2]).T
        cov = a @ cov @ a.T
    return 0.5 * (cov + cov.T)
