"""Read OpenStreetMap extracts into metric vector features (pyosmium + pyproj).

Inputs: ``.osm`` XML (e.g. an Overpass extract), ``.osm.pbf`` / ``.pbf``, and compressed XML
(``.osm.gz``, ``.osm.bz2``); osmium picks the format from the file name. Every coordinate
is projected with ``pyproj.Transformer.from_crs("EPSG:4326", crs, always_xy=True)``, the
projection the imagery loaders use, into ``crs`` (default: the WGS 84 / UTM zone of the
data's centre, e.g. "EPSG:32630"). Output frame: metres, x east (easting), y north.

Collections (tag -> collection, ``kind``):

- ``buildings`` (polygons): ``building=*`` except ``building=no``; kind = the value.
  ``building:part`` is not read (parts overlap their building).
- ``vegetation`` (polygons), first match wins: natural=wood and landuse=forest -> "wood",
  natural=scrub -> "scrub", natural=heath -> "heath", landuse=grass, landuse=meadow,
  landuse=village_green and natural=grassland -> "grass", leisure=park -> "park",
  leisure=garden -> "garden", landuse=orchard -> "orchard".
- ``parking`` (polygons): amenity=parking; kind = the ``parking`` tag (e.g. "surface",
  "multi-storey"), else "parking".
- ``water`` (polygons): natural=water (kind = the ``water`` tag, else "water"),
  waterway=riverbank -> "river", landuse=reservoir -> "reservoir", landuse=basin -> "basin".
- ``highway_areas`` (polygons): closed ``highway=*`` ways with ``area=yes`` (pedestrian
  squares), ``area:highway=*`` ways and multipolygon relations with ``highway=*``.
- ``barriers`` (lines, open or closed): ``barrier=*`` ways (wall, fence, hedge,
  retaining_wall, city_wall, ...), kind = the value. Barrier nodes (gates, bollards) are
  not read: they sit on other ways and have no extent of their own.
- ``highways`` (centrelines): ``highway=*`` ways without ``area=yes``, except the values in
  ``HIGHWAY_EXCLUDED`` (proposed, abandoned, ...); kind = the value. See ``highway_width``.
- ``railways`` (lines): ``railway`` in ``RAILWAY_KINDS`` (rail, tram, light_rail, subway,
  ...); disused and abandoned lines only with ``include_disused_railways=True``.
- ``waterways`` (lines): waterway in river, canal, stream, drain, ditch, with a width.
- ``trees``: (M, 2) points of ``natural=tree`` nodes; ``tree_rows``: ``natural=tree_row`` ways.

A feature lands in every collection its tags ask for: a closed ``barrier=hedge`` way that is
also ``leisure=garden`` is a closed line in ``barriers`` and a polygon in ``vegetation``
(a closed ``highway`` way without ``area=yes``, e.g. a roundabout, is a line only).
Multipolygon relations are stitched by osmium's area assembler; one polygon per outer ring.
A way that is an outer member of a multipolygon relation of the same collection is not kept
on its own. Old-style multipolygons (tags on the single outer way, the relation tagged only
``type=multipolygon``, perhaps with source/note) give the way's polygon the relation's inner
rings as holes.

Rings: exterior counter-clockwise, holes clockwise (x east, y north); the last vertex is not
a copy of the first. A closed line repeats its first point at the end.

Clipped extracts: a line whose nodes are partly missing is split at the gaps and the parts
with at least two points kept; a polygon with a missing node, an unclosed polygon way and a
multipolygon relation osmium cannot assemble are dropped. ``OsmMapData.skipped`` counts
them (keys in ``SKIP_KEYS``).
"""

from __future__ import annotations

import bz2
import datetime as dt
import functools
import gzip
import logging
import math
import re
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from ..errors import ConfigError, DataFormatError, RslpfError, ShapeError
from ..maps.vector import LINE_COLLECTIONS, POLYGON_COLLECTIONS, OsmLine, OsmMapData, OsmPolygon, signed_ring_area
from .reproject import utm_crs

__all__ = [
    "OsmPolygon",
    "OsmLine",
    "OsmMapData",
    "load_osm",
    "project_lonlat",
    "metric_crs",
    "parse_length_m",
    "highway_width",
    "require_osm",
    "HIGHWAY_WIDTH_M",
    "LANE_WIDTH_M",
    "RAILWAY_KINDS",
    "RAILWAY_WIDTH_M",
    "WATERWAY_WIDTH_M",
    "SKIP_KEYS",
]

