"""Readers of overhead imagery into a north-up, metric ``SatelliteMap``.

Sources: GeoTIFF (rasterio), PNG/JPEG with a world file, and folders of Web-Mercator
``z/x/y.png`` tiles; each can be reprojected into a metric target CRS (e.g. UTM). The
result is always an (H, W, 3) float32 image in [0, 1] with a pixel-is-area georeference in
metres (``RasterGeoref``) and ``crs`` set (e.g. "EPSG:32631").

Conventions (tested):
- Values: uint8 is divided by 255. Other integer data whose valid maximum is <= 255 is also
  divided by 255; otherwise (e.g. 11-bit satellite data in uint16) each band is stretched
  linearly from its 2nd to its 98th percentile over valid pixels and clipped to [0, 1].
  Floats already in [0, 1] are kept, other floats are stretched. ``normalisation=
  "dtype_max"`` divides integers by their dtype's maximum instead.
- Bands: red/green/blue by colour interpretation when tagged, else the first three; one
  band (panchromatic) or grey + alpha is replicated into R = G = B.
- No data (nodata value, mask or alpha band, pixels outside a reprojected source) is 0.
- Rotated or sheared geotransforms are rejected; south-up rasters are flipped.
"""

from __future__ import annotations

import logging
import math
from pathlib import Path
from typing import Any

import cv2
import numpy as np

from ..errors import DataFormatError, RslpfError
from ..geometry import RasterGeoref
from ..maps.satellite import SatelliteMap
from .reproject import crs_name, reproject_map, reproject_masked, require_geo, resolve_crs, utm_crs

__all__ = [
    "load_imagery",
    "load_geotiff",
    "load_world_file_image",
    "load_xyz_tiles",
    "reproject_map",
    "normalise_bands",
    "utm_crs",
    "WEB_MERCATOR_HALF_EXTENT",
]

log = logging.getLogger(__name__)

#: Half the side (m) of the Web-Mercator square, pi * 6378137.
WEB_MERCATOR_HALF_EXTENT = math.pi * 6378137.0
IMAGE_SUFFIXES = (".png", ".jpg", ".jpeg", ".tif", ".tiff", ".webp", ".bmp")


