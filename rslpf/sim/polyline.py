"""Polyline and polygon helpers of the world generators (metres, x east, y north)."""

from __future__ import annotations

import math

import numpy as np

__all__ = [
    "cumulative_length",
    "polyline_length",
    "resample_polyline",
    "polyline_normals",
    "offset_polyline",
    "point_beside",
    "strip_polygon",
    "buffer_polyline",
    "signed_area",
    "ensure_ccw",
    "rectangle",
    "clip_polygon_to_box",
    "points_in_polygon",
]


def cumulative_length(p: np.ndarray) -> np.ndarray:
    """Arc length (K,) in metres at each vertex of a polyline (K, 2)."""
    d = np.linalg.norm(np.diff(p, axis=0), axis=1)
    return np.concatenate([[0.0], np.cumsum(d)])


def polyline_length(p: np.ndarray) -> float:
    """Length of a polyline (K, 2) in metres."""
    return float(np.sum(np.linalg.norm(np.diff(p, axis=0), axis=1)))


def resample_polyline(p: np.ndarray, step: float) -> np.ndarray:
    """The polyline resampled at (about) uniform arc-length ``step`` metres, ends kept."""
    s = cumulative_length(p)
    n = max(1, int(math.ceil(s[-1] / step)))
    t = np.linspace(0.0, s[-1], n + 1)
    return np.stack([np.interp(t, s, p[:, 0]), np.interp(t, s, p[:, 1])], -1)


def polyline_normals(p: np.ndarray) -> np.ndarray:
    """Unit left normals (K, 2) of a polyline (K, 2) (central-difference tangents)."""
    t = np.gradient(p, axis=0)
    t /= np.maximum(np.linalg.norm(t, axis=1, keepdims=True), 1e-12)
    return np.stack([-t[:, 1], t[:, 0]], -1)


def offset_polyline(p: np.ndarray, d: float | np.ndarray) -> np.ndarray:
    """The polyline moved ``d`` metres to its left (negative: right)."""
    return p + np.asarray(d, dtype=np.float64)[..., None] * polyline_normals(p)


def point_beside(p: np.ndarray, s: np.ndarray, normals: np.ndarray, at_s: np.ndarray, lateral: float) -> np.ndarray:
    """Points (M, 2) at arc lengths ``at_s`` (M,) m along a polyline ``p`` (K, 2) whose vertices
    have arc lengths ``s`` (K,) and unit left normals ``normals`` (K, 2), moved ``lateral`` m to
    the left (negative: right); position and normal interpolated linearly between vertices."""
    xy = np.stack([np.interp(at_s, s, p[:, 0]), np.interp(at_s, s, p[:, 1])], -1)
    return xy + lateral * np.stack([np.interp(at_s, s, normals[:, 0]), np.interp(at_s, s, normals[:, 1])], -1)


def strip_polygon(p: np.ndarray, d_from: float, d_to: float) -> np.ndarray:
    """Polygon (CCW) between the left offsets ``d_from`` and ``d_to`` of a polyline."""
    a, b = offset_polyline(p, d_from), offset_polyline(p, d_to)
    return ensure_ccw(np.concatenate([a, b[::-1]], 0))


def buffer_polyline(p: np.ndarray, half_width: float) -> np.ndarray:
    """Polygon (CCW) covering ``half_width`` metres either side of a polyline (flat ends)."""
    return strip_polygon(p, -half_width, half_width)


def signed_area(poly: np.ndarray) -> float:
    x, y = poly[:, 0], poly[:, 1]
    return 0.5 * float(np.dot(x, np.roll(y, -1)) - np.dot(y, np.roll(x, -1)))


def ensure_ccw(poly: np.ndarray) -> np.ndarray:
    """The polygon with counter-clockwise vertex order."""
    return poly[::-1].copy() if signed_area(poly) < 0 else poly


def rectangle(origin: np.ndarray, along: np.ndarray, length: float, depth: float) -> np.ndarray:
    """CCW rectangle with one corner at ``origin``, ``length`` m along the unit vector
    ``along`` and ``depth`` m along its left perpendicular."""
    u = np.asarray(along, dtype=np.float64)
    n = np.array([-u[1], u[0]])
    o = np.asarray(origin, dtype=np.float64)
    return np.stack([o, o + length * u, o + length * u + depth * n, o + depth * n])


def clip_polygon_to_box(poly: np.ndarray, bounds: tuple[float, float, float, float]) -> np.ndarray:
    """Sutherland-Hodgman clip of a polygon (K, 2) to the box (x0, y0, x1, y1); may be empty."""
    x0, y0, x1, y1 = bounds
    out = np.asarray(poly, dtype=np.float64)
    for axis, value, keep_greater in ((0, x0, True), (0, x1, False), (1, y0, True), (1, y1, False)):
        if len(out) == 0:
            break
        inside = out[:, axis] >= value if keep_greater else out[:, axis] <= value
        if inside.all():
            continue
        pts: list[np.ndarray] = []
        nxt = np.roll(out, -1, axis=0)
        nxt_in = np.roll(inside, -1)
        for a, b, ia, ib in zip(out, nxt, inside, nxt_in, strict=True):
            if ia:
                pts.append(a)
            if ia != ib:
                t = (value - a[axis]) / (b[axis] - a[axis])
                pts.append(a + t * (b - a))
        out = np.array(pts) if pts else np.zeros((0, 2))
    return out


def points_in_polygon(xy: np.ndarray, poly: np.ndarray) -> np.ndarray:
    """Whether points (N, 2) lie inside a simple polygon (K, 2) (even-odd rule)."""
    xy = np.asarray(xy, dtype=np.float64).reshape(-1, 2)
    x, y = xy[:, 0:1], xy[:, 1:2]
    a, b = poly, np.roll(poly, -1, axis=0)
    crosses = (a[None, :, 1] > y) != (b[None, :, 1] > y)
    with np.errstate(divide="ignore", invalid="ignore"):
        xi = a[None, :, 0] + (y - a[None, :, 1]) * (b[None, :, 0] - a[None, :, 0]) / (b[None, :, 1] - a[None, :, 1])
    return (np.count_nonzero(crosses & (x < xi), axis=1) % 2) == 1