log = logging.getLogger(__name__)

#: Width (m) per lane when a highway has ``lanes`` but no ``width``.
LANE_WIDTH_M = 3.25
#: Typical carriageway widths (m) per highway class, used when neither ``width`` nor ``lanes``
#: is tagged. Rough priors for single carriageways on British streets (a traffic lane is about
#: 3-3.65 m, plus edge strips on the larger classes); chosen, not measured.
HIGHWAY_WIDTH_M: Mapping[str, float] = {
    "motorway": 11.0,
    "trunk": 9.0,
    "primary": 8.0,
    "secondary": 7.5,
    "tertiary": 7.0,
    "motorway_link": 5.0,
    "trunk_link": 5.0,
    "primary_link": 5.0,
    "secondary_link": 5.0,
    "tertiary_link": 5.0,
    "unclassified": 6.0,
    "residential": 6.0,
    "road": 6.0,
    "busway": 7.0,
    "living_street": 5.0,
    "pedestrian": 5.0,
    "service": 4.0,
    "track": 3.0,
    "platform": 3.0,
    "footway": 2.0,
    "path": 2.0,
    "cycleway": 2.0,
    "bridleway": 2.0,
    "steps": 2.0,
    "corridor": 2.0,
}
#: Width (m) of a highway class missing from ``HIGHWAY_WIDTH_M``.
DEFAULT_HIGHWAY_WIDTH_M = 3.0
#: Highway values that are not (or no longer) on the ground.
HIGHWAY_EXCLUDED = frozenset({"proposed", "planned", "abandoned", "disused", "razed", "no"})
#: Railway values read as lines; ``RAILWAY_DISUSED`` only on request.
RAILWAY_KINDS = frozenset(
    {"rail", "tram", "light_rail", "subway", "narrow_gauge", "monorail", "funicular", "preserved", "miniature"}
)
RAILWAY_DISUSED = frozenset({"disused", "abandoned"})
#: Track width (m): a standard-gauge sleeper is about 2.6 m long.
RAILWAY_WIDTH_M: Mapping[str, float] = {"narrow_gauge": 2.0, "miniature": 1.0, "monorail": 1.0}
DEFAULT_RAILWAY_WIDTH_M = 2.6
#: Typical widths (m) of waterway lines without a ``width`` tag (rough priors, not measured).
WATERWAY_WIDTH_M: Mapping[str, float] = {"river": 10.0, "canal": 8.0, "stream": 2.0, "drain": 1.5, "ditch": 1.0}

_VEGETATION = (
    ("natural", "wood", "wood"),
    ("landuse", "forest", "wood"),
    ("natural", "scrub", "scrub"),
    ("natural", "heath", "heath"),
    ("landuse", "grass", "grass"),
    ("landuse", "meadow", "grass"),
    ("landuse", "village_green", "grass"),
    ("natural", "grassland", "grass"),
    ("leisure", "park", "park"),
    ("leisure", "garden", "garden"),
    ("landuse", "orchard", "orchard"),
)
_WATER = (("waterway", "riverbank", "river"), ("landuse", "reservoir", "reservoir"), ("landuse", "basin", "basin"))
_UNTAGGED = frozenset({"source", "note", "fixme", "FIXME", "created_by"})  # keys that do not classify

#: Keys of ``OsmMapData.skipped``: what was dropped or cut while reading.
SKIP_KEYS = (
    "polygon_missing_nodes",  # closed way of a polygon collection with a node not in the file
    "polygon_not_closed",  # open way tagged only for polygon collections
    "polygon_degenerate",  # fewer than 3 distinct vertices or zero area
    "relation_unassembled",  # multipolygon relation osmium could not build (missing members)
    "line_split_at_gaps",  # line ways cut where nodes are missing (the parts are kept)
    "line_dropped",  # line ways with no part of two or more located points
)

_LENGTH_M = re.compile(r"^\s*(\d+(?:[.,]\d+)?)\s*(?:m|metres?|meters?)?\s*$", re.IGNORECASE)
_LENGTH_FT = re.compile(r"^\s*(\d+(?:\.\d+)?)\s*(?:'|ft|feet)\s*(?:(\d+(?:\.\d+)?)\s*(?:\"|in))?\s*$", re.IGNORECASE)
_OSM_BASE = re.compile(rb"<meta\b[^>]*?\bosm_base=\"([^\"]+)\"")


