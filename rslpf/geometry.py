"""Batched SE(2) geometry and the pixel conventions of rslpf (``docs/design.md``, "Conventions").

Poses are float arrays of shape (..., 3) = (x, y, theta): metres and radians, world frame
x east, y north, theta counter-clockwise from east. Transforms are named by their frames,
``T_world_vehicle`` maps vehicle-frame points into the world.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np

from .errors import ShapeError

__all__ = [
    "wrap_angle",
    "se2_exp",
    "se2_log",
    "as_poses",
    "compose",
    "inverse",
    "relative",
    "transform_points",
    "rotation_matrix",
    "vehicle_frame_errors",
    "RasterGeoref",
    "crop_pixel_from_world",
    "crop_world_from_pixel",
    "radar_pixel_from_vehicle",
    "vehicle_from_radar_pixel",
    "image_centre",
    "north_up_rotation_deg",
    "ring_offsets",
]


def ring_offsets(count: int, radius_m: float) -> np.ndarray:
    """(count, 2) offsets (m, east/north) evenly on a circle of ``radius_m``, the first due east."""
    angles = 2.0 * np.pi * np.arange(count) / max(count, 1)
    return radius_m * np.column_stack([np.cos(angles), np.sin(angles)])


def wrap_angle(angle: Any) -> Any:
    """Wrap angles (radians) into (-pi, pi]: numpy arrays and floats (returns float64 arrays),
    or torch tensors (returns a tensor of the same dtype and device)."""
    if hasattr(angle, "remainder"):  # a torch tensor: no torch import for numpy users
        return math.pi - (math.pi - angle).remainder(2.0 * math.pi)
    a = np.asarray(angle, dtype=np.float64)
    wrapped = np.mod(a + np.pi, 2.0 * np.pi) - np.pi
    # mod maps +pi to -pi; the convention keeps +pi and excludes -pi.
    return np.where(wrapped <= -np.pi, wrapped + 2.0 * np.pi, wrapped)


def as_poses(poses: np.ndarray, name: str = "poses") -> np.ndarray:
    """Return ``poses`` as float64 of shape (..., 3), raising ShapeError otherwise."""
    p = np.asarray(poses, dtype=np.float64)
    if p.ndim == 0 or p.shape[-1] != 3:
        raise ShapeError(f"{name}: expected shape (..., 3) = (x, y, theta), got {p.shape}")
    return p


def rotation_matrix(theta: np.ndarray | float) -> np.ndarray:
    """2x2 rotation matrices R(theta) of shape (..., 2, 2), counter-clockwise."""
    t = np.asarray(theta, dtype=np.float64)
    c, s = np.cos(t), np.sin(t)
    return np.stack([np.stack([c, -s], -1), np.stack([s, c], -1)], -2)


def compose(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """SE(2) product a * b (apply b in a's frame); broadcasts over leading axes."""
    a, b = as_poses(a, "a"), as_poses(b, "b")
    c, s = np.cos(a[..., 2]), np.sin(a[..., 2])
    x = a[..., 0] + c * b[..., 0] - s * b[..., 1]
    y = a[..., 1] + s * b[..., 0] + c * b[..., 1]
    return np.stack([x, y, wrap_angle(a[..., 2] + b[..., 2])], -1)


def inverse(a: np.ndarray) -> np.ndarray:
    """SE(2) inverse of poses (..., 3)."""
    a = as_poses(a, "a")
    c, s = np.cos(a[..., 2]), np.sin(a[..., 2])
    x = -c * a[..., 0] - s * a[..., 1]
    y = s * a[..., 0] - c * a[..., 1]
    return np.stack([x, y, wrap_angle(-a[..., 2])], -1)


def relative(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """The pose of b in a's frame, inverse(a) * b (e.g. odometry from frame a to frame b)."""
    return compose(inverse(a), b)


def transform_points(T: np.ndarray, points: np.ndarray) -> np.ndarray:
    """Map points (..., 2) from T's child frame into its parent frame: R p + t."""
    T = as_poses(T, "T")
    p = np.asarray(points, dtype=np.float64)
    if p.shape[-1] != 2:
        raise ShapeError(f"points: expected shape (..., 2), got {p.shape}")
    c, s = np.cos(T[..., 2]), np.sin(T[..., 2])
    x = T[..., 0] + c * p[..., 0] - s * p[..., 1]
    y = T[..., 1] + s * p[..., 0] + c * p[..., 1]
    return np.stack([x, y], -1)


def vehicle_frame_errors(estimate: np.ndarray, truth: np.ndarray) -> np.ndarray:
    """Errors (e_x, e_y, e_theta) of shape (..., 3) in the true vehicle frame.

    (e_x, e_y) = R(theta_g)^T (p_xy - g_xy) in metres (longitudinal, lateral) and
    e_theta = wrap(p_theta - g_theta) in radians.
    """
    p, g = as_poses(estimate, "estimate"), as_poses(truth, "truth")
    dx, dy = p[..., 0] - g[..., 0], p[..., 1] - g[..., 1]
    c, s = np.cos(g[..., 2]), np.sin(g[..., 2])
    return np.stack([c * dx + s * dy, -s * dx + c * dy, wrap_angle(p[..., 2] - g[..., 2])], -1)


def image_centre(n: int) -> float:
    """The centre (row or col) of an n-pixel axis: (n - 1) / 2, between pixels for even n."""
    return (n - 1) / 2.0


@dataclass(frozen=True)
class RasterGeoref:
    """A north-up raster's placement in the world (pixel-is-area).

    ``x_left`` and ``y_top`` are the world coordinates (metres) of the outer corner of
    pixel (0, 0); ``resolution`` is metres per pixel. Pixel (row, col) covers
    [x_left + col * res, x_left + (col + 1) * res] and its centre has integer indices.
    """

    x_left: float
    y_top: float
    resolution: float
    height: int
    width: int

    def pixel_from_world(self, xy: np.ndarray) -> np.ndarray:
        """(row, col) float pixel coordinates (..., 2) of world points (..., 2)."""
        xy = np.asarray(xy, dtype=np.float64)
        col = (xy[..., 0] - self.x_left) / self.resolution - 0.5
        row = (self.y_top - xy[..., 1]) / self.resolution - 0.5
        return np.stack([row, col], -1)

    def world_from_pixel(self, rc: np.ndarray) -> np.ndarray:
        """World points (..., 2) of float pixel coordinates (row, col) (..., 2)."""
        rc = np.asarray(rc, dtype=np.float64)
        x = self.x_left + (rc[..., 1] + 0.5) * self.resolution
        y = self.y_top - (rc[..., 0] + 0.5) * self.resolution
        return np.stack([x, y], -1)

    @property
    def bounds(self) -> tuple[float, float, float, float]:
        """(x_min, y_min, x_max, y_max) in metres."""
        return (
            self.x_left,
            self.y_top - self.height * self.resolution,
            self.x_left + self.width * self.resolution,
            self.y_top,
        )


def crop_pixel_from_world(xy: np.ndarray, centre_xy: np.ndarray, n: int, resolution: float) -> np.ndarray:
    """(row, col) in an n x n north-up crop centred on ``centre_xy`` of world points (..., 2).

    col = (x - x_c) / res + c, row = -(y - y_c) / res + c, with c = (n - 1) / 2.
    """
    xy, centre = np.asarray(xy, dtype=np.float64), np.asarray(centre_xy, dtype=np.float64)
    c = image_centre(n)
    col = (xy[..., 0] - centre[..., 0]) / resolution + c
    row = -(xy[..., 1] - centre[..., 1]) / resolution + c
    return np.stack([row, col], -1)


def crop_world_from_pixel(rc: np.ndarray, centre_xy: np.ndarray, n: int, resolution: float) -> np.ndarray:
    """World points (..., 2) of (row, col) pixels in an n x n north-up crop (inverse of above)."""
    rc, centre = np.asarray(rc, dtype=np.float64), np.asarray(centre_xy, dtype=np.float64)
    c = image_centre(n)
    x = centre[..., 0] + (rc[..., 1] - c) * resolution
    y = centre[..., 1] - (rc[..., 0] - c) * resolution
    return np.stack([x, y], -1)


def radar_pixel_from_vehicle(xy: np.ndarray, n: int, resolution: float) -> np.ndarray:
    """(row, col) in an n x n radar Cartesian image (forward up, right to the right).

    Vehicle frame x forward, y left: col = -y / res + c, row = -x / res + c.
    """
    xy = np.asarray(xy, dtype=np.float64)
    c = image_centre(n)
    return np.stack([-xy[..., 0] / resolution + c, -xy[..., 1] / resolution + c], -1)


def vehicle_from_radar_pixel(rc: np.ndarray, n: int, resolution: float) -> np.ndarray:
    """Vehicle-frame points (..., 2) of (row, col) pixels of a radar Cartesian image."""
    rc = np.asarray(rc, dtype=np.float64)
    c = image_centre(n)
    return np.stack([-(rc[..., 0] - c) * resolution, -(rc[..., 1] - c) * resolution], -1)


def north_up_rotation_deg(theta: np.ndarray | float) -> np.ndarray:
    """Counter-clockwise rotation (degrees, as the image is seen) that turns a forward-up
    radar image north-up for a vehicle of heading ``theta`` (radians): theta - pi/2.

    This is the ``angle`` of ``cv2.getRotationMatrix2D`` about the image centre.
    """
    return np.degrees(np.asarray(theta, dtype=np.float64) - np.pi / 2.0)


def _se2_v_terms(theta: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(sin t / t, (1 - cos t) / t), with their series near t = 0."""
    small = np.abs(theta) < 1e-6
    t = np.where(small, 1.0, theta)
    a = np.where(small, 1.0 - theta**2 / 6.0, np.sin(t) / t)
    b = np.where(small, theta / 2.0 - theta**3 / 24.0, (1.0 - np.cos(t)) / t)
    return a, b


def se2_exp(twist: np.ndarray) -> np.ndarray:
    """Poses (..., 3) = exp of body twists (..., 3) = (vx dt, vy dt, omega dt) (m, m, rad)."""
    w = np.asarray(twist, dtype=np.float64)
    a, b = _se2_v_terms(w[..., 2])
    x = a * w[..., 0] - b * w[..., 1]
    y = b * w[..., 0] + a * w[..., 1]
    return np.stack([x, y, w[..., 2]], -1)


def se2_log(pose: np.ndarray) -> np.ndarray:
    """Body twists (..., 3) whose exponential is ``pose`` (..., 3), |theta| < pi."""
    p = np.asarray(pose, dtype=np.float64)
    a, b = _se2_v_terms(p[..., 2])
    det = a * a + b * b
    vx = (a * p[..., 0] + b * p[..., 1]) / det
    vy = (-b * p[..., 0] + a * p[..., 1]) / det
    return np.stack([vx, vy, p[..., 2]], -1)
