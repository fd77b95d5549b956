"""The real street through the simulator: a World built from an OpenStreetMap extract.

``world_from_osm`` turns the vector features around a real drive into the simulator's world,
so that the radar simulator can render scans at the real poses and they can be set beside
the real scans (``rslpf.sim.real_street``):

- buildings extruded to their tagged ``height``, else ``building:levels`` x 3 m + 1 m of roof,
  else a typical height for their kind (``TYPICAL_HEIGHT_M``: almost nothing near the Oxford
  scans is tagged);
- walls, fences, hedges and other barriers as the simulator's line features, with typical
  heights and thicknesses;
- mapped trees (and tree rows, sampled every 8 m) as canopies;
- what the map does not have, placed as the simulator's urban generator places it: parked cars
  along both kerbs of residential streets, unmapped street trees and lamp posts along the roads,
  all kept clear of the mapped buildings, and front walls and hedges at the back of the footways
  (``rslpf.sim.frontage``) except where a mapped facade stands there;
- roads (their OSM widths) and ground areas (grass, gardens, car parks, water);
- moving traffic, which no map has: ``traffic_lanes`` gives the carriageways' lanes, along which
  ``traffic_snapshot`` draws vehicles on them at the simulated urban drives' density (left-hand
  traffic, as in the urban generator).

Coordinates are local: metres east/north of ``origin`` (the box's centre, rounded to 100 m), so
that the simulator's float32 rasters keep centimetres; ``to_local`` maps UTM poses into them.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass
from functools import partial

import numpy as np

from ..maps.vector import OsmLine, OsmMapData, OsmPolygon
from .cars import concat_cars, parked_car_sets, traffic_cars
from .frontage import FrontageConfig, front_boundaries
from .occupancy import Occupancy
from .polyline import cumulative_length, point_beside, polyline_normals, resample_polyline
from .traffic import TrafficConfig
from .types import Area, Building, CarSet, LineFeature, PointSet, Road, RoadGraph, World

__all__ = ["OsmWorldConfig", "TYPICAL_HEIGHT_M", "world_from_osm", "to_local", "traffic_lanes", "traffic_snapshot"]

#: Heights (m) of untagged buildings by their ``building`` value; "yes" (unspecified) in a
#: British town centre is mostly two- to four-storey.
TYPICAL_HEIGHT_M = {
    "house": 7.5,
    "detached": 7.5,
    "semidetached_house": 7.5,
    "terrace": 8.0,
    "residential": 9.0,
    "apartments": 12.0,
    "yes": 10.0,
    "university": 14.0,
    "college": 14.0,
    "school": 10.0,
    "church": 16.0,
    "chapel": 12.0,
    "commercial": 12.0,
    "retail": 9.0,
    "office": 14.0,
    "hotel": 14.0,
    "garage": 3.0,
    "garages": 3.0,
    "shed": 2.5,
    "roof": 4.0,
}
_LINES = {  # OSM barrier -> (simulator kind, height m, thickness m)
    "wall": ("wall", 2.0, 0.4),
    "city_wall": ("wall", 4.0, 1.0),
    "retaining_wall": ("wall", 1.2, 0.5),
    "fence": ("fence", 1.6, 0.1),
    "gate": ("fence", 1.6, 0.1),
    "hedge": ("hedge", 1.8, 1.0),
    "guard_rail": ("barrier", 0.8, 0.2),
}
_AREAS = {"grass": "grass", "garden": "garden", "park": "grass", "parking": "car_park", "water": "water"}
_STREETS = frozenset({"residential", "unclassified", "living_street", "tertiary"})
_ROADS = frozenset({"primary", "secondary", "tertiary", "trunk", "service", "road"}) | _STREETS


@dataclass(frozen=True)
class OsmWorldConfig:
    """What the map does not hold, placed as the simulator's urban generator places it."""

    level_height_m: float = 3.0
    roof_m: float = 1.0
    parking_occupancy: float = 0.6
    parking_spacing_m: float = 6.0
    street_tree_share: float = 0.4  # streets that get a row of street trees (urban generator)
    street_tree_spacing_m: tuple[float, float] = (9.0, 17.0)
    lamp_spacing_m: tuple[float, float] = (26.0, 36.0)
    tree_radius_m: float = 4.0
    tree_height_m: float = 12.0
    #: moving vehicles per km of road, both directions (the urban drives' TrafficConfig density)
    traffic_per_km: float = TrafficConfig().density_per_km
    #: front boundaries along the footways, as the urban generator gives house fronts (None: none)
    frontage: FrontageConfig | None = FrontageConfig()


