"""Oxford Radar RobotCar: radar scans, GPS/INS, radar odometry and extrinsics -> ``Drive``.

Frames (the SDK's conventions, translated to rslpf's; see ``docs/design.md``, "Conventions"):
- The SDK's vehicle and sensor frames are x forward, y right, z down, yaw clockwise seen
  from above. rslpf's are x forward, y left: (x, y, yaw) -> (x, -y, -yaw) on loading, for
  ``gt/radar_odometry.csv`` and for ``extrinsics/*.txt``.
- A ``radar_odometry.csv`` row is the pose of the source (later) scan in the destination
  (earlier) scan's frame, T_dest_source; ``Drive.odometry[i]`` is T_{i-1, i}, the same thing.
- World: UTM easting/northing of the zone in ``gps.csv`` (30U -> EPSG:32630), x east,
  y north, heading counter-clockwise from grid east.
"""

from __future__ import annotations

import logging
import math
from dataclasses import dataclass
from pathlib import Path
from typing import Literal

import numpy as np
from tqdm import tqdm

from ..errors import ConfigError, DataFormatError
from ..geometry import compose, inverse, relative, transform_points
from ..maps.raster import MapRaster
from ..radar.navtech import ScanFiles, decode_navtech_png
from ..radar.scan import RadarScan
from .csv_table import read_csv
from .drive import Drive, course_over_ground
from .maps import drive_map
from .oxford_files import (
    GpsTrack,
    InsTrack,
    RadarOdometry,
    read_extrinsics,
    read_gps,
    read_ins,
    read_radar_odometry,
    read_radar_timestamps,
    utm_crs_from_zone,
)

__all__ = [
    "OXFORD_RANGE_RESOLUTION",
    "OXFORD_BINS",
    "load_scan",
    "read_csv",
    "GpsTrack",
    "InsTrack",
    "RadarOdometry",
    "read_gps",
    "read_ins",
    "read_radar_odometry",
    "read_radar_timestamps",
    "read_extrinsics",
    "utm_crs_from_zone",
    "true_north_grid_angle",
    "load_oxford_drive",
]

log = logging.getLogger(__name__)

OXFORD_RANGE_RESOLUTION = 0.0432  # m per bin, as the SDK uses (the dataset page says 4.38 cm)
OXFORD_BINS = 3768  # CTS350-X bins per azimuth, ~163 m


def load_scan(path: str | Path, expected_bins: int | None = OXFORD_BINS) -> RadarScan:
    """Decode an Oxford radar PNG: 0.0432 m/bin, bin i centred at (i + 0.5) * 0.0432 m.

    ``timestamps`` (int64 us per azimuth), ``azimuths`` (rad, clockwise from forward),
    ``valid`` (flag byte == 255), ``power`` (float32 [0, 1], A x bins). Raises
    DataFormatError naming the file when it is corrupt, truncated or of the wrong width.
    """
    res = OXFORD_RANGE_RESOLUTION
    scan, _ = decode_navtech_png(path, res, 0.5 * res, expected_bins=expected_bins)
    return scan


def true_north_grid_angle(lonlat: np.ndarray, crs: str) -> np.ndarray:
    """Angle (rad, CCW from grid east) of true north in a UTM grid at points (..., 2) of
    (lon, lat) degrees: pi/2 + the meridian convergence (~1.4 deg at Oxford, zone 30).

    With pyproj: finite differences of the projection; else the standard spherical formula
    gamma = atan(tan(lon - lon0) sin(lat)), lon0 the zone's central meridian.
    """
    ll = np.asarray(lonlat, dtype=np.float64)
    try:
        import pyproj
    except ImportError:
        zone = int(crs.split(":")[1]) % 100
        dlon = np.radians(ll[..., 0] - (6.0 * zone - 183.0))
        return np.pi / 2 + np.arctan(np.tan(dlon) * np.sin(np.radians(ll[..., 1])))
    tr = pyproj.Transformer.from_crs("EPSG:4326", crs, always_xy=True)
    x0, y0 = tr.transform(ll[..., 0], ll[..., 1])
    x1, y1 = tr.transform(ll[..., 0], ll[..., 1] + 1e-4)
    return np.arctan2(np.asarray(y1) - y0, np.asarray(x1) - x0)


def _interp(t: np.ndarray, tq: np.ndarray, values: np.ndarray) -> np.ndarray:
    """Linear interpolation of values (N, D) at times tq; NaN outside [t0, tN]."""
    rel_t, rel_q = (t - t[0]).astype(np.float64), (tq - t[0]).astype(np.float64)
    out = np.stack([np.interp(rel_q, rel_t, v) for v in np.asarray(values, np.float64).T], -1)
    out[(tq < t[0]) | (tq > t[-1])] = np.nan
    return out


