"""What already occupies the ground while a world is generated, for placement checks."""

from __future__ import annotations

import math

import cv2
import numpy as np

from .polyline import cumulative_length, polyline_length, resample_polyline

__all__ = ["Occupancy"]


class Occupancy:
    """A bit-mask raster of what already occupies the ground, for placement checks.

    Bits: ROAD (carriageway + pavement + margin), LOT (a plot taken by a house, its garden, a
    field yard, ...), BUILDING. Anything outside ``bounds`` counts as occupied.
    """

    ROAD, LOT, BUILDING = 1, 2, 4

    def __init__(self, bounds: tuple[float, float, float, float], resolution: float = 0.5):
        self.x0, self.y0, self.x1, self.y1 = (float(v) for v in bounds)
        x1, y1 = self.x1, self.y1
        self.res = float(resolution)
        self.width = int(math.ceil((x1 - self.x0) / self.res))
        self.height = int(math.ceil((y1 - self.y0) / self.res))
        self.grid = np.zeros((self.height, self.width), dtype=np.uint8)

    def _px(self, xy: np.ndarray) -> np.ndarray:
        return (np.asarray(xy, dtype=np.float64) - (self.x0, self.y0)) / self.res - 0.5

    def _roi(self, px: np.ndarray, pad: float) -> tuple[int, int, int, int] | None:
        c0, r0 = np.floor(px.min(axis=0) - pad).astype(int)
        c1, r1 = np.ceil(px.max(axis=0) + pad).astype(int) + 1
        if c0 < 0 or r0 < 0 or c1 > self.width or r1 > self.height:
            return None
        return int(c0), int(r0), int(c1), int(r1)

    def _mask(self, polys: list[np.ndarray], roi: tuple[int, int, int, int]) -> np.ndarray:
        c0, r0, c1, r1 = roi
        m = np.zeros((r1 - r0, c1 - c0), dtype=np.uint8)
        pts = [np.round((p - (c0, r0)) * 8).astype(np.int32) for p in polys]
        cv2.fillPoly(m, pts, 1, lineType=cv2.LINE_8, shift=3)
        return m

    def polygon_is_free(self, poly: np.ndarray, bits: int) -> bool:
        """True if no cell under the polygon (world metres) has any of ``bits`` set."""
        px = self._px(poly)
        roi = self._roi(px, 1.0)
        if roi is None:
            return False
        c0, r0, c1, r1 = roi
        m = self._mask([px], roi)
        return not bool(np.any(self.grid[r0:r1, c0:c1][m > 0] & bits))

    def stamp_polygon(self, poly: np.ndarray, bit: int) -> None:
        """Set ``bit`` under a polygon (world metres); the part outside the raster is ignored."""
        px = self._px(poly)
        c0, r0 = np.maximum(np.floor(px.min(axis=0) - 1).astype(int), 0)
        c1 = min(int(np.ceil(px[:, 0].max())) + 2, self.width)
        r1 = min(int(np.ceil(px[:, 1].max())) + 2, self.height)
        if c1 <= c0 or r1 <= r0:
            return
        m = self._mask([px], (int(c0), int(r0), c1, r1))
        self.grid[r0:r1, c0:c1] |= m * np.uint8(bit)

    def stamp_polyline(self, p: np.ndarray, half_width: float, bit: int) -> None:
        """Set ``bit`` within ``half_width`` metres of a polyline (round joins)."""
        px = self._px(p)
        pad = half_width / self.res + 2
        c0, r0 = np.maximum(np.floor(px.min(axis=0) - pad).astype(int), 0)
        c1 = min(int(np.ceil(px[:, 0].max() + pad)) + 1, self.width)
        r1 = min(int(np.ceil(px[:, 1].max() + pad)) + 1, self.height)
        if c1 <= c0 or r1 <= r0:
            return
        layer = np.zeros((r1 - r0, c1 - c0), dtype=np.uint8)
        pts = np.round((px - (c0, r0)) * 8).astype(np.int32)
        thickness = max(1, int(round(2 * half_width / self.res)))
        cv2.polylines(layer, [pts], False, 1, thickness=thickness, lineType=cv2.LINE_8, shift=3)
        self.grid[r0:r1, c0:c1] |= layer * np.uint8(bit)

    def points_free(self, xy: np.ndarray, bits: int) -> np.ndarray:
        """Per point (N, 2): inside the raster and none of ``bits`` set in its cell."""
        xy = np.asarray(xy, dtype=np.float64).reshape(-1, 2)
        px = np.round(self._px(xy)).astype(int)
        inside = (px[:, 0] >= 0) & (px[:, 1] >= 0) & (px[:, 0] < self.width) & (px[:, 1] < self.height)
        inside &= (xy[:, 0] >= self.x0) & (xy[:, 0] <= self.x1) & (xy[:, 1] >= self.y0) & (xy[:, 1] <= self.y1)
        free = np.zeros(len(px), dtype=bool)
        cells = self.grid[px[inside, 1], px[inside, 0]]
        free[inside] = (cells & bits) == 0
        return free

    def split_free(self, p: np.ndarray, bits: int, step: float = 1.0, min_len: float = 3.0) -> list[np.ndarray]:
        """The parts of a polyline whose samples (every ``step`` m) are free of ``bits``;
        each part keeps the polyline's own vertices between its two cut points."""
        q = resample_polyline(p, step)
        free = self.points_free(q, bits)
        if free.all():
            return [np.asarray(p, dtype=np.float64)] if polyline_length(p) >= min_len else []
        s_q, s_p = cumulative_length(q), cumulative_length(p)
        out, start = [], None
        for i, f in enumerate(np.append(free, False)):
            if f and start is None:
                start = i
            elif not f and start is not None:
                a, b = s_q[start], s_q[i - 1]
                if b - a >= min_len:
                    inner = p[(s_p > a + 1e-6) & (s_p < b - 1e-6)]
                    out.append(np.concatenate([q[start : start + 1], inner, q[i - 1 : i]]))
                start = None
        return out
