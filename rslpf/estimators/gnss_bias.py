"""GNSS fixes with a wandering bias, as factors of the pose graph.

A standalone receiver's error is mostly a slowly wandering bias (multipath, atmosphere,
satellite geometry), not white noise: consecutive fixes at 4 Hz share nearly all of it. A
graph that takes every fix as an independent position prior averages that bias over a window
and follows it; over 40 s the 160 "independent" fixes claim a few decimetres where the truth
is metres. Here the error is what it is, a first-order Gauss-Markov bias b plus white noise:

    g_i = t(x_i) + b_i + w_i,    w_i ~ N(0, sigma_w,i^2 I),
    b_j = phi b_i + q,           phi = exp(-(t_j - t_i) / tau),  q ~ N(0, sigma_b^2 (1 - phi^2) I),
    b_0 ~ N(0, sigma_b^2 I),

with t(x) the translation of the Pose2 x (east, north, metres), b one Point2 variable per fix
and the Gauss-Markov link between consecutive fixes (across an outage, phi shrinks with the
gap). Errors are in the world frame; Jacobians are with respect to GTSAM's Pose2 tangent
(forward, left, theta) and Point2's (east, north).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import gtsam
import numpy as np

from ..errors import ConfigError, ShapeError

__all__ = ["GnssBias", "biased_fix_error", "biased_fix_factor", "gauss_markov_error", "gauss_markov_factor"]


@dataclass(frozen=True)
class GnssBias:
    """A receiver's error model: a Gauss-Markov bias of stationary ``sigma_m`` per axis (m) and
    correlation time ``tau_s`` (s) plus white noise (the rest of the reported sigma). The
    defaults are a standalone receiver's usual figures (1-2 m, tens of seconds)."""

    sigma_m: float = 1.5
    tau_s: float = 40.0

    def __post_init__(self) -> None:
        if not (self.sigma_m > 0 and self.tau_s > 0):
            raise ConfigError(f"GnssBias: sigma_m and tau_s must be positive, got {self}")

    def link(self, dt_s: float | None) -> tuple[float, float]:
        """(phi, sigma of the driving noise q) of the bias over a gap of ``dt_s`` s >= 0. A gap
        of unknown length (None, NaN or inf) forgets the bias: (0, sigma_m), the stationary prior."""
        if dt_s is None or not np.isfinite(dt_s):
            return 0.0, self.sigma_m
        if dt_s < 0:
            raise ConfigError(f"GnssBias.link: the gap must be >= 0 s, got {dt_s}")
        phi = math.exp(-dt_s / self.tau_s)
        return phi, self.sigma_m * math.sqrt(max(1.0 - phi * phi, 1e-12))

    def white_sigma(self, reported_sigma: float, floor_share: float = 0.5) -> float:
        """The white part of a fix's error (m): a receiver's reported sigma covers bias and
        noise together, so the bias's share is taken out, keeping at least ``floor_share`` of it."""
        white_sq = reported_sigma**2 - self.sigma_m**2
        return float(max(math.sqrt(max(white_sq, 0.0)), floor_share * reported_sigma))


def biased_fix_error(pose: np.ndarray, bias: np.ndarray, fix: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Residual t(pose) + bias - fix (2,) m and its Jacobians (2, 3) with respect to the Pose2
    tangent and (2, 2) with respect to the bias."""
    pose, bias, fix = (np.asarray(a, np.float64) for a in (pose, bias, fix))
    if pose.shape != (3,) or bias.shape != (2,) or fix.shape != (2,):
        raise ShapeError(f"biased_fix_error: need (3,), (2,), (2,); got {pose.shape}, {bias.shape}, {fix.shape}")
    c, s = math.cos(pose[2]), math.sin(pose[2])
    jac_pose = np.array([[c, -s, 0.0], [s, c, 0.0]])  # d t / d (forward, left, theta)
    return pose[:2] + bias - fix, jac_pose, np.eye(2)


def biased_fix_factor(
    pose_key: int, bias_key: int, fix: np.ndarray, noise: gtsam.noiseModel.Base
) -> gtsam.CustomFactor:
    """GTSAM factor on (Pose2 ``pose_key``, Point2 ``bias_key``) with :func:`biased_fix_error`."""
    fix = np.asarray(fix, np.float64).copy()

    def error(this: gtsam.CustomFactor, values: gtsam.Values, jacobians: list | None) -> np.ndarray:
        p = values.atPose2(this.keys()[0])
        e, jac_pose, jac_bias = biased_fix_error(
            np.array([p.x(), p.y(), p.theta()]), values.atPoint2(this.keys()[1]), fix
        )
        if jacobians is not None:
            jacobians[0], jacobians[1] = jac_pose, jac_bias
        return e

    return gtsam.CustomFactor(noise, [pose_key, bias_key], error)


def gauss_markov_error(previous: np.ndarray, current: np.ndarray, phi: float) -> np.ndarray:
    """Residual current - phi previous (2,) m; its Jacobians are -phi I and I."""
    return np.asarray(current, np.float64) - phi * np.asarray(previous, np.float64)


def gauss_markov_factor(previous_key: int, current_key: int, phi: float, sigma_m: float) -> gtsam.CustomFactor:
    """GTSAM factor between two Point2 biases: current - phi previous ~ N(0, sigma_m^2 I)."""
    jac_prev, jac_cur = -phi * np.eye(2), np.eye(2)

    def error(this: gtsam.CustomFactor, values: gtsam.Values, jacobians: list | None) -> np.ndarray:
        k = this.keys()
        if jacobians is not None:
            jacobians[0], jacobians[1] = jac_prev, jac_cur
        return gauss_markov_error(values.atPoint2(k[0]), values.atPoint2(k[1]), phi)

    return gtsam.CustomFactor(gtsam.noiseModel.Isotropic.Sigma(2, sigma_m), [previous_key, current_key], error)