def require_osm() -> tuple[Any, Any, Any]:
    """Import (osmium, shapely, pyproj), or tell the user how to get them."""
    try:
        import osmium
        import pyproj
        import shapely
    except ImportError as exc:
        raise RslpfError(
            f"reading OpenStreetMap data needs osmium, shapely and pyproj ({exc}); "
            "install them with `pip install rslpf[geo]`"
        ) from exc
    return osmium, shapely, pyproj


def metric_crs(crs: str, source: str = "crs") -> str:
    """The name ("EPSG:<code>", else WKT) of ``crs`` after checking it is projected in metres."""
    _, _, pyproj = require_osm()
    try:
        c = pyproj.CRS.from_user_input(crs)
    except pyproj.exceptions.CRSError as exc:
        raise ConfigError(f"{source}: {crs!r} is not a CRS pyproj knows ({exc})") from exc
    units = {a.unit_name for a in c.axis_info[:2]}
    if not c.is_projected or not units <= {"metre", "meter"}:
        raise ConfigError(
            f"{source}: crs {crs!r} is not a projected CRS in metres (units {sorted(units)}); "
            'pass a metric one such as "EPSG:32630" or "utm"'
        )
    code = c.to_epsg()
    return f"EPSG:{code}" if code is not None else c.to_wkt()


@functools.lru_cache(maxsize=16)
def _transformer(crs: str) -> Any:
    _, _, pyproj = require_osm()
    return pyproj.Transformer.from_crs("EPSG:4326", crs, always_xy=True)


def project_lonlat(lonlat: np.ndarray, crs: str) -> np.ndarray:
    """Project (..., 2) (lon, lat) degrees WGS 84 into (..., 2) (x east, y north) metres of
    the metric ``crs``; the transform of the imagery loaders (pyproj, always_xy)."""
    ll = np.asarray(lonlat, dtype=np.float64)
    if ll.ndim == 0 or ll.shape[-1] != 2:
        raise ShapeError(f"lonlat: expected shape (..., 2) = (lon, lat), got {ll.shape}")
    x, y = _transformer(metric_crs(crs)).transform(ll[..., 0], ll[..., 1])
    return np.stack([np.asarray(x, np.float64), np.asarray(y, np.float64)], -1)


def parse_length_m(text: str | None) -> float:
    """Metres from an OSM length tag: "12", "12.5 m", "12,5m", "40'", "40 ft", "5'6\""; NaN
    when absent or not understood (ranges, lists, "~12")."""
    if not text:
        return math.nan
    m = _LENGTH_M.match(text)
    if m:
        return float(m.group(1).replace(",", "."))
    m = _LENGTH_FT.match(text)
    if m:
        return float(m.group(1)) * 0.3048 + float(m.group(2) or 0.0) * 0.0254
    return math.nan


def highway_width(kind: str, tags: Mapping[str, str]) -> tuple[float, str]:
    """(width in metres, source) of a highway: the ``width`` tag ("tag"), else ``lanes`` x
    ``LANE_WIDTH_M`` ("lanes"), else ``HIGHWAY_WIDTH_M[kind]`` or ``DEFAULT_HIGHWAY_WIDTH_M``
    ("default")."""
    width = parse_length_m(tags.get("width"))
    if width > 0:
        return width, "tag"
    lanes = _number(tags.get("lanes"))
    if lanes > 0:
        return lanes * LANE_WIDTH_M, "lanes"
    return HIGHWAY_WIDTH_M.get(kind, DEFAULT_HIGHWAY_WIDTH_M), "default"


