"""Boreas (UTIAS) radar scans and ground truth -> ``Drive``.

Scans: the Oxford row layout (11-byte header), 0.0596 m/bin before 2021-09-21 (UNIX
1632182400 s) and 0.04381 m/bin after; bin i lies at i * res - 0.31 m; bins closer than
2.5 m are zeroed, as the devkit does. The flag byte is unused (Boreas) or the up/down-chirp
flag (Boreas-RT), so every azimuth is marked valid and the raw flags are returned apart.
The file name is the scan's middle time.

Poses (``applanix/radar_poses.csv``): the radar's position (UTM easting/northing, zone 17
for Toronto) and roll/pitch/heading (rad). The devkit builds C_enu_radar = C1(roll) C2(pitch)
C3(heading) from Barfoot's principal rotations (C3(h) = [[c, s, 0], [-s, c, 0], [0, 0, 1]]);
our heading theta is the direction of the radar's x (forward) axis in the ENU plane,
atan2(C[1, 0], C[0, 0]). The Boreas radar frame is z-down (roll ~ pi), for which
theta = heading; computing it from the whole rotation keeps that true for any roll.
"""

from __future__ import annotations

import logging
from pathlib import Path

import numpy as np

from ..errors import DataFormatError
from ..geometry import relative, wrap_angle
from ..maps.raster import MapRaster
from ..radar.navtech import ScanFiles, decode_navtech_png
from ..radar.scan import RadarScan
from .csv_table import read_csv
from .drive import Drive
from .maps import drive_map

__all__ = [
    "BOREAS_UPGRADE_TIME_S",
    "BOREAS_RANGE_OFFSET",
    "boreas_resolution",
    "decode_boreas_png",
    "load_scan",
    "radar_heading",
    "read_radar_poses",
    "load_boreas_drive",
]

log = logging.getLogger(__name__)

BOREAS_UPGRADE_TIME_S = 1632182400  # 2021-09-21: the radar's range resolution changed
BOREAS_RANGE_OFFSET = -0.31  # m: range of bin i is i * res - 0.31
POSE_COLUMNS = ("easting", "northing", "roll", "pitch", "heading")


def boreas_resolution(time_us: int) -> float:
    """Range resolution (m/bin) of a Boreas scan taken at ``time_us`` (UNIX microseconds)."""
    return 0.0596 if time_us < BOREAS_UPGRADE_TIME_S * 1_000_000 else 0.04381


def _name_time_us(path: Path) -> int | None:
    """The file name's timestamp in microseconds (10-19 digit names), else None."""
    stem = path.stem
    if not stem.isdigit() or len(stem) < 10:
        return None
    return int(stem) * 10 ** (16 - len(stem)) if len(stem) <= 16 else int(stem) // 10 ** (len(stem) - 16)


def decode_boreas_png(
    path: str | Path, resolution: float | None = None, min_range: float = 2.5
) -> tuple[RadarScan, np.ndarray]:
    """Decode a Boreas radar PNG; returns the scan and the raw flag byte per azimuth.

    ``resolution`` defaults to the date's (the file name's time, else row 0's timestamp);
    bins whose centre range is under ``min_range`` metres are zeroed.
    """
    path = Path(path)
    scan, flags = decode_navtech_png(path, 1.0, BOREAS_RANGE_OFFSET)
    if resolution is None:
        when = _name_time_us(path)
        resolution = boreas_resolution(int(scan.timestamps[0]) if when is None else when)
    power = scan.power.copy()
    power[:, BOREAS_RANGE_OFFSET + np.arange(scan.num_bins) * resolution < min_range] = 0.0
    out = RadarScan(
        timestamps=scan.timestamps,
        azimuths=scan.azimuths,
        valid=np.ones(scan.num_azimuths, bool),
        power=power,
        range_resolution=float(resolution),
        first_bin_range=BOREAS_RANGE_OFFSET,
        source=str(path),
    )
    return out, flags


def load_scan(path: str | Path, resolution: float | None = None, min_range: float = 2.5) -> RadarScan:
    """A Boreas radar scan (see :func:`decode_boreas_png`)."""
    return decode_boreas_png(path, resolution, min_range)[0]


def radar_heading(roll: np.ndarray, pitch: np.ndarray, heading: np.ndarray) -> np.ndarray:
    """ENU heading (rad, CCW from east) of the radar's forward axis, from radar_poses.csv's
    roll/pitch/heading with C_enu_radar = C1(roll) C2(pitch) C3(heading) (Barfoot)."""
    r, p, h = (np.asarray(v, dtype=np.float64) for v in (roll, pitch, heading))
    # First column of C1(r) C2(p) C3(h): C3's first column is (cos h, -sin h, 0).
    cp, sp, cr, sr = np.cos(p), np.sin(p), np.cos(r), np.sin(r)
    c0 = cp * np.cos(h)
    c1 = cr * -np.sin(h) + sr * sp * np.cos(h)
    return wrap_angle(np.arctan2(c1, c0))


