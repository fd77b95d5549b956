"""Polar radar scans and their Cartesian images (Oxford SDK convention, ``docs/design.md``).

A Navtech scan's azimuth increases clockwise seen from above: a return at range r and
azimuth phi lies at (x, y) = (r cos phi, -r sin phi) in the vehicle frame (x forward, y left).
The Cartesian image is a top view, vehicle at the centre, forward up, right to the right.
"""

from __future__ import annotations

from dataclasses import dataclass, replace

import cv2
import numpy as np

from ..errors import ConfigError, ShapeError
from ..geometry import image_centre, north_up_rotation_deg, se2_exp

__all__ = ["RadarScan", "CartesianImage", "polar_to_cartesian", "rotate_north_up", "without_near_returns"]


@dataclass(frozen=True)
class RadarScan:
    """One sweep in native polar form.

    Attributes:
        timestamps: (A,) int64 UNIX microseconds of each azimuth.
        azimuths: (A,) float64 radians in [0, 2 pi), increasing clockwise from forward.
        valid: (A,) bool, False where the row was interpolated by the sensor.
        power: (A, B) float32 in [0, 1] (uint8 power / 255).
        range_resolution: metres per range bin.
        first_bin_range: range (m) of the centre of bin 0; bin i lies at
            ``first_bin_range + i * range_resolution`` (Oxford: res / 2; Boreas: -0.31 m).
        source: where the scan came from (a path, or "sim:<world>:<frame>"), for messages.
    """

    timestamps: np.ndarray
    azimuths: np.ndarray
    valid: np.ndarray
    power: np.ndarray
    range_resolution: float
    first_bin_range: float
    source: str = ""

    def __post_init__(self) -> None:
        a = self.power.shape[0] if self.power.ndim == 2 else -1
        if self.power.ndim != 2 or self.azimuths.shape != (a,) or self.timestamps.shape != (a,):
            raise ShapeError(
                f"{self.source or 'RadarScan'}: power must be (A, B) with A azimuths and "
                f"timestamps, got power {self.power.shape}, azimuths {self.azimuths.shape}, "
                f"timestamps {self.timestamps.shape}"
            )
        if not np.all(np.isfinite(self.power)):
            raise ShapeError(f"{self.source or 'RadarScan'}: power contains NaN or inf")

    @property
    def num_azimuths(self) -> int:
        return int(self.power.shape[0])

    @property
    def num_bins(self) -> int:
        return int(self.power.shape[1])

    @property
    def max_range(self) -> float:
        """Range (m) of the last bin's centre."""
        return self.first_bin_range + (self.num_bins - 1) * self.range_resolution

    @property
    def mid_time_us(self) -> int:
        """Timestamp (us) of the middle azimuth: the time the scan represents."""
        return int(self.timestamps[self.num_azimuths // 2])

    def bin_ranges(self) -> np.ndarray:
        """(B,) ranges in metres of the bin centres."""
        return self.first_bin_range + np.arange(self.num_bins) * self.range_resolution


def without_near_returns(scan: RadarScan, min_range_m: float) -> RadarScan:
    """A copy of ``scan`` whose bins nearer than ``min_range_m`` (m, from the sensor) hold 0:
    returns of the vehicle itself, or near-field clutter a map does not show. 0 returns the scan."""
    if not (np.isfinite(min_range_m) and min_range_m >= 0.0):
        raise ConfigError(f"without_near_returns: min_range_m must be finite and >= 0, got {min_range_m!r}")
    near = scan.bin_ranges() < min_range_m
    if not near.any():
        return scan
    power = scan.power.copy()
    power[:, near] = 0.0
    return replace(scan, power=power)


@dataclass(frozen=True)
class CartesianImage:
    """A square top-view radar image: (N, N) float32 in [0, 1], forward up, at ``resolution`` m/px."""

    image: np.ndarray
    resolution: float

    def __post_init__(self) -> None:
        if self.image.ndim != 2 or self.image.shape[0] != self.image.shape[1]:
            raise ShapeError(f"CartesianImage: expected a square (N, N) image, got {self.image.shape}")

    @property
    def size(self) -> int:
        return int(self.image.shape[0])


def polar_to_cartesian(
    scan: RadarScan,
    size: int,
    resolution: float,
    antialias: bool = True,
    velocity: np.ndarray | None = None,
    reference_time_us: int | None = None,
) -> CartesianImage:
    """Resample a polar scan into a ``size`` x ``size`` image at ``resolution`` m/px.

    Row 0 is forward (+x), columns run from the vehicle's left (+y) to its right; bilinear
    resampling with the first and last azimuths padded to cover the wrap-around (the Oxford
    SDK's geometry). With ``antialias``, range bins much finer than a pixel are first
    averaged in blocks (a box filter), which the SDK does not do but coarse images need.
    Pixels beyond the scan's last bin are 0.

    With a body ``velocity`` (vx, vy, omega; m/s, m/s, rad/s, constant over the sweep) the
    image is motion-compensated in the same resampling: each pixel is a point q in the
    vehicle frame at ``reference_time_us`` (default the middle azimuth's time), seen at the
    time t_a of the azimuth it lies at from the pose exp(xi (t_a - t_ref)); it is sampled at
    exp(-xi (t_a - t_ref)) q. (``rslpf.radar.motion.motion_compensate`` does the same in polar form.)
    """
    if size <= 0 or resolution <= 0:
        raise ShapeError(f"polar_to_cartesian: size and resolution must be positive, got {size}, {resolution}")
    c = image_centre(size)
    offsets = (np.arange(size, dtype=np.float64) - c) * resolution
    right = offsets[None, :]  # column axis: the vehicle's right (-y)
    forward = -offsets[:, None]  # row axis: +x at row 0
    rng = np.hypot(forward, right)
    ang = np.mod(np.arctan2(right, forward), 2.0 * np.pi)  # clockwise from forward
    if velocity is not None and np.any(np.asarray(velocity) != 0):
        rng, ang = _deskewed_polar(scan, forward, right, ang, np.asarray(velocity, np.float64), reference_time_us)
    power, first, bin_res = scan.power, scan.first_bin_range, scan.range_resolution
    k = int(resolution / (2.0 * bin_res)) if antialias else 1
    if k > 1:
        nb = power.shape[1] // k
        power = power[:, : nb * k].reshape(power.shape[0], nb, k).mean(2)
        first, bin_res = first + 0.5 * (k - 1) * bin_res, bin_res * k
    az = scan.azimuths.astype(np.float64)
    step = float(np.median(np.diff(az))) if az.size > 1 else 2.0 * np.pi
    u = (rng - first) / bin_res
    v = np.mod(ang - az[0], 2.0 * np.pi) / step + 1.0  # +1: the padded row before azimuth 0
    padded = np.concatenate([power[-1:], power, power[:1]], axis=0).astype(np.float32)
    img = cv2.remap(
        padded,
        u.astype(np.float32),
        v.astype(np.float32),
        interpolation=cv2.INTER_LINEAR,
        borderMode=cv2.BORDER_CONSTANT,
        borderValue=0.0,
    )
    img[rng > scan.max_range + 0.5 * scan.range_resolution] = 0.0
    return CartesianImage(np.clip(img, 0.0, 1.0), float(resolution))


def _deskewed_polar(
    scan: RadarScan,
    forward: np.ndarray,
    right: np.ndarray,
    ang: np.ndarray,
    velocity: np.ndarray,
    reference_time_us: int | None,
) -> tuple[np.ndarray, np.ndarray]:
    """Range and clockwise azimuth at which each reference-frame point was observed."""

    az = np.mod(scan.azimuths - scan.azimuths[0], 2.0 * np.pi)
    t_ref = scan.mid_time_us if reference_time_us is None else reference_time_us
    dt = (scan.timestamps - t_ref).astype(np.float64) * 1e-6
    # Time at which the beam pointed at each pixel's (reference-frame) azimuth.
    t = np.interp(np.mod(ang - scan.azimuths[0], 2.0 * np.pi), az, dt, period=2.0 * np.pi)
    pose = se2_exp(-velocity[None, None, :] * t[..., None])  # reference -> observing pose, inverted
    x, y = np.broadcast_to(forward, ang.shape), -np.broadcast_to(right, ang.shape)  # y left
    c, s = np.cos(pose[..., 2]), np.sin(pose[..., 2])
    xs = pose[..., 0] + c * x - s * y
    ys = pose[..., 1] + s * x + c * y
    return np.hypot(xs, ys), np.mod(np.arctan2(-ys, xs), 2.0 * np.pi)


def rotate_north_up(image: np.ndarray, heading: float, fill: float = 0.0) -> np.ndarray:
    """Rotate a forward-up radar image (N, N) or (N, N, C) north-up for a vehicle of
    heading ``heading`` (radians): counter-clockwise by heading - pi/2 about the centre."""
    n = image.shape[0]
    c = image_centre(n)
    m = cv2.getRotationMatrix2D((c, c), float(north_up_rotation_deg(heading)), 1.0)
    return cv2.warpAffine(
        image,
        m,
        (image.shape[1], n),
        flags=cv2.INTER_LINEAR,
        borderMode=cv2.BORDER_CONSTANT,
        borderValue=fill,
    )
