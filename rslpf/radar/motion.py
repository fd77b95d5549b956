"""Motion compensation of a scanning radar's sweep (real or simulated scans alike).

A Navtech sweep takes ~250 ms; at 30 m/s the vehicle moves 7.5 m meanwhile, so azimuth a
is seen from the pose the vehicle had at its own timestamp t_a. With a constant body
velocity xi = (vx, vy, omega) (vehicle frame: x forward, y left; m/s, m/s, rad/s) the pose
of the vehicle at t_a relative to its pose at the reference time t_ref is the SE(2)
exponential exp(xi (t_a - t_ref)). ``motion_compensate`` resamples the polar image so that
every return is expressed in the vehicle frame at t_ref.
"""

from __future__ import annotations

import cv2
import numpy as np

from ..errors import ShapeError
from ..geometry import se2_exp, se2_log
from .scan import RadarScan

__all__ = ["motion_compensate", "velocity_from_odometry"]


def velocity_from_odometry(odometry_pose: np.ndarray, dt_s: float) -> np.ndarray:
    """Constant body velocity (vx, vy, omega) (m/s, m/s, rad/s) that moves the vehicle by
    ``odometry_pose`` = (x, y, theta) (the later frame in the earlier one's vehicle frame,
    x forward, y left) in ``dt_s`` seconds."""
    pose = np.asarray(odometry_pose, dtype=np.float64)
    if pose.shape != (3,):
        raise ShapeError(f"velocity_from_odometry: expected a (3,) pose, got shape {pose.shape}")
    if not dt_s > 0:
        raise ShapeError(f"velocity_from_odometry: dt_s must be positive, got {dt_s}")
    return se2_log(pose) / dt_s


def motion_compensate(
    scan: RadarScan,
    velocity: np.ndarray,
    reference_time_us: int | None = None,
    refine: bool = False,
) -> RadarScan:
    """Resample ``scan`` so that every return is in the vehicle frame at ``reference_time_us``
    (default: the middle azimuth's timestamp), for a constant body ``velocity`` (vx, vy,
    omega) in m/s, m/s, rad/s over the sweep.

    Inverse map: each output (azimuth, range) cell is a point q in the reference frame; it
    was seen at azimuth a from the pose exp(xi (t_a - t_ref)), so its source is
    exp(-xi (t_a - t_ref)) q in polar form, t_a the output azimuth's own time; with
    ``refine``, t_a is then the time of the source azimuth that first guess found (one
    fixed-point step, twice the cost, slightly closer near the vehicle). Bilinear
    (cv2.remap), circular in azimuth; cells whose source lies beyond the last bin are 0. The
    result's timestamps all equal the reference time (it is a snapshot of that instant).
    """
    xi = np.asarray(velocity, dtype=np.float64)
    if xi.shape != (3,):
        raise ShapeError(f"{scan.source or 'scan'}: velocity must be (vx, vy, omega), got shape {xi.shape}")
    n_az, n_bins = scan.num_azimuths, scan.num_bins
    t_ref = scan.mid_time_us if reference_time_us is None else int(reference_time_us)
    times = (scan.timestamps.astype(np.float64) - t_ref) * 1e-6  # s, per azimuth
    az = scan.azimuths.astype(np.float64)
    step = float(np.median(np.diff(az))) if n_az > 1 else 2.0 * np.pi
    ranges = scan.bin_ranges()
    # output cells: points q in the reference frame
    r32 = ranges.astype(np.float32)[None, :]
    qx = r32 * np.cos(az).astype(np.float32)[:, None]
    qy = -r32 * np.sin(az).astype(np.float32)[:, None]

    def source(dt: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(fractional azimuth index, range) of q seen from the pose at ``dt`` (A, B) s."""
        pose = se2_exp(-xi * dt[..., None]).astype(np.float32)
        c, s = np.cos(pose[..., 2]), np.sin(pose[..., 2])
        px = pose[..., 0] + c * qx - s * qy
        py = pose[..., 1] + s * qx + c * qy
        phi = np.arctan2(-py, px) - np.float32(az[0])
        return np.mod(phi * np.float32(1.0 / step), np.float32(n_az)), np.hypot(px, py)

    u, r = source(times[:, None])
    if refine:
        i0 = np.floor(u).astype(np.int64) % n_az
        frac = u - np.floor(u)
        t_next = np.append(times[1:], times[-1] + (times[-1] - times[-2] if n_az > 1 else 0.0))
        u, r = source((times[i0] + frac * (t_next[i0] - times[i0])).astype(np.float32))
    map_x = np.clip((r - scan.first_bin_range) / scan.range_resolution, 0.0, float(n_bins))
    padded = np.zeros((n_az + 1, n_bins + 1), np.float32)
    padded[:n_az, :n_bins] = scan.power
    padded[n_az, :n_bins] = scan.power[0]  # azimuth wrap for bilinear between A-1 and 0
    power = cv2.remap(
        padded,
        map_x.astype(np.float32),
        u.astype(np.float32),
        cv2.INTER_LINEAR,
        borderMode=cv2.BORDER_CONSTANT,
        borderValue=0.0,
    )
    return RadarScan(
        timestamps=np.full(n_az, t_ref, np.int64),
        azimuths=scan.azimuths.copy(),
        valid=scan.valid.copy(),
        power=np.clip(power, 0.0, 1.0),
        range_resolution=scan.range_resolution,
        first_bin_range=scan.first_bin_range,
        source=f"{scan.source} (motion compensated)" if scan.source else "motion compensated",
    )
