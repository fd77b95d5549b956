"""Argument checks of ``SensorModel.measure`` / ``measure_batch`` / ``radar_image``, at the door:
each failure is one ``ShapeError`` line naming the argument, what it got and what is allowed."""

from __future__ import annotations

from typing import Any

import numpy as np

from ..errors import ShapeError

__all__ = ["as_prior", "as_priors", "as_velocity", "check_map", "check_batch"]


def _numbers(value: Any, name: str, allowed: str) -> np.ndarray:
    """``value`` as float64, or ShapeError when it is not numeric (None, strings, ragged lists)."""
    if value is None:
        raise ShapeError(f"{name}: got None, expected {allowed}")
    try:
        return np.asarray(value, np.float64)
    except (TypeError, ValueError):
        raise ShapeError(f"{name}: got {type(value).__name__} that is not numeric, expected {allowed}") from None


def _finite(arr: np.ndarray, name: str) -> None:
    """ShapeError naming the first non-finite value (NaN or inf) of ``arr``."""
    bad = ~np.isfinite(arr)
    if bad.any():
        index = tuple(int(i) for i in np.argwhere(bad)[0])
        where = f" at {index[0] if len(index) == 1 else index}" if arr.ndim else ""
        raise ShapeError(f"{name}: not finite ({arr[bad][0]}{where}); every value must be a finite number")


def as_prior(prior_pose: Any, name: str = "prior_pose") -> np.ndarray:
    """One prior pose (x, y, theta) (m, m, rad; world frame) as a finite (3,) float64 array."""
    allowed = "shape (3,) = (x, y, theta)"
    p = _numbers(prior_pose, name, allowed)
    if p.shape != (3,):
        raise ShapeError(f"{name}: shape {p.shape}, expected {allowed}")
    _finite(p, name)
    return p


def as_priors(prior_poses: Any, batch: int, name: str = "prior_poses") -> np.ndarray:
    """``batch`` prior poses as a finite (B, 3) float64 array (one per radar)."""
    allowed = f"shape ({batch}, 3): one (x, y, theta) per radar"
    p = _numbers(prior_poses, name, allowed)
    if p.shape != (batch, 3):
        raise ShapeError(f"{name}: shape {p.shape}, expected {allowed}")
    _finite(p, name)
    return p


def as_velocity(velocity: Any, name: str = "velocity") -> np.ndarray | None:
    """A body velocity (vx, vy, omega) (m/s, m/s, rad/s) as (3,) float64, or None. Non-finite
    values mean "unknown" (the scan is then not motion-compensated), a wrong shape is an error."""
    if velocity is None:
        return None
    v = _numbers(velocity, name, "shape (3,) = (vx, vy, omega) or None")
    if v.shape != (3,):
        raise ShapeError(f"{name}: shape {v.shape}, expected (3,) = (vx, vy, omega) or None")
    return v


def check_map(satellite_map: Any, name: str = "satellite_map") -> None:
    """ShapeError unless ``satellite_map`` is a map (it has a ``crop`` method)."""
    if not callable(getattr(satellite_map, "crop", None)):
        raise ShapeError(
            f"{name}: got {type(satellite_map).__name__}, expected a map with a crop() method "
            "(a SatelliteMap; a drive without imagery cannot be measured)"
        )


def _length(value: Any) -> int | None:
    """len(value), or None when it has none (or is a string)."""
    if isinstance(value, (str, bytes)):
        return None
    try:
        return len(value)
    except TypeError:
        return None


def check_batch(radars: Any, velocities: Any) -> int:
    """The batch size B of ``radars`` (a non-empty sequence) and ``velocities`` (None or B entries)."""
    n = _length(radars)
    if n is None:
        raise ShapeError(f"radars: got {type(radars).__name__}, expected a list of RadarScan or CartesianImage")
    if n == 0:
        raise ShapeError("radars: empty list, expected at least one radar")
    if velocities is not None and _length(velocities) != n:
        got = _length(velocities)
        what = f"{got} entries" if got is not None else type(velocities).__name__
        raise ShapeError(f"velocities: got {what}, expected None or {n} entries (one per radar)")
    return n
