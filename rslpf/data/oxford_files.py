"""Readers of the Oxford Radar RobotCar tables: gps.csv, ins.csv, radar_odometry.csv,
radar.timestamps and the SDK's extrinsics files.

The SDK's frames are x forward, y right, z down, yaw clockwise seen from above; rslpf's are
x forward, y left: (x, y, yaw) -> (x, -y, -yaw) on loading (radar odometry, extrinsics).
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ..errors import DataFormatError
from ..geometry import wrap_angle
from .csv_table import read_csv

__all__ = [
    "GpsTrack",
    "InsTrack",
    "RadarOdometry",
    "read_gps",
    "read_ins",
    "read_radar_odometry",
    "read_radar_timestamps",
    "read_extrinsics",
    "utm_crs_from_zone",
]


def utm_crs_from_zone(zone: str, source: str = "") -> str:
    """ "30U" -> "EPSG:32630" (bands N-X north, C-M south)."""
    z = zone.strip().upper()
    digits, band = z.rstrip("ABCDEFGHIJKLMNOPQRSTUVWXYZ"), z.lstrip("0123456789")
    if not digits.isdigit() or not 1 <= int(digits) <= 60 or len(band) > 1:
        raise DataFormatError(f"{source}: not a UTM zone: {zone!r}")
    south = band != "" and band < "N"
    return f"EPSG:{(32700 if south else 32600) + int(digits)}"


@dataclass(frozen=True)
class GpsTrack:
    """GPS fixes: ``timestamps`` int64 us, ``xy`` (N, 2) UTM m, ``lonlat`` (N, 2) degrees,
    ``sigma`` (N,) per-axis horizontal 1-sigma (m) = sqrt((s_lat^2 + s_lon^2) / 2)."""

    timestamps: np.ndarray
    xy: np.ndarray
    lonlat: np.ndarray
    sigma: np.ndarray
    crs: str


def _single_zone(zones: np.ndarray, path: Path) -> str:
    if np.any(zones != zones[0]):
        k = int(np.flatnonzero(zones != zones[0])[0])
        raise DataFormatError(f"{path}: line {k + 2}: UTM zone changes ({zones[0]} -> {zones[k]})")
    return utm_crs_from_zone(str(zones[0]), str(path))


def read_gps(path: str | Path) -> GpsTrack:
    """Read ``gps/gps.csv`` (columns as in the dataset's README)."""
    path = Path(path)
    t = read_csv(
        path,
        ("latitude", "longitude", "latitude_sigma", "longitude_sigma", "northing", "easting"),
        int_columns=("timestamp",),
        text_columns=("utm_zone",),
        time_column="timestamp",
    )
    sigma = np.sqrt(0.5 * (t["latitude_sigma"] ** 2 + t["longitude_sigma"] ** 2))
    return GpsTrack(
        t["timestamp"],
        np.stack([t["easting"], t["northing"]], 1),
        np.stack([t["longitude"], t["latitude"]], 1),
        sigma,
        _single_zone(t["utm_zone"], path),
    )


@dataclass(frozen=True)
class InsTrack:
    """INS solutions: ``xy`` (N, 2) UTM m, ``lonlat`` degrees, ``yaw`` (N,) NED yaw (rad,
    clockwise from TRUE north), ``status`` strings."""

    timestamps: np.ndarray
    xy: np.ndarray
    lonlat: np.ndarray
    yaw: np.ndarray
    status: np.ndarray
    crs: str


def read_ins(path: str | Path) -> InsTrack:
    """Read ``gps/ins.csv``."""
    path = Path(path)
    t = read_csv(
        path,
        ("latitude", "longitude", "northing", "easting", "yaw"),
        int_columns=("timestamp",),
        text_columns=("utm_zone", "ins_status"),
        time_column="timestamp",
    )
    return InsTrack(
        t["timestamp"],
        np.stack([t["easting"], t["northing"]], 1),
        np.stack([t["longitude"], t["latitude"]], 1),
        t["yaw"],
        t["ins_status"],
        _single_zone(t["utm_zone"], path),
    )


@dataclass(frozen=True)
class RadarOdometry:
    """Rows of ``gt/radar_odometry.csv``: ``motion`` (N, 3) = T_dest_source in rslpf's frame
    (x forward, y left, CCW yaw); ``*_radar`` the scans' PNG names, ``*_time`` mid-sweep us."""

    source_radar: np.ndarray
    destination_radar: np.ndarray
    source_time: np.ndarray
    destination_time: np.ndarray
    motion: np.ndarray


def read_radar_odometry(path: str | Path, mirrored: bool = False) -> RadarOdometry:
    """Read ``gt/radar_odometry.csv``, negating y and yaw (SDK: y right, yaw clockwise).

    ``mirrored=True`` skips the negation: only for the handedness test.
    """
    t = read_csv(
        path,
        ("x", "y", "yaw"),
        int_columns=(
            "source_timestamp",
            "destination_timestamp",
            "source_radar_timestamp",
            "destination_radar_timestamp",
        ),
        time_column="source_timestamp",
    )
    sign = 1.0 if mirrored else -1.0
    motion = np.stack([t["x"], sign * t["y"], wrap_angle(sign * t["yaw"])], 1)
    return RadarOdometry(
        t["source_radar_timestamp"],
        t["destination_radar_timestamp"],
        t["source_timestamp"],
        t["destination_timestamp"],
        motion,
    )


def read_radar_timestamps(path: str | Path) -> np.ndarray:
    """``radar.timestamps``: one "<timestamp_us> <chunk>" per line -> int64 timestamps."""
    path = Path(path)
    if not path.is_file():
        raise DataFormatError(f"{path}: no such file")
    out: list[int] = []
    for n, line in enumerate(path.read_text().splitlines(), start=1):
        if not line.strip():
            continue
        parts = line.split()
        if not parts[0].isdigit() or len(parts) > 2:
            raise DataFormatError(f"{path}: line {n}: expected '<timestamp_us> <chunk>', got {line!r}")
        out.append(int(parts[0]))
        if len(out) > 1 and out[-1] <= out[-2]:
            raise DataFormatError(f"{path}: line {n}: timestamps out of order ({out[-1]} after {out[-2]})")
    if not out:
        raise DataFormatError(f"{path}: no timestamps")
    return np.array(out, dtype=np.int64)


def read_extrinsics(path: str | Path) -> np.ndarray:
    """An SDK extrinsics file "x y z roll pitch yaw" (m, rad; x forward, y right, z down) ->
    the planar pose (x, -y, -yaw) in rslpf's frame. Roll and pitch are dropped."""
    path = Path(path)
    text = path.read_text().split() if path.is_file() else []
    try:
        values = [float(v) for v in text]
    except ValueError:
        raise DataFormatError(f"{path}: line 1: expected 6 numbers 'x y z roll pitch yaw'") from None
    if len(values) != 6 or not np.all(np.isfinite(values)):
        raise DataFormatError(f"{path}: line 1: expected 6 finite numbers 'x y z roll pitch yaw'")
    return np.array([values[0], -values[1], wrap_angle(-values[5])])