def load_osm(path: str | Path, crs: str | None = "utm", include_disused_railways: bool = False) -> OsmMapData:
    """Read an OSM file (.osm, .osm.pbf, .pbf, .osm.gz, .osm.bz2) into ``OsmMapData``.

    ``crs``: "utm" (the WGS 84 / UTM zone of the bounds' centre) or any metric CRS pyproj
    knows (e.g. "EPSG:32630", to match a drive's GNSS frame). None is refused: OSM is
    geographic (degrees). Raises DataFormatError naming the file when it is missing, empty,
    unreadable or holds no nodes, ConfigError for a CRS that is not metric.
    """
    osmium, _, _ = require_osm()
    path = Path(path)
    if crs is None:
        raise ConfigError(f"{path}: OSM coordinates are degrees; pass crs='utm' or a metric CRS such as 'EPSG:32630'")
    if not path.is_file():
        raise DataFormatError(f"{path}: no such OpenStreetMap file")
    if path.stat().st_size == 0:
        raise DataFormatError(f"{path}: the file is empty")
    utm = str(crs).lower() == "utm"
    target = None if utm else metric_crs(crs, str(path))  # refuse a bad CRS before reading
    try:
        raw = _read(path, osmium, include_disused_railways)
    except osmium.InvalidLocationError as exc:
        raise DataFormatError(f"{path}: a node has an invalid location ({exc})") from exc
    except RuntimeError as exc:
        raise DataFormatError(f"{path}: not a readable OpenStreetMap file ({_explain(exc)})") from exc
    if raw.n_nodes == 0:
        raise DataFormatError(f"{path}: no OSM nodes in the file (an empty extract?)")
    lon0, lat0, lon1, lat1 = raw.bounds_lonlat
    if not all(math.isfinite(v) for v in raw.bounds_lonlat):
        raise DataFormatError(f"{path}: no node has a valid location")
    if target is None:
        target = utm_crs((lon0 + lon1) / 2.0, (lat0 + lat1) / 2.0)
    return _assemble(raw, target, path)


# --------------------------------------------------------------------------- reading


@dataclass
class _Raw:
    """What one pass over the file gathers, in lon/lat degrees."""

    n_nodes: int = 0
    bounds_lonlat: tuple[float, float, float, float] = (math.nan,) * 4
    timestamp: str | None = None
    polys: list[dict[str, Any]] = field(default_factory=list)  # collection, kind, ref, tags, rings
    lines: list[dict[str, Any]] = field(default_factory=list)  # collection, kind, ref, tags, points, closed
    trees: list[tuple[float, float]] = field(default_factory=list)
    relations: dict[int, tuple[dict[str, str], list[int]]] = field(default_factory=dict)  # tags, outer ways
    areas: dict[int, list[tuple[np.ndarray, list[np.ndarray]]]] = field(default_factory=dict)
    skipped: dict[str, int] = field(default_factory=lambda: dict.fromkeys(SKIP_KEYS, 0))


def _explain(exc: RuntimeError) -> str:
    text = str(exc)
    if "top-level element: html" in text.lower():
        return f"{text}: an HTML page, e.g. a server's error page saved as .osm"
    if "detect file format" in text:
        return f"{text}: use .osm, .osm.pbf, .pbf, .osm.gz or .osm.bz2"
    return text


def _read(path: Path, osmium: Any, include_disused: bool) -> _Raw:
    """One streaming pass (two for the area assembler's relations) over the file."""
    raw = _Raw()
    processor = osmium.FileProcessor(str(path)).with_areas()
    header = processor.header
    box = header.box()
    has_box = box.valid()
    if has_box:
        bl, tr = box.bottom_left, box.top_right
        raw.bounds_lonlat = (bl.lon, bl.lat, tr.lon, tr.lat)
    raw.timestamp = _header_timestamp(path, header)
    newest = 0.0
    lon_lo = lat_lo = math.inf
    lon_hi = lat_hi = -math.inf
    for obj in processor:
        if obj.is_area():
            if not obj.from_way():
                raw.areas[obj.orig_id()] = [
                    (_ring(outer), [_ring(inner) for inner in obj.inner_rings(outer)]) for outer in obj.outer_rings()
                ]
            continue
        if raw.timestamp is None:
            newest = max(newest, obj.timestamp.timestamp())
        if obj.is_node():
            raw.n_nodes += 1
            loc = obj.location
            if not has_box and loc.valid():
                lon_lo, lon_hi = min(lon_lo, loc.lon), max(lon_hi, loc.lon)
                lat_lo, lat_hi = min(lat_lo, loc.lat), max(lat_hi, loc.lat)
            if obj.tags.get("natural") == "tree" and loc.valid():
                raw.trees.append((loc.lon, loc.lat))
        elif obj.is_way():
            _read_way(obj, raw, osmium, include_disused)
        elif obj.is_relation() and obj.tags.get("type") == "multipolygon":
            outers = [m.ref for m in obj.members if m.type == "w" and m.role in ("outer", "")]
            raw.relations[obj.id] = ({t.k: t.v for t in obj.tags if t.k != "type"}, outers)
    if not has_box and raw.n_nodes:
        raw.bounds_lonlat = (lon_lo, lat_lo, lon_hi, lat_hi)
    if raw.timestamp is None and newest > 0:
        raw.timestamp = _iso(newest)
    return raw


