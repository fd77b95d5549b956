"""MapRaster: a georeferenced, north-up raster and its crops, the one map interface.

Crops are always north-up and centred on a world point: col = (x - x_c) / res + c,
row = -(y - y_c) / res + c, c = (N - 1) / 2. A raster much finer than the crop is area-averaged
first (anti-aliasing); a crop that leaves the map raises OutsideMapError unless partial crops
are allowed.
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace
from typing import ClassVar

import cv2
import numpy as np

from ..errors import OutsideMapError, ShapeError
from ..geometry import RasterGeoref, crop_world_from_pixel, image_centre

__all__ = ["MapRaster", "MapCrop"]


@dataclass(frozen=True)
class MapCrop:
    """A north-up crop: ``image`` (C, N, N) float32 in [0, 1] at ``resolution`` m/px,
    centred on the world point ``centre`` (metres, east/north)."""

    image: np.ndarray
    resolution: float
    centre: tuple[float, float]

    @property
    def size(self) -> int:
        return int(self.image.shape[-1])


@dataclass
class MapRaster:
    """A georeferenced north-up raster: ``image`` (H, W, C) float32 in [0, 1] placed by
    ``georef``. The one map interface of rslpf: overhead imagery (``SatelliteMap``) and maps
    rendered from OpenStreetMap vectors (``rslpf.maps.osm.OsmMap``) are both MapRasters, so
    the sensor model, the estimators and the command lines take either.

    ``crs`` names the world frame the georeference is in (e.g. "EPSG:32630" or "local").
    ``source`` names where it came from, for error messages. ``meta`` holds what the
    producer knows about the map (e.g. a simulated map's true georeferencing error).
    ``kind`` says what the channels are ("imagery", "osm"): weights are trained for one kind.
    """

    kind: ClassVar[str] = "raster"

    image: np.ndarray
    georef: RasterGeoref
    crs: str = "local"
    source: str = "in-memory"
    meta: dict = field(default_factory=dict, compare=False)
    _pyramid: dict[float, tuple[np.ndarray, RasterGeoref]] = field(default_factory=dict, repr=False, compare=False)

    def __post_init__(self) -> None:
        if self.image.ndim == 2:
            self.image = self.image[..., None]
        if self.image.ndim != 3 or self.image.shape[:2] != (self.georef.height, self.georef.width):
            raise ShapeError(
                f"{self.source}: image shape {self.image.shape} does not match the georeference "
                f"({self.georef.height} x {self.georef.width})"
            )
        if self.image.dtype != np.float32:
            raise ShapeError(f"{self.source}: image must be float32 in [0, 1], got {self.image.dtype}")

    @property
    def resolution(self) -> float:
        return self.georef.resolution

    @property
    def bounds(self) -> tuple[float, float, float, float]:
        """(x_min, y_min, x_max, y_max) in metres."""
        return self.georef.bounds

    @property
    def channels(self) -> int:
        return int(self.image.shape[2])

    @property
    def channel_names(self) -> tuple[str, ...]:
        """What each channel holds (imagery: its bands; OSM: the rendered feature classes)."""
        return tuple(f"band{i}" for i in range(self.channels))

    def contains(self, xy: np.ndarray, margin: float = 0.0) -> np.ndarray:
        """Whether world points (..., 2) lie at least ``margin`` metres inside the map."""
        xy = np.asarray(xy, dtype=np.float64)
        x0, y0, x1, y1 = self.bounds
        return (
            (xy[..., 0] >= x0 + margin)
            & (xy[..., 0] <= x1 - margin)
            & (xy[..., 1] >= y0 + margin)
            & (xy[..., 1] <= y1 - margin)
        )

    def shifted(self, dx: float, dy: float) -> MapRaster:
        """The same map placed ``(dx, dy)`` metres east/north of where it belongs (a map of the
        wrong place, for controls): its content then shows the world ``(dx, dy)`` away."""
        g = self.georef
        moved = RasterGeoref(g.x_left + dx, g.y_top + dy, g.resolution, g.height, g.width)
        meta = dict(self.meta, shifted_m=[float(dx), float(dy)])
        return replace(self, georef=moved, source=f"{self.source} shifted by ({dx:g}, {dy:g}) m", meta=meta,
                       _pyramid={})  # fmt: skip

    def preview(self, image: np.ndarray | None = None) -> np.ndarray:
        """The map (or a crop (C, N, N) of it) as an RGB (or grey) picture (H, W[, 3]) in [0, 1]."""
        img = np.asarray(self.image if image is None else image)
        if img.ndim == 3 and img.shape[0] in (1, 3) and img.shape[2] not in (1, 3):
            img = img.transpose(1, 2, 0)
        if img.ndim == 3 and img.shape[2] == 1:
            img = img[..., 0]
        return np.clip(img[..., :3] if img.ndim == 3 else img, 0, 1)

    def check_covers(self, xy: np.ndarray, what: str, margin: float = 0.0, allow_partial: bool = False) -> np.ndarray:
        """Which world points (N, 2) (e.g. a drive's poses) lie ``margin`` metres inside the
        map. Raises OutsideMapError naming the map, its extent and the points' extent when
        none does, or (without ``allow_partial``) when some do not."""
        xy = np.asarray(xy, dtype=np.float64).reshape(-1, 2)
        finite = np.isfinite(xy).all(1)
        inside = np.zeros(len(xy), bool)
        inside[finite] = self.contains(xy[finite], margin)
        if inside[finite].all() and finite.any():
            return inside
        if finite.any() and (allow_partial and inside.any()):
            return inside
        x0, y0, x1, y1 = self.bounds
        lo, hi = (xy[finite].min(0), xy[finite].max(0)) if finite.any() else (np.full(2, np.nan),) * 2
        share = f"{int(inside.sum())} of {int(finite.sum())}"
        raise OutsideMapError(
            f"{self.source} covers [{x0:.1f}, {x1:.1f}] x [{y0:.1f}, {y1:.1f}] m ({self.crs}) but {what} spans "
            f"[{lo[0]:.1f}, {hi[0]:.1f}] x [{lo[1]:.1f}, {hi[1]:.1f}] m: {share} points lie "
            f"{margin:g} m inside it" + ("" if allow_partial else " (allow a partial map to skip the others)")
        )

    def _at_resolution(self, resolution: float) -> tuple[np.ndarray, RasterGeoref]:
        """The image area-averaged to about ``resolution`` when it is much finer (anti-aliasing)."""
        factor = resolution / self.resolution
        if factor < 1.5:
            return self.image, self.georef
        key = round(float(resolution), 6)
        if key not in self._pyramid:
            g = self.georef
            w, h = max(1, round(g.width / factor)), max(1, round(g.height / factor))
            small = cv2.resize(self.image, (w, h), interpolation=cv2.INTER_AREA)
            if small.ndim == 2:
                small = small[..., None]
            res = g.width * g.resolution / w
            self._pyramid[key] = (small, RasterGeoref(g.x_left, g.y_top, res, h, w))
        return self._pyramid[key]

    def crop(
        self,
        centre_xy: tuple[float, float] | np.ndarray,
        size: int,
        resolution: float | None = None,
        allow_partial: bool = False,
    ) -> MapCrop:
        """A north-up ``size`` x ``size`` crop centred on ``centre_xy`` (metres).

        ``resolution`` (m/px) defaults to the map's own. A crop that leaves the map raises
        OutsideMapError unless ``allow_partial``, which fills the outside with 0.
        """
        res = float(resolution or self.resolution)
        centre = np.asarray(centre_xy, dtype=np.float64).reshape(2)
        if not np.all(np.isfinite(centre)):
            raise OutsideMapError(f"{self.source}: crop centre is not finite: {centre.tolist()}")
        half = (size / 2.0) * res
        inside = self.contains(centre, margin=half)
        if not allow_partial and not bool(inside):
            x0, y0, x1, y1 = self.bounds
            raise OutsideMapError(
                f"{self.source}: a {size} px crop at {res:.4g} m/px centred on "
                f"({centre[0]:.1f}, {centre[1]:.1f}) m leaves the map "
                f"[{x0:.1f}, {x1:.1f}] x [{y0:.1f}, {y1:.1f}] m"
            )
        src, g = self._at_resolution(res)
        corner = crop_world_from_pixel(np.zeros(2), centre, size, res)
        rc0 = g.pixel_from_world(corner)
        s = res / g.resolution
        # destination (col, row) -> source (col, row): an axis-aligned scale and shift.
        m = np.array([[s, 0.0, rc0[1]], [0.0, s, rc0[0]]], dtype=np.float64)
        out = cv2.warpAffine(
            src,
            m,
            (size, size),
            flags=cv2.INTER_LINEAR | cv2.WARP_INVERSE_MAP,
            borderMode=cv2.BORDER_CONSTANT,
            borderValue=0.0,
        )
        if out.ndim == 2:
            out = out[..., None]
        return MapCrop(np.ascontiguousarray(out.transpose(2, 0, 1)), res, (float(centre[0]), float(centre[1])))

    def centre_pixel(self, size: int) -> float:
        """Centre index of a crop of ``size`` pixels (for readers of the convention)."""
        return image_centre(size)