def to_local(poses: np.ndarray, origin: np.ndarray) -> np.ndarray:
    """UTM poses (..., 3) or points (..., 2) in the world's local frame (metres from ``origin``)."""
    out = np.array(poses, dtype=np.float64, copy=True)
    out[..., :2] -= origin
    return out


def _width(line: OsmLine) -> float:
    """A highway's carriageway width (m): its mapped width, else a typical 6 m."""
    return float(line.width_m) if np.isfinite(line.width_m) else 6.0


def _carriageways(lines: tuple[OsmLine, ...]) -> list[OsmLine]:
    """The highways vehicles drive on above ground."""
    return [line for line in lines if line.kind in _ROADS and not line.tunnel]


def _height(b: OsmPolygon, cfg: OsmWorldConfig) -> float:
    if np.isfinite(b.height_m) and b.height_m > 0:
        return float(b.height_m)
    if np.isfinite(b.levels) and b.levels > 0:
        return float(b.levels * cfg.level_height_m + cfg.roof_m)
    return TYPICAL_HEIGHT_M.get(b.kind, TYPICAL_HEIGHT_M["yes"])


def _roadside(
    line: OsmLine, occ: Occupancy, rng: np.random.Generator, cfg: OsmWorldConfig, origin: np.ndarray
) -> tuple[list, list, np.ndarray, np.ndarray]:
    """Street trees, lamps and parking slots along one road (local metres)."""
    q = resample_polyline(np.asarray(line.points, np.float64) - origin, 1.0)
    s = cumulative_length(q)
    if s[-1] < 30:
        return [], [], np.zeros((0, 2)), np.zeros(0)
    w = _width(line)
    nrm = polyline_normals(q)
    yaw = np.unwrap(np.arctan2(-nrm[:, 0], nrm[:, 1]))

    at = partial(point_beside, q, s, nrm)  # (arc lengths, lateral m) -> points

    trees, lamps = [], []
    side = 1
    for sl in np.arange(rng.uniform(8, 20), s[-1] - 8, rng.uniform(*cfg.lamp_spacing_m)):
        lamps.append(at(np.array([sl]), side * (w / 2 + 0.45))[0])
        side = -side
    if rng.random() < cfg.street_tree_share:
        spacing = rng.uniform(*cfg.street_tree_spacing_m)
        for side in (1, -1):
            for xy in at(np.arange(rng.uniform(10, 16), s[-1] - 10, spacing), side * (w / 2 + 0.9)):
                if rng.random() < 0.85:
                    trees.append(xy)
    slots_xy, slots_yaw = np.zeros((0, 2)), np.zeros(0)
    if line.kind in _STREETS:
        st = np.arange(rng.uniform(10, 14), s[-1] - 10, cfg.parking_spacing_m)
        parts = [at(st, side * (w / 2 + 1.0)) for side in (1, -1)]
        slots_xy = np.concatenate(parts)
        slots_yaw = np.concatenate([np.interp(st, s, yaw)] * 2)

    def free(p: np.ndarray) -> np.ndarray:
        return occ.points_free(np.asarray(p, np.float64).reshape(-1, 2), Occupancy.BUILDING)

    trees = [t for t in trees if free(t)[0]]
    lamps = [p for p in lamps if free(p)[0]]
    keep = free(slots_xy) if len(slots_xy) else np.zeros(0, bool)
    return trees, lamps, slots_xy[keep], slots_yaw[keep]


Lane = tuple[np.ndarray, float]


def traffic_lanes(
    data: OsmMapData, box: tuple[float, float, float, float], origin: np.ndarray
) -> tuple[list[Lane], list[Lane]]:
    """The driving lanes of the carriageways within ``box`` (``data.crs``), (two-way roads' lanes,
    one-way roads' lanes), each a (polyline in local metres, signed offset m left of it;
    negative: driven against it) as ``rslpf.sim.cars.traffic_cars`` takes them. A two-way road
    has one lane each way a quarter of its width from the centreline (at most 1.75 m), a one-way
    road one on its centreline."""
    two_way, one_way = [], []
    for line in _carriageways(data.within(box).highways):
        q = np.asarray(line.points, np.float64) - origin
        if line.oneway:
            one_way.append((q, 0.0))
        else:
            off = min(_width(line) / 4.0, 1.75)
            two_way += [(q, off), (q, -off)]
    return two_way, one_way