def _header_timestamp(path: Path, header: Any) -> str | None:
    """osm_base of an Overpass XML file, else the header's replication timestamp."""
    for key in ("osmosis_replication_timestamp", "timestamp"):
        value = header.get(key, "")
        if value:
            return value
    head = b""
    try:
        with path.open("rb") as fh:
            magic = fh.read(3)
        opener = gzip.open if magic[:2] == b"\x1f\x8b" else bz2.open if magic == b"BZh" else open
        with opener(path, "rb") as fh:
            head = fh.read(65536)
    except (OSError, EOFError, ValueError) as exc:
        log.debug("%s: could not read the head for osm_base: %s", path, exc)
    m = _OSM_BASE.search(head)
    return m.group(1).decode("ascii", "replace") if m else None


def _iso(seconds: float) -> str:
    return dt.datetime.fromtimestamp(seconds, dt.UTC).strftime("%Y-%m-%dT%H:%M:%SZ")


def _ring(ring: Any) -> np.ndarray:
    """(K, 2) lon/lat of an osmium area ring, without its closing vertex."""
    pts = np.array([(n.lon, n.lat) for n in ring], dtype=np.float64)
    return pts[:-1] if len(pts) > 1 and np.array_equal(pts[0], pts[-1]) else pts


def _way_parts(way: Any, osmium: Any) -> tuple[list[np.ndarray], bool]:
    """The way's located stretches (lon/lat arrays) and whether any node was missing."""
    try:
        return [np.array([(n.lon, n.lat) for n in way.nodes], dtype=np.float64).reshape(-1, 2)], False
    except osmium.InvalidLocationError:
        pass
    parts: list[list[tuple[float, float]]] = [[]]
    for n in way.nodes:
        loc = n.location
        if loc.valid():
            parts[-1].append((loc.lon, loc.lat))
        elif parts[-1]:
            parts.append([])
    return [np.array(p, dtype=np.float64) for p in parts if p], True


def _polygon_targets(tags: Mapping[str, str], relation: bool) -> list[tuple[str, str]]:
    """(collection, kind) of every polygon collection the tags ask for."""
    out: list[tuple[str, str]] = []
    building = tags.get("building")
    if building and building != "no":
        out.append(("buildings", building))
    for key, value, kind in _VEGETATION:
        if tags.get(key) == value:
            out.append(("vegetation", kind))
            break
    if tags.get("amenity") == "parking":
        out.append(("parking", tags.get("parking") or "parking"))
    if tags.get("natural") == "water":
        out.append(("water", tags.get("water") or "water"))
    else:
        for key, value, kind in _WATER:
            if tags.get(key) == value:
                out.append(("water", kind))
                break
    highway = tags.get("highway")
    if tags.get("area:highway"):
        out.append(("highway_areas", tags["area:highway"]))
    elif highway and highway not in HIGHWAY_EXCLUDED and (relation or tags.get("area") == "yes"):
        out.append(("highway_areas", highway))
    return out


def _line_targets(tags: Mapping[str, str], include_disused: bool) -> list[tuple[str, str]]:
    """(collection, kind) of every line collection the tags ask for."""
    out: list[tuple[str, str]] = []
    barrier = tags.get("barrier")
    if barrier and barrier != "no":
        out.append(("barriers", barrier))
    highway = tags.get("highway")
    if highway and highway not in HIGHWAY_EXCLUDED and tags.get("area") != "yes":
        out.append(("highways", highway))
    railway = tags.get("railway")
    if railway in RAILWAY_KINDS or (include_disused and railway in RAILWAY_DISUSED):
        out.append(("railways", railway))
    waterway = tags.get("waterway")
    if waterway in WATERWAY_WIDTH_M:
        out.append(("waterways", waterway))
    if tags.get("natural") == "tree_row":
        out.append(("tree_rows", "tree_row"))
    return out


