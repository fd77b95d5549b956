"""A small world of three point landmarks, its map and scans, shared by the pair, run, show and
benchmark tests. Not collected by pytest (no test_ prefix)."""

from __future__ import annotations

import numpy as np

from rslpf.data.drive import Drive
from rslpf.geometry import RasterGeoref, inverse, transform_points
from rslpf.maps.satellite import SatelliteMap
from rslpf.radar.scan import RadarScan

__all__ = ["LANDMARKS", "landmark_scan", "landmark_map", "landmark_drive"]

LANDMARKS = np.array([[530.25, 511.75], [470.25, 540.25], [505.25, 460.25]])


def landmark_scan(pose: np.ndarray, bins: int = 1200, res: float = 0.1) -> RadarScan:
    """A scan seeing a bright blob at each landmark, from a radar at ``pose``."""
    a_n = 400
    az = np.arange(a_n) * 2 * np.pi / a_n
    power = np.zeros((a_n, bins), np.float32)
    local = transform_points(inverse(pose), LANDMARKS)
    for (x, y), w in zip(local, (1.0, 0.7, 0.4), strict=True):
        phi, r = np.mod(np.arctan2(-y, x), 2 * np.pi), np.hypot(x, y)
        a, b = int(round(phi / (2 * np.pi / a_n))), int(round(r / res))
        rows = np.arange(a - 3, a + 4) % a_n
        power[rows, b - 15 : b + 16] = w
    return RadarScan(np.arange(a_n, dtype=np.int64), az, np.ones(a_n, bool), power, res, res / 2)


def landmark_map() -> SatelliteMap:
    g = RasterGeoref(x_left=300.0, y_top=700.0, resolution=0.5, height=800, width=800)
    img = np.zeros((g.height, g.width, 3), np.float32)
    for (x, y), w in zip(LANDMARKS, (1.0, 0.7, 0.4), strict=True):
        r, c = np.round(g.pixel_from_world(np.array([x, y]))).astype(int)
        img[r - 3 : r + 4, c - 3 : c + 4] = w
    return SatelliteMap(img, g, source="landmarks")


def landmark_drive() -> Drive:
    poses = np.array([[500.0, 500.0, 0.7], [502.0, 501.0, 0.75]])
    return Drive(
        name="landmarks",
        timestamps=np.array([0, 250_000]),
        poses=poses,
        gnss=poses[:, :2],
        gnss_sigma=np.ones(2),
        odometry=np.zeros((2, 3)),
        satellite=landmark_map(),
        scan_source=lambda i: landmark_scan(poses[i]),
    )
