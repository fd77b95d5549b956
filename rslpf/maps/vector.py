"""Vector map features in metres (x east, y north): polygons, polylines and points.

The features of an OpenStreetMap file (``rslpf.data.osm.load_osm``) and of a simulated world
rendered as an OSM map (``rslpf.sim.osm_map``) have these types; ``rslpf.maps.osm`` rasterises
them into the channels the network takes.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass, field, replace
from typing import Any

import numpy as np

from ..errors import RslpfError, ShapeError

__all__ = [
    "OsmPolygon",
    "OsmLine",
    "OsmMapData",
    "POLYGON_COLLECTIONS",
    "LINE_COLLECTIONS",
    "signed_ring_area",
]

POLYGON_COLLECTIONS = ("buildings", "vegetation", "parking", "water", "highway_areas")
LINE_COLLECTIONS = ("barriers", "highways", "railways", "waterways", "tree_rows")


def signed_ring_area(ring: np.ndarray) -> float:
    """Shoelace area (m^2) of an open ring, positive when counter-clockwise."""
    if len(ring) < 3:
        return 0.0
    p = ring - ring[0]
    x, y = p[:, 0], p[:, 1]
    return 0.5 * float(np.dot(x[:-1], y[1:]) - np.dot(x[1:], y[:-1]))


def _require_shapely() -> Any:
    try:
        import shapely
    except ImportError as exc:
        raise RslpfError(
            f"selecting map features needs shapely ({exc}); install it with `pip install rslpf[geo]`"
        ) from exc
    return shapely


@dataclass(frozen=True, eq=False)
class OsmPolygon:
    """A polygon in metres (x east, y north): ``exterior`` (K, 2) float64 counter-clockwise,
    ``holes`` (each (K_i, 2)) clockwise; rings are not closed by a repeated vertex.

    ``osm_id`` is "w<id>" for a way, "r<id>" for a multipolygon relation. ``height_m`` and
    ``min_height_m`` (metres above ground) come from the ``height`` and ``min_height`` tags,
    ``levels`` from ``building:levels``; NaN where not tagged or not parseable.
    """

    exterior: np.ndarray
    holes: tuple[np.ndarray, ...]
    kind: str
    osm_id: str
    height_m: float = math.nan
    min_height_m: float = math.nan
    levels: float = math.nan
    layer: int = 0
    tags: Mapping[str, str] = field(default_factory=dict, repr=False)

    @property
    def bbox(self) -> tuple[float, float, float, float]:
        """(x_min, y_min, x_max, y_max) metres of the exterior."""
        lo, hi = self.exterior.min(0), self.exterior.max(0)
        return (float(lo[0]), float(lo[1]), float(hi[0]), float(hi[1]))

    @property
    def area_m2(self) -> float:
        """Area in square metres (exterior minus holes)."""
        return signed_ring_area(self.exterior) + sum(signed_ring_area(h) for h in self.holes)


@dataclass(frozen=True, eq=False)
class OsmLine:
    """A polyline in metres (x east, y north): ``points`` (K, 2) float64, K >= 2.

    ``closed`` lines repeat the first point at the end. Several lines share an ``osm_id``
    ("w<id>") when a way was split at missing nodes. ``width_m`` comes from the ``width``
    tag, else (highways) ``lanes`` x ``LANE_WIDTH_M``, else the class's typical width
    (``width_source`` is "tag", "lanes", "default" or "" when unknown: NaN). Oneway roads
    run in their direction of travel (``oneway=-1`` ways are reversed).
    """

    points: np.ndarray
    kind: str
    osm_id: str
    closed: bool = False
    width_m: float = math.nan
    width_source: str = ""
    height_m: float = math.nan
    lanes: float = math.nan
    oneway: bool = False
    layer: int = 0
    bridge: bool = False
    tunnel: bool = False
    tags: Mapping[str, str] = field(default_factory=dict, repr=False)

    @property
    def bbox(self) -> tuple[float, float, float, float]:
        """(x_min, y_min, x_max, y_max) metres."""
        lo, hi = self.points.min(0), self.points.max(0)
        return (float(lo[0]), float(lo[1]), float(hi[0]), float(hi[1]))

    @property
    def length_m(self) -> float:
        """Length along the polyline in metres."""
        return float(np.linalg.norm(np.diff(self.points, axis=0), axis=1).sum())


@dataclass(frozen=True, eq=False)
class OsmMapData:
    """Vector features of an OSM file in ``crs`` (metres, x east, y north).

    ``bounds`` (x_min, y_min, x_max, y_max) metres encloses the projected ``bounds_lonlat``
    (lon_min, lat_min, lon_max, lat_max) degrees: the file's ``<bounds>`` / PBF header box,
    else the extent of all nodes. Features may reach beyond it. ``timestamp`` is the data's
    ``osm_base`` (Overpass XML) or replication timestamp (PBF header), else the newest
    object's timestamp, else None. ``trees`` is (M, 2) float64.
    """

    crs: str
    source: str
    bounds: tuple[float, float, float, float]
    bounds_lonlat: tuple[float, float, float, float]
    timestamp: str | None
    buildings: tuple[OsmPolygon, ...] = ()
    vegetation: tuple[OsmPolygon, ...] = ()
    parking: tuple[OsmPolygon, ...] = ()
    water: tuple[OsmPolygon, ...] = ()
    highway_areas: tuple[OsmPolygon, ...] = ()
    barriers: tuple[OsmLine, ...] = ()
    highways: tuple[OsmLine, ...] = ()
    railways: tuple[OsmLine, ...] = ()
    waterways: tuple[OsmLine, ...] = ()
    tree_rows: tuple[OsmLine, ...] = ()
    trees: np.ndarray = field(default_factory=lambda: np.zeros((0, 2)))
    skipped: Mapping[str, int] = field(default_factory=dict)

    def summary(self) -> dict[str, int]:
        """Number of features per collection (trees: points)."""
        counts = {name: len(getattr(self, name)) for name in POLYGON_COLLECTIONS + LINE_COLLECTIONS}
        counts["trees"] = int(self.trees.shape[0])
        return counts

    def within(self, box: tuple[float, float, float, float], margin: float = 0.0) -> OsmMapData:
        """The features intersecting ``box`` (x_min, y_min, x_max, y_max) metres grown by
        ``margin`` metres on every side, unclipped; ``bounds`` and ``skipped`` are kept."""
        shapely = _require_shapely()
        x0, y0, x1, y1 = (float(v) for v in box)
        x0, y0, x1, y1 = x0 - margin, y0 - margin, x1 + margin, y1 + margin
        if not (x1 > x0 and y1 > y0):
            raise ShapeError(f"{self.source}: box {box} with margin {margin} is empty")
        region = shapely.box(x0, y0, x1, y1)

        def keep(features: tuple[Any, ...], is_polygon: bool) -> tuple[Any, ...]:
            if not features:
                return ()
            bb = np.array([f.bbox for f in features])
            near = np.flatnonzero((bb[:, 0] <= x1) & (bb[:, 2] >= x0) & (bb[:, 1] <= y1) & (bb[:, 3] >= y0))
            if is_polygon:
                geoms = [shapely.Polygon(features[i].exterior, features[i].holes) for i in near]
            else:
                geoms = [shapely.LineString(features[i].points) for i in near]
            hit = shapely.intersects(np.array(geoms, dtype=object), region) if geoms else np.zeros(0, bool)
            return tuple(features[i] for i in near[hit])

        changes: dict[str, Any] = {name: keep(getattr(self, name), True) for name in POLYGON_COLLECTIONS}
        changes.update({name: keep(getattr(self, name), False) for name in LINE_COLLECTIONS})
        t = self.trees
        inside = (t[:, 0] >= x0) & (t[:, 0] <= x1) & (t[:, 1] >= y0) & (t[:, 1] <= y1)
        changes["trees"] = t[inside]
        return replace(self, **changes)

    def translated(self, dx: float, dy: float) -> OsmMapData:
        """Every feature (and the bounds) moved by (dx, dy) metres east/north."""
        d = np.array([dx, dy], np.float64)

        def move(features: tuple[Any, ...]) -> tuple[Any, ...]:
            out = []
            for f in features:
                if isinstance(f, OsmPolygon):
                    out.append(replace(f, exterior=f.exterior + d, holes=tuple(h + d for h in f.holes)))
                else:
                    out.append(replace(f, points=f.points + d))
            return tuple(out)

        changes: dict[str, Any] = {name: move(getattr(self, name)) for name in POLYGON_COLLECTIONS + LINE_COLLECTIONS}
        x0, y0, x1, y1 = self.bounds
        return replace(self, bounds=(x0 + dx, y0 + dy, x1 + dx, y1 + dy), trees=self.trees + d, **changes)