@dataclass(frozen=True)
class _Chain:
    """Radar odometry integrated along consecutive rows: nodes are scans."""

    radar: np.ndarray  # (M,) PNG timestamps
    time: np.ndarray  # (M,) mid-sweep us
    poses: np.ndarray  # (M, 3) in the frame of the segment's first scan
    segment: np.ndarray  # (M,) a new segment where a row does not continue the previous one


def _integrate(odo: RadarOdometry) -> _Chain:
    radar, time, poses, seg = [], [], [], []
    s = -1
    for k in range(odo.motion.shape[0]):
        if k == 0 or odo.destination_radar[k] != odo.source_radar[k - 1]:
            s += 1
            radar.append(odo.destination_radar[k])
            time.append(odo.destination_time[k])
            poses.append(np.zeros(3))
            seg.append(s)
        radar.append(odo.source_radar[k])
        time.append(odo.source_time[k])
        poses.append(compose(poses[-1], odo.motion[k]))
        seg.append(s)
    return _Chain(np.array(radar), np.array(time), np.array(poses), np.array(seg))


def _align_chain(
    chain: _Chain, nodes: np.ndarray, gps: GpsTrack, T_radar_gps: np.ndarray, window_us: float
) -> tuple[np.ndarray, np.ndarray]:
    """World poses of chain ``nodes``: for each, the rigid SE(2) map of the chain into UTM
    that best fits (weighted by 1 / sigma^2) the GPS fixes over +-window of that node.
    Returns the poses and the RMS fit residual (m) per node."""
    antenna = transform_points(chain.poses, T_radar_gps[:2])
    fix = _interp(gps.timestamps, chain.time, gps.xy)
    w_all = 1.0 / np.maximum(_interp(gps.timestamps, chain.time, gps.sigma[:, None])[:, 0], 0.05) ** 2
    out, rms = np.full((nodes.size, 3), np.nan), np.full(nodes.size, np.nan)
    for i, j in enumerate(nodes):
        same = (chain.segment == chain.segment[j]) & np.isfinite(fix).all(1)
        for half in (window_us, window_us * 4, np.inf):
            sel = same & (np.abs(chain.time - chain.time[j]) <= half)
            a = antenna[sel]
            if sel.sum() >= 3 and np.hypot(*np.ptp(a, 0)) > 10.0:
                break
        else:
            continue  # never moved 10 m: no heading from GPS
        b, w = fix[sel], w_all[sel] / w_all[sel].sum()
        ca, cb = w @ a, w @ b
        da, db = a - ca, b - cb
        ang = math.atan2(w @ (da[:, 0] * db[:, 1] - da[:, 1] * db[:, 0]), w @ (da * db).sum(1))
        c, s = math.cos(ang), math.sin(ang)
        t = cb - np.array([c * ca[0] - s * ca[1], s * ca[0] + c * ca[1]])
        T = np.array([t[0], t[1], ang])
        out[i] = compose(T, chain.poses[j])
        rms[i] = math.sqrt(w @ ((transform_points(T, a) - b) ** 2).sum(1))
    return out, rms


PoseSource = Literal["auto", "ins", "odometry", "gps"]


def _scan_paths(folder: Path) -> tuple[list[Path], np.ndarray]:
    radar_dir = folder / "radar"
    pngs = sorted(radar_dir.glob("*.png")) if radar_dir.is_dir() else []
    if not pngs:
        raise DataFormatError(f"{radar_dir}: no radar scans (<timestamp_us>.png) in the folder")
    for p in pngs:
        if not p.stem.isdigit():
            raise DataFormatError(f"{p}: a radar scan's name must be its timestamp in microseconds")
    pngs.sort(key=lambda p: int(p.stem))
    stamps = np.array([int(p.stem) for p in pngs], dtype=np.int64)
    if np.any(np.diff(stamps) == 0):
        k = int(np.flatnonzero(np.diff(stamps) == 0)[0]) + 1
        raise DataFormatError(f"{pngs[k]}: frame {k}: duplicate scan timestamp")
    listed = folder / "radar.timestamps"
    if listed.is_file():
        missing = np.setdiff1d(stamps, read_radar_timestamps(listed))
        if missing.size:
            log.warning("%s: %d scans are not listed in radar.timestamps", listed, missing.size)
    return pngs, stamps


