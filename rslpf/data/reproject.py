"""Coordinate reference systems and reprojection of a SatelliteMap (pyproj + OpenCV).

A north-up target grid is laid over the source's extent projected into the target CRS
(its edges densified), snapped to multiples of the resolution; every target pixel centre is
mapped back into the source (exactly on a 16-px lattice, bilinearly in between: projections
are smooth at that scale) and sampled bilinearly. A source much finer than the target is
area-averaged first. Target pixels whose footprint touches no-data are 0.
"""

from __future__ import annotations

import math
from typing import Any

import cv2
import numpy as np

from ..errors import RslpfError
from ..geometry import RasterGeoref
from ..maps.satellite import SatelliteMap

__all__ = ["reproject_map", "reproject_masked", "utm_crs", "crs_name", "resolve_crs", "require_geo"]


def require_geo() -> tuple[Any, Any]:
    """Import (rasterio, pyproj), or tell the user how to get them."""
    try:
        import pyproj
        import rasterio
    except ImportError as exc:
        raise RslpfError(
            f"reading georeferenced imagery needs rasterio and pyproj ({exc}); "
            "install them with `pip install rslpf[geo]`"
        ) from exc
    return rasterio, pyproj


def crs_name(crs: Any) -> str:
    """'EPSG:<code>' when the CRS has one, else its WKT."""
    _, pyproj = require_geo()
    c = pyproj.CRS.from_user_input(crs)
    code = c.to_epsg()
    return f"EPSG:{code}" if code is not None else c.to_wkt()


def utm_crs(lon: float, lat: float) -> str:
    """The WGS 84 / UTM zone (e.g. "EPSG:32630") containing (lon, lat) degrees."""
    zone = int(np.clip(np.floor((lon + 180.0) / 6.0) + 1, 1, 60))
    return f"EPSG:{32600 + zone if lat >= 0 else 32700 + zone}"


def resolve_crs(crs: str | None, source_crs: str, centre_xy: tuple[float, float]) -> str | None:
    """Target CRS name: ``"utm"`` picks the zone of the centre; None keeps a metric source."""
    _, pyproj = require_geo()
    src = pyproj.CRS.from_user_input(source_crs)
    if crs is None and not src.is_geographic and not src.is_projected:
        return None
    if crs is None and src.is_projected and src.axis_info[0].unit_name in ("metre", "meter"):
        return None
    if crs is None or str(crs).lower() == "utm":
        to_ll = pyproj.Transformer.from_crs(src, "EPSG:4326", always_xy=True)
        lon, lat = to_ll.transform(*centre_xy)
        return utm_crs(lon, lat)
    return crs_name(crs)


def reproject_map(satellite: SatelliteMap, crs: str, resolution: float | None = None) -> SatelliteMap:
    """The map resampled (bilinear, area-averaged first when much coarser) into ``crs``."""
    if satellite.crs == "local":
        raise RslpfError(f"{satellite.source}: a map in 'local' coordinates cannot be reprojected")
    valid = np.ones(satellite.image.shape[:2], bool)
    return reproject_masked(satellite, valid, crs_name(crs), resolution)


