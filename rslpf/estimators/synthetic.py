"""Synthetic drives and RSL-Net-like measurements, to test and demonstrate the estimators
without a world, a radar simulator or a network.

The drive is a unicycle at roughly constant speed with a smoothly wandering yaw rate; its
odometry errs by a few percent, its GNSS fixes by a slowly wandering bias plus white noise.
A measurement is a likelihood over the search space around a prior pose, as the sensor model
contract describes (``docs/design.md``): a Gaussian peak at the truth plus an error (correlated between
consecutive frames, AR(1)), on a lumpy background; some frames are outliers (the peak at a
wrong place and heading), some are flat (no peak at all); when the truth lies outside the
search space only the background is left.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from scipy.ndimage import gaussian_filter

from ..data.drive import Drive
from ..errors import ConfigError
from ..geometry import compose, relative, wrap_angle
from ..sensor.measurement import Measurement

__all__ = [
    "SyntheticDriveConfig",
    "SyntheticSensorConfig",
    "SyntheticSensor",
    "synthetic_drive",
    "synthetic_measurements",
]


@dataclass(frozen=True)
class SyntheticDriveConfig:
    """A synthetic drive: frames, seconds, m/s, rad/s, metres."""

    n_frames: int = 200
    dt_s: float = 0.25
    speed_mps: float = 8.0
    yaw_rate_sigma: float = 0.15  # stationary std of the wandering yaw rate
    yaw_rate_tau_s: float = 5.0
    odometry_trans_frac: float = 0.02
    odometry_lateral_m: float = 0.02
    odometry_theta: float = 0.003
    gnss_bias_sigma_m: float = 2.5
    gnss_bias_tau_s: float = 30.0
    gnss_white_m: float = 0.5
    start_pose: tuple[float, float, float] = (1000.0, 2000.0, 0.3)


def _ar1(n: int, sigma: float, phi: float, rng: np.random.Generator, dim: int = 1) -> np.ndarray:
    """(n, dim) stationary AR(1) series with std ``sigma`` and coefficient ``phi``."""
    out = np.empty((n, dim))
    out[0] = sigma * rng.standard_normal(dim)
    drive = sigma * np.sqrt(1.0 - phi**2) * rng.standard_normal((n, dim))
    for i in range(1, n):
        out[i] = phi * out[i - 1] + drive[i]
    return out


def synthetic_drive(config: SyntheticDriveConfig, rng: np.random.Generator) -> Drive:
    """A Drive (no satellite map, no scans) with ground truth, noisy odometry and GNSS."""
    if config.n_frames < 2:
        raise ConfigError(f"SyntheticDriveConfig: n_frames must be >= 2, got {config.n_frames}")
    n, dt = config.n_frames, config.dt_s
    yaw_rate = _ar1(n, config.yaw_rate_sigma, np.exp(-dt / config.yaw_rate_tau_s), rng)[:, 0]
    poses = np.empty((n, 3))
    poses[0] = config.start_pose
    step = np.zeros(3)
    for i in range(1, n):
        dth = yaw_rate[i] * dt
        step[:] = (config.speed_mps * dt * np.cos(dth / 2), config.speed_mps * dt * np.sin(dth / 2), dth)
        poses[i] = compose(poses[i - 1], step)
    odometry = np.zeros((n, 3))
    rel = relative(poses[:-1], poses[1:])
    z = rng.standard_normal((n - 1, 3))
    odometry[1:, 0] = rel[:, 0] * (1.0 + config.odometry_trans_frac * z[:, 0])
    odometry[1:, 1] = rel[:, 1] + config.odometry_lateral_m * z[:, 1]
    odometry[1:, 2] = wrap_angle(rel[:, 2] + config.odometry_theta * z[:, 2])
    bias = _ar1(n, config.gnss_bias_sigma_m, np.exp(-dt / config.gnss_bias_tau_s), rng, 2)
    gnss = poses[:, :2] + bias + config.gnss_white_m * rng.standard_normal((n, 2))
    sigma = np.full(n, float(np.hypot(config.gnss_bias_sigma_m, config.gnss_white_m)))
    return Drive(
        name="synthetic",
        timestamps=np.arange(n, dtype=np.int64) * int(round(dt * 1e6)),
        poses=poses,
        gnss=gnss,
        gnss_sigma=sigma,
        odometry=odometry,
        satellite=None,
        meta={"kind": "synthetic", "config": config.__dict__.copy()},
    )


@dataclass(frozen=True)
class SyntheticSensorConfig:
    """RSL-Net-like measurements: metres, radians, probabilities."""

    error_sigma_m: float = 3.0  # per-axis std of the peak's position error
    error_sigma_theta: float = float(np.radians(1.5))
    error_correlation: float = 0.5  # AR(1) coefficient between consecutive frames
    peak_sigma_m: float = 3.0  # the peak's width (the reported uncertainty)
    peak_sigma_theta: float = float(np.radians(1.5))
    outlier_rate: float = 0.1  # peak at a wrong place and heading
    flat_rate: float = 0.0  # no peak at all
    ambiguous_rate: float = 0.0  # a second, stronger peak at a wrong place (the other carriageway)
    decoy_share: float = 0.6  # the wrong peak's share of the two peaks' mass
    decoy_offset_m: tuple[float, float] | None = None  # (forward, left) of the truth; None: random
    outlier_min_distance_m: float = 15.0
    background_mass: float = 0.2  # share of the lumpy background in the surface
    background_contrast: float = 1.5  # log-std of the lumps
    background_scale_m: float = 4.0
    half_width_m: float = 64.0  # search space [-half_width, half_width]^2 around the prior
    cell_m: float = 1.0
    heading_half_span: float = float(np.pi / 8)
    heading_step: float = float(np.radians(1.0))
    floor: float = 0.02
    prior_offset_m: float = 20.0  # for open-loop priors: truth + U(+-prior_offset)
    prior_heading_offset: float = float(np.pi / 8)


class SyntheticSensor:
    """``sensor(i, prior_pose) -> Measurement`` for the true poses (F, 3): a stand-in for the
    network, usable in closed loop (crop at the filter's prediction). The errors, outliers
    and background of each frame are drawn up front from ``rng``, so the result does not
    depend on the order of calls."""

    def __init__(self, truth: np.ndarray, config: SyntheticSensorConfig, rng: np.random.Generator) -> None:
        self.truth = np.asarray(truth, dtype=np.float64)
        self.config = c = config
        n = len(self.truth)
        err = _ar1(n, 1.0, c.error_correlation, rng, 3)
        self.errors = err * np.array([c.error_sigma_m, c.error_sigma_m, c.error_sigma_theta])
        u = rng.random(n)
        edges = np.cumsum([c.outlier_rate, c.flat_rate, c.ambiguous_rate])
        self.kind = np.array(["outlier", "flat", "ambiguous", "inlier"])[np.searchsorted(edges, u, side="right")]
        self.seeds = rng.integers(0, 2**63 - 1, n)
        self.grid = np.arange(-c.half_width_m, c.half_width_m + 1e-9, c.cell_m)
        k = int(round(c.heading_half_span / c.heading_step))
        self.heading_offsets = np.arange(-k, k + 1) * c.heading_step

    def __call__(self, i: int, prior_pose: np.ndarray) -> Measurement:
        c = self.config
        r = np.random.default_rng(int(self.seeds[i]))
        prior = np.asarray(prior_pose, dtype=np.float64)
        gx, gy = np.meshgrid(self.grid, self.grid)
        # A periodic field is stationary up to the edges (reflection would brighten them).
        lumps = gaussian_filter(r.standard_normal(gx.shape), c.background_scale_m / c.cell_m, mode="wrap")
        lumps = np.exp(c.background_contrast * lumps / max(lumps.std(), 1e-12))
        density = c.background_mass * lumps / (lumps.sum() * c.cell_m**2)
        headings = prior[2] + self.heading_offsets
        h_density = np.full(headings.shape, 0.05 / (headings.size * c.heading_step))
        kind = str(self.kind[i])
        peak = self.truth[i] + self.errors[i]
        peaks = [(peak[:2], 1.0)]
        if kind in ("outlier", "ambiguous"):
            wrong = r.uniform(-c.half_width_m, c.half_width_m, 2)
            while np.hypot(*(wrong - (self.truth[i, :2] - prior[:2]))) < c.outlier_min_distance_m:
                wrong = r.uniform(-c.half_width_m, c.half_width_m, 2)
            if kind == "outlier":
                peak = np.array([*(prior[:2] + wrong), prior[2] + r.uniform(-1, 1) * c.heading_half_span])
                peaks = [(peak[:2], 1.0)]
            else:
                decoy = prior[:2] + wrong
                if c.decoy_offset_m is not None:
                    decoy = compose(self.truth[i], np.array([*c.decoy_offset_m, 0.0]))[:2]
                peaks = [(peak[:2], 1.0 - c.decoy_share), (decoy, c.decoy_share)]
        if kind == "inlier" and np.any(np.abs(peak[:2] - prior[:2]) > c.half_width_m):
            kind = "outside"
        if kind in ("inlier", "outlier", "ambiguous"):
            for xy, share in peaks:
                d = xy - prior[:2]
                g = np.exp(-0.5 * ((gx - d[0]) ** 2 + (gy - d[1]) ** 2) / c.peak_sigma_m**2)
                density += share * (1.0 - c.background_mass) * g / max(g.sum() * c.cell_m**2, 1e-300)
            dth = wrap_angle(headings - peak[2])
            gh = np.exp(-0.5 * (dth / c.peak_sigma_theta) ** 2)
            h_density += 0.95 * gh / (max(gh.sum(), 1e-300) * c.heading_step)
        return Measurement.from_scores(
            prior,
            self.grid,
            self.grid,
            np.log(density),
            headings,
            np.log(h_density),
            floor=c.floor,
            extras={"synthetic_kind": kind, "frame": int(i)},
        )


def synthetic_measurements(
    truth: np.ndarray,
    config: SyntheticSensorConfig,
    rng: np.random.Generator,
    priors: Sequence[np.ndarray] | np.ndarray | None = None,
) -> list[Measurement]:
    """Open-loop measurements for every frame of ``truth`` (F, 3), each around ``priors[i]``
    (default: the truth offset uniformly by up to ``prior_offset_m`` and
    ``prior_heading_offset``, the paper's protocol)."""
    truth = np.asarray(truth, dtype=np.float64)
    sensor = SyntheticSensor(truth, config, rng)
    if priors is None:
        off = rng.uniform(-1.0, 1.0, (len(truth), 3))
        off *= np.array([config.prior_offset_m, config.prior_offset_m, config.prior_heading_offset])
        priors = truth + off
    return [sensor(i, priors[i]) for i in range(len(truth))]