def traffic_snapshot(lanes: tuple[list[Lane], list[Lane]], rng: np.random.Generator, per_km: float) -> CarSet:
    """Moving vehicles frozen in time on ``traffic_lanes``: ``per_km`` vehicles per km of road,
    both directions together."""
    two_way, one_way = lanes
    per_lane_m = per_km / 1000.0
    return concat_cars([traffic_cars(rng, two_way, per_lane_m / 2, 0.07), traffic_cars(rng, one_way, per_lane_m, 0.07)])


def world_from_osm(
    data: OsmMapData,
    box: tuple[float, float, float, float],
    seed: int = 0,
    config: OsmWorldConfig | None = None,
) -> tuple[World, np.ndarray]:
    """The World of the features within ``box`` (x_min, y_min, x_max, y_max in ``data.crs``),
    and its local origin (2,) (see the module docstring). Deterministic by ``seed``."""
    cfg = config or OsmWorldConfig()
    rng = np.random.default_rng([7413, int(seed)])
    region = data.within(box)
    origin = np.round(np.array([(box[0] + box[2]) / 2, (box[1] + box[3]) / 2]) / 100.0) * 100.0
    bounds = (box[0] - origin[0], box[1] - origin[1], box[2] - origin[0], box[3] - origin[1])
    buildings = tuple(
        Building(b.exterior - origin, _height(b, cfg), (0.55, 0.45, 0.40), "flat", "brick") for b in region.buildings
    )
    lines = []
    for ln in region.barriers:
        kind, height, thickness = _LINES.get(ln.kind, ("barrier", 1.0, 0.2))
        lines.append(LineFeature(np.asarray(ln.points, np.float64) - origin, kind, height, thickness))
    roads = tuple(Road(np.asarray(h.points, np.float64) - origin, _width(h), "street") for h in region.highways)
    areas = [Area(p.exterior - origin, _AREAS[p.kind]) for p in region.vegetation + region.parking if p.kind in _AREAS]
    occ = Occupancy(bounds)
    for b in buildings:
        occ.stamp_polygon(b.footprint, Occupancy.BUILDING)
    tree_xy = [t - origin for t in region.trees] + [
        p - origin for r in region.tree_rows for p in resample_polyline(np.asarray(r.points), 8.0)
    ]
    lamps, slots_xy, slots_yaw = [], [], []
    for line in _carriageways(region.highways):
        t, lp, sxy, syaw = _roadside(line, occ, rng, cfg, origin)
        tree_xy += t
        lamps += lp
        slots_xy.append(sxy)
        slots_yaw.append(syaw)
    n = len(tree_xy)
    trees = PointSet(
        np.array(tree_xy, np.float64).reshape(n, 2),
        np.full(n, cfg.tree_radius_m) * rng.uniform(0.7, 1.2, n),
        np.full(n, cfg.tree_height_m) * rng.uniform(0.7, 1.3, n),
        np.full(n, 0.25),
        np.full(n, "broad", dtype="<U8"),
    )
    if cfg.frontage is not None:
        carriageways = [(np.asarray(h.points, np.float64) - origin, _width(h)) for h in _carriageways(region.highways)]
        # a stream of its own, so that every other feature is what it was without them
        lines += front_boundaries(carriageways, bounds, np.random.default_rng([7413, int(seed), 1]), cfg.frontage, occ)
    m = len(lamps)
    poles = PointSet(np.array(lamps).reshape(m, 2), np.full(m, 0.1), np.full(m, 6.5), np.zeros(m), np.full(m, "lamp"))
    sxy = np.concatenate(slots_xy) if slots_xy else np.zeros((0, 2))
    syaw = np.concatenate(slots_yaw) if slots_yaw else np.zeros(0)
    cars, _ = parked_car_sets(rng, sxy, syaw, occupancy=cfg.parking_occupancy)
    graph = RoadGraph(np.zeros((0, 2)), np.zeros((0, 2), np.int64), (), np.zeros(0), np.zeros(0))
    world = World(
        kind="urban",
        seed=int(seed),
        bounds=bounds,
        buildings=buildings,
        roads=roads,
        lines=tuple(lines),
        areas=tuple(areas),
        trees=trees,
        poles=poles,
        cars_drive=concat_cars([cars]),
        cars_imagery=CarSet.empty(),
        road_graph=graph,
        meta={
            "source": data.source,
            "origin": origin.tolist(),
            "crs": data.crs,
            "mapped_trees": int(len(region.trees)),
            "placed_trees": int(n - len(region.trees)),
            "parked_cars": int(len(cars)),
            "untagged_heights": int(
                sum(not (np.isfinite(b.height_m) or np.isfinite(b.levels)) for b in region.buildings)
            ),
            "buildings": len(buildings),
            "config": asdict(cfg),
        },
    )
    return world, origin
