"""A synthetic Oxford Radar RobotCar drive folder (blank scans on an arc near Oxford, with
gps.csv, optional ins.csv and radar_odometry.csv), for the loader and bank tests. Not collected
by pytest (no test_ prefix)."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from rslpf.data.oxford import OXFORD_BINS
from rslpf.geometry import compose, inverse, relative, transform_points, wrap_angle
from rslpf.radar.navtech import encode_navtech_png
from rslpf.radar.scan import RadarScan

__all__ = ["T0", "GPS_HEADER", "ODO_HEADER", "INS_HEADER", "arc", "write_scan", "make_drive"]

GPS_HEADER = (
    "timestamp,num_satellites,latitude,longitude,altitude,latitude_sigma,longitude_sigma,"
    "altitude_sigma,northing,easting,down,utm_zone"
)
ODO_HEADER = (
    "source_timestamp,destination_timestamp,x,y,z,roll,pitch,yaw,source_radar_timestamp,destination_radar_timestamp"
)
INS_HEADER = (
    "timestamp,ins_status,latitude,longitude,altitude,northing,easting,down,utm_zone,"
    "velocity_north,velocity_east,velocity_down,roll,pitch,yaw"
)


T0 = 1_600_000_000_000_000


def arc(t_us: np.ndarray) -> np.ndarray:
    """A left-hand arc at 8 m/s, 0.05 rad/s: radar poses in UTM 30 near Oxford."""
    t = (t_us - T0) * 1e-6
    v, w, th0 = 8.0, 0.05, 0.4
    th = th0 + w * t
    return np.stack(
        [620000 + v / w * (np.sin(th) - np.sin(th0)), 5736000 - v / w * (np.cos(th) - np.cos(th0)), wrap_angle(th)], -1
    )


def write_scan(path: Path, t0: int, bins: int = OXFORD_BINS) -> None:
    a = 400
    scan = RadarScan(
        timestamps=t0 + np.arange(a, dtype=np.int64) * 625,
        azimuths=(np.arange(a) * 14 + 13) * 2 * np.pi / 5600,
        valid=np.ones(a, bool),
        power=np.zeros((a, bins), np.float32),
        range_resolution=0.0432,
        first_bin_range=0.0216,
    )
    encode_navtech_png(scan, path)


def make_drive(
    root: Path, frames: int = 12, T_ins_radar=(0.0, 0.0, 0.0), ins: bool = False, gps_noise: float = 0.0, seed: int = 0
) -> tuple[Path, np.ndarray]:
    """A drive folder with blank scans, gps.csv (and ins.csv) and radar_odometry.csv on the arc."""
    import pyproj

    rng = np.random.default_rng(seed)
    (root / "radar").mkdir(parents=True)
    (root / "gps").mkdir()
    (root / "gt").mkdir()
    starts = T0 + np.arange(frames, dtype=np.int64) * 250_000
    mids = starts + 200 * 625  # the middle azimuth
    for s in starts:
        write_scan(root / "radar" / f"{s}.png", int(s))
    (root / "radar.timestamps").write_text("".join(f"{s} 1\n" for s in starts))
    truth = arc(mids)
    to_ll = pyproj.Transformer.from_crs("EPSG:32630", "EPSG:4326", always_xy=True)
    tg = np.arange(T0 - 2_000_000, int(mids[-1]) + 2_000_000, 200_000, dtype=np.int64)
    ins_pose = compose(arc(tg), inverse(np.asarray(T_ins_radar, float)))
    xy = ins_pose[:, :2] + rng.normal(0, gps_noise, (tg.size, 2)) if gps_noise else ins_pose[:, :2]
    lon, lat = to_ll.transform(xy[:, 0], xy[:, 1])
    lines = [GPS_HEADER] + [
        f"{t:019d},7,{la:.8f},{lo:.8f},65.0,0.5,0.5,0.9,{y:.4f},{x:.4f},-65.0,30U"
        for t, la, lo, x, y in zip(tg, lat, lon, xy[:, 0], xy[:, 1], strict=True)
    ]
    (root / "gps" / "gps.csv").write_text("\n".join(lines) + "\n")
    if ins:  # yaw to TRUE north, from geodesic azimuths (independent of the projection maths)
        geod = pyproj.Geod(ellps="WGS84")
        ahead = transform_points(ins_pose, np.array([1.0, 0.0]))
        lon2, lat2 = to_ll.transform(ahead[:, 0], ahead[:, 1])
        lon1, lat1 = to_ll.transform(ins_pose[:, 0], ins_pose[:, 1])
        az, _, _ = geod.inv(lon1, lat1, lon2, lat2)
        rows = [INS_HEADER] + [
            f"{t},INS_SOLUTION_GOOD,{la:.9f},{lo:.9f},65.0,{p[1]:.4f},{p[0]:.4f},-65.0,30U,0,0,0,0,0,{math.radians(a):.8f}"
            for t, la, lo, p, a in zip(tg, lat1, lon1, ins_pose, az, strict=True)
        ]
        (root / "gps" / "ins.csv").write_text("\n".join(rows) + "\n")
    rel = relative(truth[:-1], truth[1:])
    rows = [ODO_HEADER] + [
        f"{mids[i + 1]},{mids[i]},{r[0]:.6f},{-r[1]:.6f},0,0,0,{-r[2]:.6f},{starts[i + 1]},{starts[i]}"
        for i, r in enumerate(rel)
    ]
    (root / "gt" / "radar_odometry.csv").write_text("\n".join(rows) + "\n")
    return root, truth