def read_radar_poses(path: str | Path) -> dict[str, np.ndarray]:
    """``applanix/radar_poses.csv``: {"time": int64 us, "xy": (N, 2), "theta": (N,)}.

    GPSTime is UTC microseconds (matching the scans' names); values under 1e12 are taken as
    seconds and converted.
    """
    path = Path(path)
    t = read_csv(path, ("GPSTime", *POSE_COLUMNS), time_column="GPSTime")
    seconds = t["GPSTime"] < 1e12
    time = np.round(np.where(seconds, t["GPSTime"] * 1e6, t["GPSTime"])).astype(np.int64)
    up = np.cos(t["roll"]) * np.cos(t["pitch"])  # z component of the radar's z axis in ENU
    if np.any(np.abs(up) < 0.9):
        k = int(np.flatnonzero(np.abs(up) < 0.9)[0])
        log.warning("%s: line %d: the radar is tilted more than 25 deg", path, k + 2)
    return {
        "time": time,
        "xy": np.stack([t["easting"], t["northing"]], 1),
        "theta": radar_heading(t["roll"], t["pitch"], t["heading"]),
    }


def load_boreas_drive(
    folder: str | Path,
    satellite: MapRaster | str | Path | None = None,
    crs: str = "EPSG:32617",
    allow_partial_map: bool = False,
) -> Drive:
    """Load a Boreas sequence folder (``radar/<us>.png``, ``applanix/radar_poses.csv``).

    Each scan's pose is the row with its name's timestamp (DataFormatError naming the frame
    when none). Boreas has no raw GNSS and no radar odometry here: ``gnss`` and
    ``gnss_sigma`` are NaN, ``odometry`` is the ground truth's relative motion (exact).
    Positions that are not UTM-like (a local ENU frame in older releases) get crs "local".
    ``satellite``: the drive's map (imagery or an OSM file, ``rslpf.data.maps.drive_map``); it
    must cover every pose unless ``allow_partial_map``.
    """
    folder = Path(folder)
    radar_dir = folder / "radar"
    pngs = sorted(radar_dir.glob("*.png")) if radar_dir.is_dir() else []
    if not pngs:
        raise DataFormatError(f"{radar_dir}: no radar scans (<timestamp_us>.png) in the folder")
    stamps = []
    for p in pngs:
        t = _name_time_us(p)
        if t is None:
            raise DataFormatError(f"{p}: a radar scan's name must be its timestamp in microseconds")
        stamps.append(t)
    order = np.argsort(stamps)
    pngs, times = [pngs[k] for k in order], np.array(stamps, dtype=np.int64)[order]
    pose_path = folder / "applanix" / "radar_poses.csv"
    gt = read_radar_poses(pose_path)
    idx = np.searchsorted(gt["time"], times)
    hit = (idx < gt["time"].size) & (gt["time"][np.minimum(idx, gt["time"].size - 1)] == times)
    if not hit.all():
        k = int(np.flatnonzero(~hit)[0])
        raise DataFormatError(f"{pose_path}: no pose row for frame {k} ({pngs[k].name})")
    poses = np.concatenate([gt["xy"][idx], gt["theta"][idx, None]], 1)
    utm_like = np.all((poses[:, 0] > 1e5) & (poses[:, 0] < 9e5) & (np.abs(poses[:, 1]) < 1e7))
    if not utm_like:
        log.warning("%s: positions are not UTM-like; the drive's crs is 'local'", pose_path)
        crs = "local"
    odometry = np.zeros_like(poses)
    odometry[1:] = relative(poses[:-1], poses[1:])
    nan = np.full(len(pngs), np.nan)
    return Drive(
        name=folder.name,
        timestamps=times,
        poses=poses,
        gnss=np.stack([nan, nan], 1),
        gnss_sigma=nan.copy(),
        odometry=odometry,
        satellite=drive_map(satellite, crs, poses, folder.name, allow_partial_map),
        scan_source=ScanFiles(tuple(pngs), load_scan),
        meta={
            "kind": "boreas",
            "folder": str(folder),
            "crs": crs,
            "frames": len(pngs),
            "pose_source": str(pose_path),
            "gnss": None,
            "odometry_source": "ground truth",
        },
    )
