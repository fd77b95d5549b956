"""OsmMap: OpenStreetMap vectors rasterised into channels for what a radar sees.

The network's map input is a north-up raster like imagery, but where imagery shows colours,
an OSM raster shows what the map knows about the scene, one feature class per channel
(values in [0, 1]: the share of each pixel the features cover, drawn at ``SUPERSAMPLE`` x the
resolution with vertices placed to 1/16 of those pixels, then area-averaged; outlines and
barriers are bands one output pixel wide):

====================  ===========================================================================
channel               why a radar cares
====================  ===========================================================================
``building``          footprints: the radar sees nothing inside them, and their bulk occludes
                      whatever lies behind them
``building_edge``     footprint outlines: the facades, where most strong urban returns come from
``barrier``           walls, fences, hedges, retaining walls, guard rails: vertical lines that
                      reflect (walls, fences) or scatter (hedges), often the only structure
                      along a road
``road``              carriageways (centrelines buffered by their widths) and paved squares:
                      flat, so nearly no return, and where the vehicle, kerbs and traffic are
``vegetation``        mapped trees (discs), tree rows and woods: canopies and trunks scatter
                      strongly
``parking``           car parks: full of parked cars the map does not show, which return strongly
====================  ===========================================================================

Grass, gardens, parks and water are flat and return almost nothing, as the background does;
they are not drawn. Every channel is drawn from the vectors at the raster's own resolution
(never resampled from a finer image), so a crop at that resolution is a sub-pixel shift of it.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import ClassVar

import cv2
import numpy as np

from ..errors import ShapeError
from ..geometry import RasterGeoref
from .raster import MapRaster
from .vector import OsmLine, OsmMapData, OsmPolygon

__all__ = [
    "OSM_CHANNELS",
    "OsmMap",
    "render_osm_map",
    "osm_preview",
    "snap_to_roads",
    "road_direction",
    "DRIVABLE_HIGHWAYS",
    "TREE_RADIUS_M",
    "TREE_ROW_WIDTH_M",
]

OSM_CHANNELS = ("building", "building_edge", "barrier", "road", "vegetation", "parking")
#: Highway classes a car drives on (``prior_on_road`` snaps to these).
DRIVABLE_HIGHWAYS = frozenset(
    {
        "motorway",
        "trunk",
        "primary",
        "secondary",
        "tertiary",
        "unclassified",
        "residential",
        "motorway_link",
        "trunk_link",
        "primary_link",
        "secondary_link",
        "tertiary_link",
        "living_street",
        "service",
        "road",
        "busway",
    }
)
#: Canopy radius of a mapped tree without a ``diameter_crown`` tag (a mature street tree).
TREE_RADIUS_M = 3.0
TREE_ROW_WIDTH_M = 5.0
_SHIFT = 4  # OpenCV fixed-point bits: vertices to 1/16 px
_ONE = 1 << _SHIFT
#: Drawing at this many sub-pixels per output pixel (per axis) makes coverage exact to a few
#: per cent; OpenCV's anti-aliased filling instead grows every shape by about half a pixel.
SUPERSAMPLE = 4


@dataclass
class OsmMap(MapRaster):
    """A rasterised OSM map: ``image`` (H, W, len(channel_names)) float32 in [0, 1] and the
    vector ``features`` it was drawn from (for snapping priors to roads, and for figures)."""

    kind: ClassVar[str] = "osm"
    names: tuple[str, ...] = OSM_CHANNELS
    features: OsmMapData | None = field(default=None, repr=False, compare=False)

    def __post_init__(self) -> None:
        super().__post_init__()
        if len(self.names) != self.channels:
            raise ShapeError(f"{self.source}: {self.channels} channels but {len(self.names)} channel names")

    @property
    def channel_names(self) -> tuple[str, ...]:
        return self.names

    def shifted(self, dx: float, dy: float) -> OsmMap:
        moved = super().shifted(dx, dy)
        moved.features = None if self.features is None else self.features.translated(dx, dy)
        return moved

    def preview(self, image: np.ndarray | None = None) -> np.ndarray:
        """The map (or a crop (C, N, N) of it) as an RGB picture for figures (``osm_preview``)."""
        return osm_preview(self.image if image is None else image, self.names)


#: Preview colours (RGB) of the channels, drawn in this order over a white ground.
_PREVIEW = (
    ("road", (0.85, 0.85, 0.85)),
    ("parking", (0.75, 0.78, 0.95)),
    ("vegetation", (0.45, 0.75, 0.40)),
    ("building", (0.70, 0.55, 0.45)),
    ("building_edge", (0.30, 0.20, 0.15)),
    ("barrier", (0.85, 0.15, 0.10)),
)


def osm_preview(image: np.ndarray, names: tuple[str, ...] = OSM_CHANNELS) -> np.ndarray:
    """An OSM raster (C, H, W) or (H, W, C) as an RGB picture (H, W, 3) in [0, 1] for figures."""
    img = np.asarray(image, np.float32)
    if img.shape[0] == len(names) and img.shape[-1] != len(names):
        img = img.transpose(1, 2, 0)
    out = np.ones(img.shape[:2] + (3,), np.float32)
    for name, colour in _PREVIEW:
        if name in names:
            a = img[..., names.index(name), None]
            out = out * (1 - a) + a * np.asarray(colour, np.float32)
    return out


def _fixed(xy: np.ndarray, georef: RasterGeoref) -> np.ndarray:
    """World points (K, 2) as OpenCV fixed-point pixel coordinates (K, 2) int32 (x=col, y=row)."""
    rc = georef.pixel_from_world(np.asarray(xy, np.float64))
    return np.round(np.stack([rc[:, 1], rc[:, 0]], -1) * _ONE).astype(np.int32)


def _fill_polygons(canvas: np.ndarray, polygons: list[OsmPolygon], georef: RasterGeoref) -> None:
    for poly in polygons:
        cv2.fillPoly(canvas, [_fixed(poly.exterior, georef)], 255, cv2.LINE_8, _SHIFT)
        if poly.holes:
            cv2.fillPoly(canvas, [_fixed(h, georef) for h in poly.holes], 0, cv2.LINE_8, _SHIFT)


def _outlines(polygons: list[OsmPolygon], width_m: float) -> list[OsmPolygon]:
    """Bands ``width_m`` wide centred on every ring of the polygons (their outlines), as polygons."""
    import shapely

    rings = [p.exterior for p in polygons] + [h for p in polygons for h in p.holes]
    if not rings:
        return []
    return _polygons(shapely.buffer(np.array([shapely.LinearRing(r) for r in rings], dtype=object), width_m / 2.0))


def _polygons(geoms: np.ndarray) -> list[OsmPolygon]:
    """Shapely (multi)polygons as OsmPolygons (rings without the repeated vertex)."""
    out = []
    for g in geoms:
        for part in getattr(g, "geoms", [g]):
            if part.is_empty:
                continue
            ext = np.asarray(part.exterior.coords)[:-1]
            holes = tuple(np.asarray(r.coords)[:-1] for r in part.interiors)
            out.append(OsmPolygon(ext, holes, "buffer", ""))
    return out


def _buffered(lines: list[OsmLine], default_width: float, width: float | None = None) -> list[OsmPolygon]:
    """Each line buffered by half its width (``width``, else its own, else ``default_width``;
    flat caps), as polygons (shapely)."""
    import shapely

    if not lines:
        return []
    own = [ln.width_m if np.isfinite(ln.width_m) and ln.width_m > 0 else default_width for ln in lines]
    widths = np.full(len(lines), width) if width is not None else np.array(own)
    geoms = shapely.buffer(
        np.array([shapely.LineString(ln.points) for ln in lines], dtype=object), widths / 2.0, cap_style="flat"
    )
    return _polygons(geoms)


def _draw_trees(canvas: np.ndarray, trees: np.ndarray, georef: RasterGeoref) -> None:
    if len(trees) == 0:
        return
    centres = _fixed(trees, georef)
    radius = int(round(TREE_RADIUS_M / georef.resolution * _ONE))
    for c in centres:
        cv2.circle(canvas, (int(c[0]), int(c[1])), radius, 255, -1, cv2.LINE_8, _SHIFT)


def render_osm_map(
    data: OsmMapData,
    resolution: float,
    bounds: tuple[float, float, float, float] | None = None,
    meta: dict | None = None,
) -> OsmMap:
    """Rasterise ``data`` at ``resolution`` m/px over ``bounds`` (x_min, y_min, x_max, y_max
    metres; default the data's own), north-up, in ``data.crs``."""
    if not resolution > 0:
        raise ShapeError(f"render_osm_map: resolution must be positive, got {resolution}")
    x0, y0, x1, y1 = bounds or data.bounds
    width, height = int(np.ceil((x1 - x0) / resolution)), int(np.ceil((y1 - y0) / resolution))
    if width < 2 or height < 2:
        raise ShapeError(f"{data.source}: bounds {bounds or data.bounds} hold no raster at {resolution} m/px")
    georef = RasterGeoref(float(x0), float(y1), float(resolution), height, width)
    ss = SUPERSAMPLE
    fine = RasterGeoref(float(x0), float(y1), float(resolution) / ss, height * ss, width * ss)
    region = data.within((x0, y0, x1, y1), margin=20.0)
    buildings = list(region.buildings)
    roads = _buffered([h for h in region.highways if not (h.tunnel or h.layer < 0)], 6.0)
    woods = [p for p in region.vegetation if p.kind in ("wood", "scrub", "orchard")]

    def vegetation(canvas: np.ndarray) -> None:
        _fill_polygons(canvas, woods + _buffered(list(region.tree_rows), TREE_ROW_WIDTH_M), fine)
        _draw_trees(canvas, region.trees, fine)

    drawers = {
        "building": lambda c: _fill_polygons(c, buildings, fine),
        "building_edge": lambda c: _fill_polygons(c, _outlines(buildings, resolution), fine),
        "barrier": lambda c: _fill_polygons(c, _buffered(list(region.barriers), resolution, resolution), fine),
        "road": lambda c: _fill_polygons(c, roads + list(region.highway_areas), fine),
        "vegetation": vegetation,
        "parking": lambda c: _fill_polygons(c, list(region.parking), fine),
    }
    image = np.empty((height, width, len(OSM_CHANNELS)), np.float32)
    canvas = np.zeros((height * ss, width * ss), np.uint8)
    for k, name in enumerate(OSM_CHANNELS):
        canvas.fill(0)
        drawers[name](canvas)
        image[..., k] = cv2.resize(canvas, (width, height), interpolation=cv2.INTER_AREA).astype(np.float32) / 255.0
    info = dict(meta or {})
    info.setdefault("osm_timestamp", data.timestamp)
    info["osm_counts"] = region.summary()
    return OsmMap(image, georef, crs=data.crs, source=data.source, meta=info, features=data)


def _road_samples(data: OsmMapData, step_m: float = 1.0) -> tuple[np.ndarray, np.ndarray]:
    """Points (M, 2) every ``step_m`` along the drivable centrelines and their directions (M,)
    (rad, counter-clockwise from east, along the way's drawing direction)."""
    pts, dirs = [], []
    for line in data.highways:
        if line.kind not in DRIVABLE_HIGHWAYS or line.tunnel:
            continue
        p = np.asarray(line.points, np.float64)
        seg = np.diff(p, axis=0)
        length = np.linalg.norm(seg, axis=1)
        for a, d, n in zip(p[:-1], seg, length, strict=True):
            if n <= 0:
                continue
            t = np.arange(0.0, n, step_m) / n
            pts.append(a + t[:, None] * d)
            dirs.append(np.full(t.size, np.arctan2(d[1], d[0])))
    if not pts:
        return np.zeros((0, 2)), np.zeros(0)
    return np.concatenate(pts), np.concatenate(dirs)


def snap_to_roads(poses: np.ndarray, data: OsmMapData) -> np.ndarray:
    """Poses (N, 3) moved to the nearest point of a mapped carriageway's centreline, heading
    turned to the road's direction nearer the pose's own: where a map alone, without any radar,
    would put a vehicle. Poses stay where they are when the map has no drivable road."""
    from scipy.spatial import cKDTree

    poses = np.asarray(poses, np.float64).reshape(-1, 3)
    pts, dirs = _road_samples(data)
    if len(pts) == 0:
        return poses.copy()
    _, k = cKDTree(pts).query(poses[:, :2])
    out = poses.copy()
    out[:, :2] = pts[k]
    forward = dirs[k]
    flip = np.cos(poses[:, 2] - forward) < 0
    out[:, 2] = np.where(flip, forward + np.pi, forward)
    out[:, 2] = np.arctan2(np.sin(out[:, 2]), np.cos(out[:, 2]))
    return out


def road_direction(xy: np.ndarray, data: OsmMapData) -> np.ndarray:
    """The direction (rad, modulo pi) of the nearest drivable centreline at each point (N, 2);
    NaN where the map has no drivable road."""
    from scipy.spatial import cKDTree

    xy = np.asarray(xy, np.float64).reshape(-1, 2)
    pts, dirs = _road_samples(data)
    if len(pts) == 0:
        return np.full(len(xy), np.nan)
    _, k = cKDTree(pts).query(xy)
    return dirs[k]