def _read_way(way: Any, raw: _Raw, osmium: Any, include_disused: bool) -> None:
    if not len(way.tags):
        return
    tags = {t.k: t.v for t in way.tags}
    lines = _line_targets(tags, include_disused)
    polys = _polygon_targets(tags, relation=False) if tags.get("area") != "no" else []
    if not lines and not polys:
        return
    closed = way.is_closed() and len(way.nodes) >= 4
    parts, gaps = _way_parts(way, osmium)
    ref = f"w{way.id}"
    if polys:
        if not closed:
            if not lines:
                raw.skipped["polygon_not_closed"] += 1
                log.debug("%s: open way tagged as an area, dropped", ref)
        elif gaps:
            raw.skipped["polygon_missing_nodes"] += 1
            log.debug("%s: polygon with nodes missing from the file, dropped", ref)
        else:
            ring = parts[0][:-1]
            for collection, kind in polys:
                raw.polys.append({"collection": collection, "kind": kind, "ref": ref, "tags": tags, "rings": [ring]})
    if lines:
        kept = [p for p in parts if len(p) >= 2]
        if gaps:
            raw.skipped["line_split_at_gaps" if kept else "line_dropped"] += 1
        for collection, kind in lines:
            for p in kept:
                raw.lines.append(
                    {
                        "collection": collection,
                        "kind": kind,
                        "ref": ref,
                        "tags": tags,
                        "points": p,
                        "closed": closed and not gaps,
                    }
                )


def _merge_relations(raw: _Raw) -> None:
    """Turn assembled multipolygon relations into polygon records (see the module doc)."""
    by_way: dict[str, list[dict[str, Any]]] = {}
    for rec in raw.polys:
        by_way.setdefault(rec["ref"], []).append(rec)
    dropped: set[int] = set()
    added: list[dict[str, Any]] = []
    for rel_id, (tags, outers) in raw.relations.items():
        targets = _polygon_targets(tags, relation=True)
        rings = raw.areas.get(rel_id)
        if targets and rings is None:
            raw.skipped["relation_unassembled"] += 1
            log.debug("r%d: multipolygon relation could not be assembled, dropped", rel_id)
            continue
        if rings is None:
            continue
        if targets:
            collections = {c for c, _ in targets}
            for way_id in outers:
                for rec in by_way.get(f"w{way_id}", []):
                    if rec["collection"] in collections:
                        dropped.add(id(rec))
            for collection, kind in targets:
                for ext, holes in rings:
                    added.append(
                        {
                            "collection": collection,
                            "kind": kind,
                            "ref": f"r{rel_id}",
                            "tags": tags,
                            "rings": [ext, *holes],
                        }
                    )
        elif len(outers) == 1 and len(rings) == 1 and set(tags) <= _UNTAGGED:  # old style: tags on the way
            for rec in by_way.get(f"w{outers[0]}", []):
                rec["rings"] = [rec["rings"][0], *rings[0][1]]
    raw.polys = [rec for rec in raw.polys if id(rec) not in dropped] + added


# --------------------------------------------------------------------------- projection