def reproject_masked(
    src: SatelliteMap,
    valid: np.ndarray,
    crs: str,
    resolution: float | None,
    src_box: tuple[float, float, float, float] | None = None,
) -> SatelliteMap:
    """Resample ``src`` onto a north-up grid in ``crs`` covering ``src_box`` (source units)."""
    _, pyproj = require_geo()
    g = src.georef
    fwd = pyproj.Transformer.from_crs(src.crs, crs, always_xy=True)
    inv = pyproj.Transformer.from_crs(crs, src.crs, always_xy=True)
    x0, y0, x1, y1 = src_box or g.bounds
    edge = np.linspace(0.0, 1.0, 65)
    bx = np.concatenate([x0 + (x1 - x0) * edge, np.full(65, x1), x1 - (x1 - x0) * edge, np.full(65, x0)])
    by = np.concatenate([np.full(65, y0), y0 + (y1 - y0) * edge, np.full(65, y1), y1 - (y1 - y0) * edge])
    tx, ty = (np.asarray(v) for v in fwd.transform(bx, by))
    if not (np.isfinite(tx).all() and np.isfinite(ty).all()):
        raise RslpfError(f"{src.source}: the map's extent does not project into {crs}")
    if resolution is None:  # keep the ground size of a source pixel at the centre
        resolution = _ground_scale(fwd, g, x0, y0, x1, y1)
    res = float(resolution)
    left, top = math.floor(tx.min() / res) * res, math.ceil(ty.max() / res) * res
    w = max(1, math.ceil((tx.max() - left) / res))
    h = max(1, math.ceil((top - ty.min()) / res))
    dst = RasterGeoref(left, top, res, h, w)
    image, sg, svalid = src.image, g, valid.astype(np.float32)
    ratio = res / _ground_scale(fwd, g, x0, y0, x1, y1)
    if ratio > 1.5:  # area-average before sampling to avoid aliasing
        sw, sh = max(1, round(g.width / ratio)), max(1, round(g.height / ratio))
        image = cv2.resize(image, (sw, sh), interpolation=cv2.INTER_AREA)
        svalid = cv2.resize(svalid, (sw, sh), interpolation=cv2.INTER_AREA)
        sg = RasterGeoref(g.x_left, g.y_top, g.width * g.resolution / sw, sh, sw)
        if image.ndim == 2:
            image = image[..., None]
    # Project a coarse grid of destination pixel centres, then interpolate it bilinearly
    # (in float64: cv2.remap would quantise the fractions to 1/32 of a coarse cell).
    step = 16
    rows = step * np.arange(math.ceil((h - 1) / step) + 2, dtype=np.float64)
    cols = step * np.arange(math.ceil((w - 1) / step) + 2, dtype=np.float64)
    rr, cc = np.meshgrid(rows, cols, indexing="ij")
    world = dst.world_from_pixel(np.stack([rr, cc], -1))
    sx, sy = (np.asarray(v, dtype=np.float64) for v in inv.transform(world[..., 0], world[..., 1]))
    src_rc = sg.pixel_from_world(np.stack([sx, sy], -1))
    if max(sg.height, sg.width, h, w) >= 32000:  # cv2.remap's fixed-point maps are int16
        raise RslpfError(f"{src.source}: rasters over 32000 px a side are not supported; tile them")
    out = np.zeros((h, w, image.shape[2]), np.float32)
    for r0 in range(0, h, 1024):  # row blocks bound the memory of the coordinate maps
        rc = _upsample_grid(src_rc, np.arange(r0, min(h, r0 + 1024)), w, step).astype(np.float32)
        map_r, map_c = np.ascontiguousarray(rc[..., 0]), np.ascontiguousarray(rc[..., 1])
        block = cv2.remap(image, map_c, map_r, cv2.INTER_LINEAR, borderMode=cv2.BORDER_CONSTANT)
        ok = cv2.remap(svalid, map_c, map_r, cv2.INTER_LINEAR, borderMode=cv2.BORDER_CONSTANT)
        block = block.reshape(ok.shape + (-1,))
        block[ok < 0.999] = 0.0  # any no-data (or outside) source pixel in the footprint
        out[r0 : r0 + block.shape[0]] = block
    return SatelliteMap(np.ascontiguousarray(out, np.float32), dst, crs=crs, source=src.source)


def _upsample_grid(coarse: np.ndarray, rows: np.ndarray, w: int, step: int) -> np.ndarray:
    """Bilinear interpolation of values (Kr, Kc, D) sampled every ``step`` pixels, at pixel
    rows ``rows`` and columns 0..w-1: (len(rows), w, D)."""
    r, c = rows / step, np.arange(w) / step
    r0, c0 = np.floor(r).astype(int), np.floor(c).astype(int)
    fr, fc = (r - r0)[:, None, None], (c - c0)[None, :, None]
    top = coarse[r0] * (1.0 - fr) + coarse[r0 + 1] * fr  # (h, Kc, D)
    return top[:, c0] * (1.0 - fc) + top[:, c0 + 1] * fc


def _ground_scale(fwd: Any, g: RasterGeoref, x0: float, y0: float, x1: float, y1: float) -> float:
    """Target-CRS size of one source pixel at the centre of the box."""
    cx, cy = (x0 + x1) / 2.0, (y0 + y1) / 2.0
    px, py = fwd.transform([cx, cx + g.resolution], [cy, cy])
    return float(math.hypot(px[1] - px[0], py[1] - py[0]))
