"""Drive: a 4 Hz sequence of radar frames with ground truth, GNSS and odometry.

Poses, GNSS and odometry are whole-drive arrays (cheap); scans are produced on demand by a
``ScanSource`` (simulated lazily and deterministically, or read from disk).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np

from ..errors import DataFormatError, ShapeError
from ..geometry import as_poses, wrap_angle
from ..maps.satellite import SatelliteMap
from ..radar.motion import velocity_from_odometry
from ..radar.scan import RadarScan

__all__ = ["Drive", "ScanSource", "course_over_ground", "frame_velocity"]

#: A function returning the polar scan of frame i.
ScanSource = Callable[[int], RadarScan]


def course_over_ground(
    xy: np.ndarray, min_distance: float = 10.0, max_half_window: int = 24, travelled: np.ndarray | None = None
) -> np.ndarray:
    """Heading (rad) of a track (F, 2) from the displacement between fixes around each frame.

    For frame i the pair (i - k, i + k) with the smallest k whose fixes lie at least
    ``min_distance`` metres apart gives the course (noise of a metre in the fixes then moves
    it by about 10 degrees at most); within ``max_half_window`` frames. With ``travelled``
    (F,), the distance driven so far by odometry (m), a pair also needs the vehicle to have
    driven at least half its displacement, so that a GNSS jump while standing still does not
    become a course. Where none qualifies (standing still, an outage) the previous course is
    held; frames before the first known course take it. NaN where the whole track never moves.
    """
    xy = np.asarray(xy, dtype=np.float64)
    n = xy.shape[0]
    raw = np.full(n, np.nan)
    for k in range(1, max_half_window + 1):
        todo = np.flatnonzero(np.isnan(raw))
        if todo.size == 0:
            break
        a, b = np.clip(todo - k, 0, n - 1), np.clip(todo + k, 0, n - 1)
        d = xy[b] - xy[a]
        dist = np.hypot(d[:, 0], d[:, 1])
        ok = np.isfinite(d).all(1) & (dist >= min_distance)
        if travelled is not None:
            ok &= travelled[b] - travelled[a] >= 0.5 * dist
        raw[todo[ok]] = np.arctan2(d[ok, 1], d[ok, 0])
    out = np.full(n, np.nan)
    last = np.nan
    for i in range(n):
        if np.isfinite(raw[i]):
            last = raw[i]
        out[i] = last
    first = np.flatnonzero(np.isfinite(out))
    if first.size:
        out[: first[0]] = out[first[0]]
    return out


@dataclass
class Drive:
    """A drive of F frames.

    Attributes:
        name: e.g. "robotcar_01", "urban:17" or a folder path.
        timestamps: (F,) int64 UNIX microseconds of each scan's middle.
        poses: (F, 3) ground-truth pose (x, y, theta) of the radar, world frame (m, rad).
        gnss: (F, 2) GNSS fix (x, y) m in the world frame, NaN during outages.
        gnss_sigma: (F,) reported 1-sigma horizontal accuracy (m), NaN during outages.
        odometry: (F, 3) relative pose from frame i-1 to frame i in frame i-1's vehicle frame
            (radar-odometry-like, noisy); row 0 is zero.
        satellite: the drive's overhead map (None for a real drive without imagery).
        scan_source: returns frame i's polar scan (lazy).
        meta: provenance: kind, seed, simulator version, length, ...
    """

    name: str
    timestamps: np.ndarray
    poses: np.ndarray
    gnss: np.ndarray
    gnss_sigma: np.ndarray
    odometry: np.ndarray
    satellite: SatelliteMap | None
    scan_source: ScanSource | None = field(default=None, repr=False)
    meta: dict = field(default_factory=dict)

    def __post_init__(self) -> None:
        f = int(np.asarray(self.timestamps).shape[0])
        self.timestamps = np.asarray(self.timestamps, dtype=np.int64)
        self.poses = as_poses(self.poses, f"{self.name}: poses")
        self.odometry = as_poses(self.odometry, f"{self.name}: odometry")
        self.gnss = np.asarray(self.gnss, dtype=np.float64)
        self.gnss_sigma = np.asarray(self.gnss_sigma, dtype=np.float64)
        for label, arr, shape in (
            ("poses", self.poses, (f, 3)),
            ("gnss", self.gnss, (f, 2)),
            ("gnss_sigma", self.gnss_sigma, (f,)),
            ("odometry", self.odometry, (f, 3)),
        ):
            if arr.shape != shape:
                raise ShapeError(f"{self.name}: {label} has shape {arr.shape}, expected {shape}")
        if f > 1 and np.any(np.diff(self.timestamps) <= 0):
            bad = int(np.flatnonzero(np.diff(self.timestamps) <= 0)[0]) + 1
            raise DataFormatError(f"{self.name}: timestamps out of order at frame {bad}")
        if not np.all(np.isfinite(self.poses)):
            bad = int(np.flatnonzero(~np.isfinite(self.poses).all(1))[0])
            raise DataFormatError(f"{self.name}: ground-truth pose of frame {bad} is not finite")
        self.poses[:, 2] = wrap_angle(self.poses[:, 2])

    def __len__(self) -> int:
        return int(self.timestamps.shape[0])

    def scan(self, i: int) -> RadarScan:
        """The polar radar scan of frame ``i``."""
        if self.scan_source is None:
            raise DataFormatError(f"{self.name}: this drive carries no radar scans")
        if not 0 <= i < len(self):
            raise IndexError(f"{self.name}: frame {i} out of range (0..{len(self) - 1})")
        return self.scan_source(i)

    @property
    def length_m(self) -> float:
        """Distance travelled along the ground truth (m)."""
        d = np.diff(self.poses[:, :2], axis=0)
        return float(np.hypot(d[:, 0], d[:, 1]).sum())

    @property
    def duration_s(self) -> float:
        return float((self.timestamps[-1] - self.timestamps[0]) * 1e-6) if len(self) > 1 else 0.0

    def gnss_course(self) -> np.ndarray:
        """Course over ground (rad) from the GNSS track, checked against the distance odometry
        says was driven (frames without odometry count as standing still): the heading GNSS
        alone provides."""
        step = np.hypot(self.odometry[:, 0], self.odometry[:, 1])
        travelled = np.cumsum(np.nan_to_num(step, nan=0.0))
        return course_over_ground(self.gnss, travelled=travelled if np.isfinite(step).any() else None)


def frame_velocity(drive: Drive, i: int) -> np.ndarray | None:
    """Body velocity (vx, vy, omega) at frame i from the drive's odometry, for de-skewing."""
    if len(drive) < 2:
        return None
    j = max(i, 1)
    dt = (drive.timestamps[j] - drive.timestamps[j - 1]) * 1e-6
    return velocity_from_odometry(drive.odometry[j], dt)