def _assemble(raw: _Raw, crs: str, path: Path) -> OsmMapData:
    """Project every coordinate at once and build the feature collections."""
    _merge_relations(raw)
    lon0, lat0, lon1, lat1 = raw.bounds_lonlat
    edge = np.linspace(0.0, 1.0, 33)
    frame = np.concatenate(
        [
            np.stack([lon0 + (lon1 - lon0) * edge, np.full(33, lat0)], -1),
            np.stack([lon0 + (lon1 - lon0) * edge, np.full(33, lat1)], -1),
            np.stack([np.full(33, lon0), lat0 + (lat1 - lat0) * edge], -1),
            np.stack([np.full(33, lon1), lat0 + (lat1 - lat0) * edge], -1),
        ]
    )
    chunks = [frame, np.array(raw.trees, dtype=np.float64).reshape(-1, 2)]
    chunks += [r for rec in raw.polys for r in rec["rings"]] + [rec["points"] for rec in raw.lines]
    sizes = [len(c) for c in chunks]
    xy = project_lonlat(np.concatenate(chunks), crs)
    if not np.isfinite(xy).all():
        raise ConfigError(f"{path}: some coordinates do not project into {crs}")
    pieces = iter(np.split(xy, np.cumsum(sizes)[:-1]))
    box, trees = next(pieces), next(pieces)
    bounds = (float(box[:, 0].min()), float(box[:, 1].min()), float(box[:, 0].max()), float(box[:, 1].max()))

    skipped = dict(raw.skipped)
    out: dict[str, list[Any]] = {name: [] for name in POLYGON_COLLECTIONS + LINE_COLLECTIONS}
    for rec in raw.polys:
        rings = [_clean_ring(next(pieces)) for _ in rec["rings"]]
        if rings[0] is None:
            skipped["polygon_degenerate"] += 1
            continue
        ext = rings[0][0] if rings[0][1] > 0 else rings[0][0][::-1]  # counter-clockwise
        holes = tuple(h if a < 0 else h[::-1] for h, a in (r for r in rings[1:] if r is not None))
        tags = rec["tags"]
        out[rec["collection"]].append(
            OsmPolygon(
                exterior=np.ascontiguousarray(ext),
                holes=tuple(np.ascontiguousarray(h) for h in holes),
                kind=rec["kind"],
                osm_id=rec["ref"],
                height_m=parse_length_m(tags.get("height")),
                min_height_m=parse_length_m(tags.get("min_height")),
                levels=_number(tags.get("building:levels")),
                layer=_layer(tags.get("layer")),
                tags=tags,
            )
        )
    for rec in raw.lines:
        pts = next(pieces)
        keep = np.ones(len(pts), bool)
        keep[1:] = np.any(pts[1:] != pts[:-1], axis=1)  # drop repeated consecutive points
        pts = pts[keep]
        if len(pts) < 2:
            skipped["line_dropped"] += 1
            continue
        out[rec["collection"]].append(_make_line(rec, pts))
    if any(skipped.values()):
        log.info("%s: skipped %s", path.name, {k: v for k, v in skipped.items() if v})
    return OsmMapData(
        crs=crs,
        source=path.name,
        bounds=bounds,
        bounds_lonlat=tuple(float(v) for v in raw.bounds_lonlat),
        timestamp=raw.timestamp,
        trees=np.ascontiguousarray(trees),
        skipped=skipped,
        **{name: tuple(features) for name, features in out.items()},
    )


def _make_line(rec: Mapping[str, Any], pts: np.ndarray) -> OsmLine:
    tags, kind, collection = rec["tags"], rec["kind"], rec["collection"]
    oneway_tag = tags.get("oneway", "")
    oneway, width, source = False, parse_length_m(tags.get("width")), "tag"
    if collection == "highways":
        width, source = highway_width(kind, tags)
        implied = tags.get("junction") in ("roundabout", "circular") or kind in ("motorway", "motorway_link")
        oneway = oneway_tag in ("yes", "true", "1", "-1") or (implied and oneway_tag != "no")
        if oneway_tag == "-1":
            pts = pts[::-1]
    elif not width > 0:
        defaults: Mapping[str, float] = {}
        if collection == "railways":
            defaults = {kind: RAILWAY_WIDTH_M.get(kind, DEFAULT_RAILWAY_WIDTH_M)}
        elif collection == "waterways":
            defaults = WATERWAY_WIDTH_M
        width, source = (defaults[kind], "default") if kind in defaults else (math.nan, "")
    return OsmLine(
        points=np.ascontiguousarray(pts),
        kind=kind,
        osm_id=rec["ref"],
        closed=bool(rec["closed"]),
        width_m=float(width),
        width_source=source,
        height_m=parse_length_m(tags.get("height")),
        lanes=_number(tags.get("lanes")),
        oneway=oneway,
        layer=_layer(tags.get("layer")),
        bridge=tags.get("bridge", "no") != "no",
        tunnel=tags.get("tunnel", "no") != "no",
        tags=tags,
    )


def _clean_ring(ring: np.ndarray) -> tuple[np.ndarray, float] | None:
    """(the ring without repeated consecutive vertices, its signed area in m^2), or None when
    it encloses no area."""
    if len(ring) < 3:
        return None
    keep = np.ones(len(ring), bool)
    keep[1:] = np.any(ring[1:] != ring[:-1], axis=1)
    keep[-1] &= bool(np.any(ring[-1] != ring[0]))
    ring = ring[keep]
    area = signed_ring_area(ring)
    if len(ring) < 3 or abs(area) <= 1e-9:
        return None
    return ring, area


def _number(text: str | None) -> float:
    """A non-negative float tag ("3", "2.5"), NaN otherwise."""
    try:
        value = float(text) if text else math.nan
    except ValueError:
        return math.nan
    return value if math.isfinite(value) and value >= 0 else math.nan


def _layer(text: str | None) -> int:
    """The ``layer`` tag as an int, 0 when absent or not a number."""
    try:
        value = float(text) if text else 0.0
    except ValueError:
        return 0
    return int(value) if math.isfinite(value) else 0
