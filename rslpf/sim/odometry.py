"""Radar-odometry-like relative poses between consecutive frames.

The truth is geometry.relative(pose[i-1], pose[i]) in frame i-1's vehicle frame. A real
scan-matching odometry errs a little in every frame (about 1% of the distance, a fraction
of a degree), has a slowly drifting scale error and yaw-rate bias, and now and then matches
a frame badly (a rare outlier).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..geometry import relative, wrap_angle

__all__ = ["OdometryConfig", "simulate_odometry"]


@dataclass(frozen=True)
class OdometryConfig:
    """Error model of frame-to-frame odometry. Fractions of the distance, metres, radians,
    seconds."""

    longitudinal_frac: float = 0.01  # white, x, of the frame's distance
    lateral_frac: float = 0.005  # white, y, of the frame's distance
    floor_m: float = 0.01  # white, x and y, even when standing still
    yaw_sigma: float = float(np.radians(0.1))  # white, per frame
    scale_sigma: float = 0.01  # Gauss-Markov scale error (x and y)
    yaw_rate_bias_sigma: float = float(np.radians(0.02))  # rad/s, Gauss-Markov
    bias_tau_s: float = 60.0
    outlier_probability: float = 0.003
    outlier_m: float = 1.0  # 1-sigma translation error of an outlier
    outlier_yaw: float = float(np.radians(2.0))


def _gauss_markov(n: int, sigma: float, tau_steps: float, rng: np.random.Generator) -> np.ndarray:
    phi = np.exp(-1.0 / tau_steps)
    drive = sigma * np.sqrt(1.0 - phi**2) * rng.standard_normal(n)
    out = np.empty(n)
    out[0] = sigma * rng.standard_normal()
    for i in range(1, n):
        out[i] = phi * out[i - 1] + drive[i]
    return out


def simulate_odometry(
    poses: np.ndarray,
    dt: float,
    rng: np.random.Generator,
    config: OdometryConfig = OdometryConfig(),
) -> np.ndarray:
    """(F, 3) noisy relative poses: row i is frame i in frame i-1's vehicle frame (x forward,
    y left, yaw counter-clockwise); row 0 is zero. ``poses`` (F, 3) are the true poses at
    frames ``dt`` seconds apart."""
    poses = np.asarray(poses, dtype=np.float64)
    n = len(poses)
    out = np.zeros((n, 3))
    if n < 2:
        return out
    true = relative(poses[:-1], poses[1:])
    m = n - 1
    dist = np.hypot(true[:, 0], true[:, 1])
    scale = 1.0 + _gauss_markov(m, config.scale_sigma, config.bias_tau_s / dt, rng)
    yaw_bias = _gauss_markov(m, config.yaw_rate_bias_sigma, config.bias_tau_s / dt, rng) * dt
    noise = rng.standard_normal((m, 3))
    x = true[:, 0] * scale + (config.longitudinal_frac * dist + config.floor_m) * noise[:, 0]
    y = true[:, 1] * scale + (config.lateral_frac * dist + config.floor_m) * noise[:, 1]
    yaw = true[:, 2] + yaw_bias + config.yaw_sigma * noise[:, 2]
    bad = rng.random(m) < config.outlier_probability
    jolt = rng.standard_normal((m, 3)) * np.array([config.outlier_m, config.outlier_m, config.outlier_yaw])
    x, y, yaw = x + bad * jolt[:, 0], y + bad * jolt[:, 1], yaw + bad * jolt[:, 2]
    out[1:] = np.stack([x, y, wrap_angle(yaw)], 1)
    return out