def load_oxford_drive(
    folder: str | Path,
    satellite: MapRaster | str | Path | None = None,
    pose_source: PoseSource = "auto",
    mid_sweep: Literal["azimuth", "odometry"] = "azimuth",
    extrinsics_dir: str | Path | None = None,
    window_s: float = 30.0,
    allow_partial_map: bool = False,
) -> Drive:
    """Load an Oxford Radar RobotCar drive folder (``radar/``, ``gps/``, ``gt/``) as a Drive.

    Frames are the radar PNGs; each timestamp is the middle azimuth's (``mid_sweep=
    "azimuth"``, decodes every scan once; "odometry" takes radar_odometry's source time, the
    mean of the first and last azimuths', where the scan has a row). Ground truth (the radar's
    pose, UTM of gps.csv's zone) by ``pose_source``:

    - "ins": ``gps/ins.csv`` position, NED yaw to true north -> ENU, corrected by the
      meridian convergence (:func:`true_north_grid_angle`).
    - "odometry" (without ins.csv; what the tiny set has): the radar odometry integrated
      along its rows and, for each frame, rigidly aligned (weighted least squares, SE(2)) to
      the GPS fixes of the +-``window_s`` around it. Chosen over course over ground because
      the odometry heading is smooth and barely drifts (on the 2019-01-10 drive the offset
      to GPS course stays within +-0.5 deg over 560 s, while course over ground scatters by
      ~1 deg and is undefined when stopped); the GPS still fixes position and heading.
      Caveat: ``odometry`` then agrees with the truth by construction.
    - "gps": GPS position interpolated to the frame, heading its course over ground.
    - "auto": ins if present, else odometry if every scan has a row, else gps.

    ``gnss`` is gps.csv interpolated to each frame (NaN outside it), ``gnss_sigma`` its
    per-axis sigma. Extrinsics: ``<extrinsics_dir or folder/extrinsics>/radar.txt`` and
    ``ins.txt`` (the SDK's, relative to the vehicle) give T_ins_radar, applied to the INS/GPS
    poses and the GPS lever arm. ``satellite``: the drive's map, a MapRaster (imagery is
    reprojected into the drive's CRS if needed) or a path for :func:`rslpf.data.maps.load_map`
    (imagery or an OpenStreetMap file); it must cover every pose unless ``allow_partial_map``.
    """
    folder = Path(folder)
    if not folder.is_dir():
        raise DataFormatError(f"{folder}: no such drive folder")
    pngs, stamps = _scan_paths(folder)
    gps_path, ins_path = folder / "gps" / "gps.csv", folder / "gps" / "ins.csv"
    odo_path = folder / "gt" / "radar_odometry.csv"
    gps = read_gps(gps_path) if gps_path.is_file() else None
    ins = read_ins(ins_path) if ins_path.is_file() else None
    odo = read_radar_odometry(odo_path) if odo_path.is_file() else None
    if gps is None and ins is None:
        raise DataFormatError(f"{folder}: neither gps/gps.csv nor gps/ins.csv: no ground truth")
    crs = ins.crs if ins is not None else gps.crs  # type: ignore[union-attr]
    ext = Path(extrinsics_dir) if extrinsics_dir is not None else folder / "extrinsics"
    T_vehicle_radar = read_extrinsics(ext / "radar.txt") if (ext / "radar.txt").is_file() else np.zeros(3)
    T_vehicle_ins = read_extrinsics(ext / "ins.txt") if (ext / "ins.txt").is_file() else np.zeros(3)
    if (ext / "radar.txt").is_file() and not (ext / "ins.txt").is_file():
        log.warning("%s: radar.txt without ins.txt; taking the INS/GPS at the vehicle origin", ext)
    T_ins_radar = relative(T_vehicle_ins, T_vehicle_radar)

    chain = _integrate(odo) if odo is not None else None
    node = {int(r): j for j, r in enumerate(chain.radar)} if chain is not None else {}
    in_chain = np.array([int(s) in node for s in stamps])
    times = np.empty(stamps.size, np.int64)
    decode = np.ones(stamps.size, bool) if mid_sweep == "azimuth" else ~in_chain
    for i in tqdm(np.flatnonzero(decode), desc="radar mid-sweep times", disable=decode.sum() < 500):
        try:
            times[i] = load_scan(pngs[i]).mid_time_us
        except DataFormatError as exc:
            raise DataFormatError(f"frame {i}: {exc}") from exc
    for i in np.flatnonzero(~decode):
        times[i] = chain.time[node[int(stamps[i])]]  # type: ignore[union-attr]

    if pose_source == "auto":
        pose_source = "ins" if ins is not None else "odometry" if in_chain.all() else "gps"
    meta: dict = {
        "kind": "oxford",
        "folder": str(folder),
        "crs": crs,
        "pose_source": pose_source,
        "mid_sweep": mid_sweep,
        "range_resolution": OXFORD_RANGE_RESOLUTION,
        "T_ins_radar": T_ins_radar.tolist(),
        "extrinsics_dir": str(ext),
    }
    if pose_source == "ins":
        if ins is None:
            raise ConfigError(f"{ins_path}: pose_source='ins' but there is no ins.csv")
        xy = _interp(ins.timestamps, times, ins.xy)
        yaw = _interp(ins.timestamps, times, np.unwrap(ins.yaw)[:, None])[:, 0]
        ll = _interp(ins.timestamps, times, ins.lonlat)
        T_world_ins = np.concatenate([xy, (true_north_grid_angle(ll, crs) - yaw)[:, None]], 1)
        poses = compose(T_world_ins, T_ins_radar)
        meta["ins_not_good"] = int(np.sum(ins.status != "INS_SOLUTION_GOOD"))
        meta["convergence_deg"] = float(np.degrees(np.nanmean(true_north_grid_angle(ll, crs))) - 90.0)
    elif gps is None:
        raise ConfigError(f"{gps_path}: pose_source={pose_source!r} needs gps.csv")
    elif pose_source == "odometry":
        if chain is None or not in_chain.all():
            k = int(np.flatnonzero(~in_chain)[0]) if chain is not None else 0
            raise DataFormatError(f"{odo_path}: frame {k} ({pngs[k].name}) has no radar odometry row")
        nodes = np.array([node[int(s)] for s in stamps])
        poses, rms = _align_chain(chain, nodes, gps, inverse(T_ins_radar), window_s * 1e6)
        finite = rms[np.isfinite(rms)]
        meta.update(
            window_s=window_s,
            alignment_rms_m=float(np.median(finite)) if finite.size else None,
            note="truth = radar odometry aligned to gps.csv: the odometry matches it by construction and "
            "the GNSS fixes are its own source (not an independent check)",
        )
    elif pose_source == "gps":
        cog = np.unwrap(course_over_ground(gps.xy, min_distance=3.0))
        T_world_ins = np.concatenate(
            [_interp(gps.timestamps, times, gps.xy), _interp(gps.timestamps, times, cog[:, None])], 1
        )
        poses = compose(T_world_ins, T_ins_radar)
        meta["note"] = "truth = gps.csv itself: gnss equals the truth's position"
    else:
        raise ConfigError(f"{folder}: unknown pose_source {pose_source!r} (auto, ins, odometry, gps)")
    bad = ~np.isfinite(poses).all(1)
    if bad.any():
        k = int(np.flatnonzero(bad)[0])
        raise DataFormatError(
            f"{folder}: frame {k} ({pngs[k].name}): no ground truth from {pose_source!r} "
            "(outside the GPS/INS time range, or the vehicle never moved 10 m)"
        )

    gnss = _interp(gps.timestamps, times, gps.xy) if gps is not None else np.full((stamps.size, 2), np.nan)
    sigma = (
        _interp(gps.timestamps, times, gps.sigma[:, None])[:, 0] if gps is not None else np.full(stamps.size, np.nan)
    )
    odometry, missing = _frame_odometry(odo, chain, node, stamps)
    if missing:
        log.warning("%s: %d frames have no radar odometry from the previous frame (NaN)", folder, missing)
    meta.update(
        frames=int(stamps.size), odometry_missing=missing, gnss_source=str(gps_path) if gps is not None else None
    )
    return Drive(
        name=folder.name,
        timestamps=times,
        poses=poses,
        gnss=gnss,
        gnss_sigma=sigma,
        odometry=odometry,
        satellite=drive_map(satellite, crs, poses, folder.name, allow_partial_map),
        scan_source=ScanFiles(tuple(pngs), load_scan),
        meta=meta,
    )


def _frame_odometry(
    odo: RadarOdometry | None, chain: _Chain | None, node: dict[int, int], stamps: np.ndarray
) -> tuple[np.ndarray, int]:
    """T_{i-1, i} per frame: the row whose source/destination radar timestamps are the two
    frames' names, else the composition along the chain, else NaN. Row 0 is zero."""
    out = np.full((stamps.size, 3), np.nan)
    out[0] = 0.0
    pairs = [] if odo is None else zip(odo.source_radar, odo.destination_radar, strict=True)
    rows = {(int(s), int(d)): k for k, (s, d) in enumerate(pairs)}
    for i in range(1, stamps.size):
        key = (int(stamps[i]), int(stamps[i - 1]))
        if key in rows:
            out[i] = odo.motion[rows[key]]  # type: ignore[union-attr]
        elif chain is not None and key[0] in node and key[1] in node:
            a, b = node[key[1]], node[key[0]]
            if chain.segment[a] == chain.segment[b]:
                out[i] = relative(chain.poses[a], chain.poses[b])
    return out, int((~np.isfinite(out).all(1)).sum())