def normalise_bands(
    bands: np.ndarray,
    valid: np.ndarray,
    normalisation: str = "auto",
    percentiles: tuple[float, float] = (2.0, 98.0),
    source: str = "",
) -> np.ndarray:
    """Map raw bands (C, H, W) of any dtype to float32 [0, 1] by the module's rule.

    ``valid`` (H, W) marks the pixels that take part in the statistics; the others become 0.
    ``normalisation`` is "auto", "percentile" or "dtype_max".
    """
    if normalisation not in ("auto", "percentile", "dtype_max"):
        raise RslpfError(f"{source}: unknown normalisation {normalisation!r}")
    dtype = bands.dtype
    vals = bands[:, valid]
    is_int = np.issubdtype(dtype, np.integer) or dtype == np.bool_
    if normalisation == "dtype_max":
        if not is_int:
            raise RslpfError(f"{source}: normalisation='dtype_max' needs integer data, got {dtype}")
        scale = 1.0 if dtype == np.bool_ else float(np.iinfo(dtype).max)
        out = bands.astype(np.float32) / np.float32(scale)
    elif normalisation == "auto" and dtype == np.uint8:
        out = bands.astype(np.float32) / np.float32(255.0)
    elif normalisation == "auto" and is_int and (vals.size == 0 or (vals.min() >= 0 and vals.max() <= 255)):
        out = bands.astype(np.float32) / np.float32(255.0)
    elif normalisation == "auto" and not is_int and (vals.size == 0 or (vals.min() >= 0 and vals.max() <= 1)):
        out = bands.astype(np.float32)
    else:
        out = np.empty(bands.shape, np.float32)
        step = max(1, vals.shape[1] // 1_000_000)  # a deterministic subsample for big rasters
        for c in range(bands.shape[0]):
            sample = vals[c, ::step].astype(np.float64)
            lo, hi = np.percentile(sample, percentiles) if sample.size else (0.0, 1.0)
            out[c] = (bands[c].astype(np.float32) - np.float32(lo)) / np.float32(max(hi - lo, 1e-12))
    out = np.clip(np.nan_to_num(out, nan=0.0), 0.0, 1.0)
    out[:, ~valid] = 0.0
    return out


def _to_rgb(bands: np.ndarray) -> np.ndarray:
    """(C, H, W) float32 -> (H, W, 3): one band replicated into R = G = B."""
    if bands.shape[0] == 1:
        bands = np.repeat(bands, 3, axis=0)
    return np.ascontiguousarray(bands[:3].transpose(1, 2, 0))


def _north_up_georef(
    a: float,
    b: float,
    c: float,
    d: float,
    e: float,
    f: float,
    image: np.ndarray,
    valid: np.ndarray,
    source: str,
) -> tuple[np.ndarray, np.ndarray, RasterGeoref]:
    """Georeference of an affine (x = a col + b row + c, y = d col + e row + f; corner of
    pixel (0, 0) at (c, f)): square north-up pixels, flipping a south-up raster and
    resampling non-square pixels to the finer side."""
    if abs(b) > 1e-9 * abs(a) or abs(d) > 1e-9 * abs(e):
        raise DataFormatError(
            f"{source}: rotated or sheared geotransform (rotation terms {b:g}, {d:g}) is not "
            "supported; warp it north-up first (e.g. gdalwarp)"
        )
    if a <= 0 or e == 0:
        raise DataFormatError(f"{source}: geotransform with pixel size ({a:g}, {e:g}) is not east-right")
    h, w = image.shape[:2]
    if e > 0:  # south-up: row 0 is the southern edge
        image, valid, f, e = image[::-1], valid[::-1], f + e * h, -e
    rx, ry = a, -e
    if abs(rx - ry) > 1e-6 * max(rx, ry):
        res = min(rx, ry)
        size = (max(1, round(w * rx / res)), max(1, round(h * ry / res)))
        image = cv2.resize(image, size, interpolation=cv2.INTER_LINEAR)
        valid = cv2.resize(valid.astype(np.uint8), size, interpolation=cv2.INTER_NEAREST) > 0
        rx = ry = res
        h, w = size[1], size[0]
    if image.ndim == 2:
        image = image[..., None]
    return np.ascontiguousarray(image), valid, RasterGeoref(float(c), float(f), float(rx), h, w)


def load_geotiff(
    path: str | Path,
    crs: str | None = None,
    resolution: float | None = None,
    bands: tuple[int, ...] | None = None,
    normalisation: str = "auto",
) -> SatelliteMap:
    """Read a GeoTIFF (or any raster GDAL reads) into a SatelliteMap.

    PixelIsPoint files: the tie point is the centre of pixel (0, 0); GDAL shifts it by half
    a pixel to the corner (forced on here with GTIFF_POINT_GEO_IGNORE=FALSE, whatever the
    caller's GDAL settings). ``crs``: a target CRS ("EPSG:32630", "utm" for the zone of the
    centre); None keeps a metric CRS and sends a geographic one to its UTM zone.
    ``resolution`` (m/px) of the reprojected map defaults to the source's. ``bands`` are
    1-based band indices to use as (R, G, B) or (grey,).
    """
    rasterio, _ = require_geo()
    path = Path(path)
    if not path.is_file():
        raise DataFormatError(f"{path}: no such GeoTIFF")
    try:
        with rasterio.Env(GTIFF_POINT_GEO_IGNORE=False), rasterio.open(path) as src:
            if src.crs is None:
                raise DataFormatError(f"{path}: the raster has no CRS")
            if bands is None:
                interp = [ci.name for ci in src.colorinterp]
                if all(k in interp for k in ("red", "green", "blue")):
                    bands = tuple(interp.index(k) + 1 for k in ("red", "green", "blue"))
                else:
                    colour = [i + 1 for i, k in enumerate(interp) if k != "alpha"]
                    bands = tuple(colour[:3]) if len(colour) >= 3 else tuple(colour[:1])
            if not bands or max(bands) > src.count or min(bands) < 1:
                raise DataFormatError(f"{path}: bands {bands} not in 1..{src.count}")
            data = src.read(list(bands))
            valid = src.dataset_mask() > 0
            t = src.transform
            source_crs = crs_name(src.crs)
    except rasterio.errors.RasterioError as exc:
        raise DataFormatError(f"{path}: not a readable raster ({exc})") from exc
    if np.issubdtype(data.dtype, np.floating):
        valid &= np.isfinite(data).all(0)
    rgb = _to_rgb(normalise_bands(data, valid, normalisation, source=str(path)))
    image, valid, georef = _north_up_georef(t.a, t.b, t.c, t.d, t.e, t.f, rgb, valid, str(path))
    return _finish(image, valid, georef, source_crs, crs, resolution, str(path))


def _finish(
    image: np.ndarray,
    valid: np.ndarray,
    georef: RasterGeoref,
    source_crs: str,
    crs: str | None,
    resolution: float | None,
    source: str,
) -> SatelliteMap:
    """Reproject into ``crs`` when needed and wrap as a SatelliteMap."""
    centre = georef.world_from_pixel(np.array([(georef.height - 1) / 2, (georef.width - 1) / 2]))
    target = resolve_crs(crs, source_crs, (float(centre[0]), float(centre[1])))
    m = SatelliteMap(image.astype(np.float32), georef, crs=source_crs, source=source)
    if target is None or target == source_crs:
        if resolution is not None and not math.isclose(resolution, georef.resolution, rel_tol=1e-9):
            return reproject_masked(m, valid, source_crs, resolution)
        return m
    return reproject_masked(m, valid, target, resolution)


def _read_world_file(path: Path) -> tuple[float, ...]:
    lines = [(i + 1, s.strip()) for i, s in enumerate(path.read_text().splitlines()) if s.strip()]
    if len(lines) != 6:
        raise DataFormatError(f"{path}: a world file has 6 numbers (A D B E C F), found {len(lines)} lines")
    values = []
    for number, text in lines:
        try:
            values.append(float(text))
        except ValueError:
            raise DataFormatError(f"{path}: line {number}: not a number: {text!r}") from None
        if not math.isfinite(values[-1]):
            raise DataFormatError(f"{path}: line {number}: not finite: {text!r}")
    return tuple(values)


def _world_file_for(image: Path) -> Path | None:
    ext = image.suffix.lower().lstrip(".")
    for cand in (ext[0] + ext[-1] + "w", ext + "w", "wld"):
        for suffix in (cand, cand.upper()):
            p = image.with_suffix("." + suffix)
            if p.is_file():
                return p
    return None


def load_world_file_image(
    path: str | Path,
    crs: str | None = None,
    world_file: str | Path | None = None,
    target_crs: str | None = None,
    resolution: float | None = None,
    normalisation: str = "auto",
) -> SatelliteMap:
    """Read a PNG/JPEG/TIFF placed by a world file (``.pgw``/``.jgw``/``.pngw``/``.wld``/``.tfw``).

    The world file holds A D B E C F, one per line: x = A col + B row + C,
    y = D col + E row + F, where (C, F) is the CENTRE of the upper-left pixel. ``crs`` names
    the coordinates' CRS (default: a ``.prj`` sidecar's WKT, else "local" metres);
    ``target_crs`` reprojects (needs the ``geo`` extra).
    """
    path = Path(path)
    if not path.is_file():
        raise DataFormatError(f"{path}: no such image")
    wf = Path(world_file) if world_file is not None else _world_file_for(path)
    if wf is None or not wf.is_file():
        raise DataFormatError(f"{path}: no world file beside it (.pgw/.jgw/.pngw/.wld/.tfw)")
    a, d, b, e, c, f = _read_world_file(wf)
    raw = cv2.imread(str(path), cv2.IMREAD_UNCHANGED)
    if raw is None:
        raise DataFormatError(f"{path}: not a readable image (corrupt or truncated)")
    if raw.ndim == 2:
        bands, valid = raw[None], np.ones(raw.shape, bool)
    else:
        order = [2, 1, 0] if raw.shape[2] >= 3 else [0]
        valid = raw[..., 3] > 0 if raw.shape[2] == 4 else np.ones(raw.shape[:2], bool)
        bands = raw.transpose(2, 0, 1)[order]
    rgb = _to_rgb(normalise_bands(bands, valid, normalisation, source=str(path)))
    x_corner, y_corner = c - 0.5 * a, f - 0.5 * e  # centre of pixel (0, 0) -> its outer corner
    image, valid, georef = _north_up_georef(a, b, x_corner, d, e, y_corner, rgb, valid, str(path))
    if crs is None:
        prj = path.with_suffix(".prj")
        crs = crs_name(prj.read_text()) if prj.is_file() else None
    if crs is None:
        if target_crs is not None:
            raise RslpfError(f"{path}: cannot reproject a world-file image of unknown CRS; pass crs=")
        log.info("%s: no CRS given and no .prj beside it; using 'local' metres", path)
        return SatelliteMap(image, georef, crs="local", source=str(path))
    if target_crs is None and resolution is None:
        return SatelliteMap(image, georef, crs=crs_name(crs), source=str(path))
    return _finish(image, valid, georef, crs_name(crs), target_crs or crs, resolution, str(path))


def _tile_range(bounds_lonlat: tuple[float, float, float, float], zoom: int) -> tuple[int, int, int, int]:
    lon0, lat0, lon1, lat1 = bounds_lonlat
    n = 2**zoom

    def tile(lon: float, lat: float) -> tuple[int, int]:
        lat = float(np.clip(lat, -85.05112878, 85.05112878))
        x = (lon + 180.0) / 360.0 * n
        y = (1.0 - math.asinh(math.tan(math.radians(lat))) / math.pi) / 2.0 * n
        return int(np.clip(math.floor(x), 0, n - 1)), int(np.clip(math.floor(y), 0, n - 1))

    (xa, ya), (xb, yb) = tile(lon0, lat1), tile(lon1, lat0)
    return xa, xb, ya, yb


def load_xyz_tiles(
    folder: str | Path,
    zoom: int | None = None,
    bounds_lonlat: tuple[float, float, float, float] | None = None,
    crs: str | None = "utm",
    resolution: float | None = None,
    scheme: str = "xyz",
) -> SatelliteMap:
    """Mosaic a ``z/x/y.<png|jpg>`` Web-Mercator (EPSG:3857) tile folder into a metric map.

    Web-Mercator metres are 1/cos(lat) ground metres (~1.6 at Oxford), so the mosaic is
    reprojected into ``crs`` ("utm": the zone of the centre); ``resolution`` defaults to the
    tiles' ground resolution at the centre latitude. ``zoom`` defaults to the deepest level
    present; ``bounds_lonlat`` = (lon_min, lat_min, lon_max, lat_max) limits the tiles and the
    output; ``scheme="tms"`` counts y from the south. Missing tiles are no data (0).
    """
    folder = Path(folder)
    if not folder.is_dir():
        raise DataFormatError(f"{folder}: no such tile folder")
    levels = sorted(int(p.name) for p in folder.iterdir() if p.is_dir() and p.name.isdigit())
    if not levels:
        raise DataFormatError(f"{folder}: no zoom-level folders (z/x/y.png) inside")
    zoom = levels[-1] if zoom is None else int(zoom)
    if zoom not in levels:
        raise DataFormatError(f"{folder}: no tiles at zoom {zoom} (levels present: {levels})")
    if scheme not in ("xyz", "tms"):
        raise RslpfError(f"{folder}: unknown tile scheme {scheme!r} (xyz or tms)")
    n = 2**zoom
    tiles: dict[tuple[int, int], Path] = {}
    for xdir in (folder / str(zoom)).iterdir():
        if not (xdir.is_dir() and xdir.name.isdigit()):
            continue
        for f in xdir.iterdir():
            if f.suffix.lower() in IMAGE_SUFFIXES and f.stem.isdigit():
                y = int(f.stem) if scheme == "xyz" else n - 1 - int(f.stem)
                tiles[(int(xdir.name), y)] = f
    if bounds_lonlat is not None:
        xa, xb, ya, yb = _tile_range(bounds_lonlat, zoom)
        tiles = {k: v for k, v in tiles.items() if xa <= k[0] <= xb and ya <= k[1] <= yb}
    if not tiles:
        raise DataFormatError(f"{folder}: no tiles at zoom {zoom} in the requested bounds")
    xs, ys = [k[0] for k in tiles], [k[1] for k in tiles]
    x0, y0 = min(xs), min(ys)
    size = None
    mosaic = valid = None
    for (x, y), f in sorted(tiles.items()):
        raw = cv2.imread(str(f), cv2.IMREAD_UNCHANGED)
        if raw is None:
            raise DataFormatError(f"{f}: not a readable tile image (corrupt or truncated)")
        if size is None:
            size = raw.shape[0]
            shape = ((max(ys) - y0 + 1) * size, (max(xs) - x0 + 1) * size)
            mosaic, valid = np.zeros(shape + (3,), np.float32), np.zeros(shape, bool)
        if raw.shape[:2] != (size, size):
            raise DataFormatError(f"{f}: tile of shape {raw.shape[:2]}, expected {size} x {size}")
        rgb = raw if raw.ndim == 3 else raw[..., None]
        alpha = rgb[..., -1] > 0 if rgb.shape[2] in (2, 4) else np.ones((size, size), bool)
        bands = rgb.transpose(2, 0, 1)[[2, 1, 0] if rgb.shape[2] >= 3 else [0]]
        scale = 255.0 if raw.dtype == np.uint8 else float(np.iinfo(raw.dtype).max)
        r, c = (y - y0) * size, (x - x0) * size
        mosaic[r : r + size, c : c + size] = _to_rgb(bands.astype(np.float32) / np.float32(scale))
        valid[r : r + size, c : c + size] = alpha
    span = 2.0 * WEB_MERCATOR_HALF_EXTENT / n
    georef = RasterGeoref(
        -WEB_MERCATOR_HALF_EXTENT + x0 * span,
        WEB_MERCATOR_HALF_EXTENT - y0 * span,
        span / size,
        mosaic.shape[0],
        mosaic.shape[1],
    )
    mosaic[~valid] = 0.0
    merc = SatelliteMap(mosaic, georef, crs="EPSG:3857", source=str(folder))
    if crs is not None and str(crs).upper() == "EPSG:3857":
        return merc
    _, pyproj = require_geo()
    if bounds_lonlat is not None:
        to_merc = pyproj.Transformer.from_crs("EPSG:4326", "EPSG:3857", always_xy=True)
        mx, my = to_merc.transform([bounds_lonlat[0], bounds_lonlat[2]], [bounds_lonlat[1], bounds_lonlat[3]])
        box = (min(mx), min(my), max(mx), max(my))
    else:
        box = georef.bounds
    centre = ((box[0] + box[2]) / 2.0, (box[1] + box[3]) / 2.0)
    target = resolve_crs(crs, "EPSG:3857", centre)
    return reproject_masked(merc, valid, target, resolution, src_box=box)


def load_imagery(path: str | Path, crs: str | None = None, **kwargs: Any) -> SatelliteMap:
    """Load overhead imagery by its kind: a folder of XYZ tiles, a GeoTIFF (.tif/.tiff), or
    an image with a world file. ``crs`` is the TARGET CRS for every kind. A world-file image
    takes its own CRS from ``source_crs=``, else its ``.prj``, else it is assumed to be in
    ``crs`` already. Other ``kwargs`` go to the reader."""
    path = Path(path)
    if path.is_dir():
        return load_xyz_tiles(path, crs="utm" if crs is None else crs, **kwargs)
    if not path.exists():
        raise DataFormatError(f"{path}: no such imagery file or tile folder")
    suffix = path.suffix.lower()
    if suffix in (".tif", ".tiff") and _world_file_for(path) is None:
        return load_geotiff(path, crs=crs, **kwargs)
    if suffix in IMAGE_SUFFIXES:
        source_crs = kwargs.pop("source_crs", None)
        if source_crs is None and not path.with_suffix(".prj").is_file():
            source_crs = crs
        return load_world_file_image(path, crs=source_crs, target_crs=crs, **kwargs)
    raise DataFormatError(f"{path}: unknown imagery format {suffix!r} (GeoTIFF, PNG/JPEG + world file, tile folder)")
