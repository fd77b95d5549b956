"""A simulated world as an OpenStreetMap map, with the errors real OSM has.

``world_osm_features`` turns a World into the vector features an OSM extract of it would hold
(``rslpf.maps.vector.OsmMapData``, kinds as OSM tags them), and ``render_world_osm`` rasterises
them like a real extract (``rslpf.maps.osm``). The errors, each drawn from the map's own seed:

- **Georeferencing**: the whole map is shifted (1 m per axis, at most 3 m) and turned slightly
  about the world's centre, like mapping traced from misregistered imagery; recorded in
  ``meta["georef_error"]`` as the imagery's is.
- **Footprints** are simplified (Douglas-Peucker, 0.7 m) and each shifted by its own tracing
  error (0.7 m per axis). Fan et al. (2014, Int. J. GIS 28(4), Munich) found OSM building
  footprints offset by about 4 m on average from the cadastre, with shapes close to the
  truth; Brovelli and Zamboni (2018, ISPRS IJGI 7(8), Milan) about 1-2 m once a systematic
  shift is removed: a systematic shift plus metre-level tracing noise, as here.
- **Missing features**: 3% of buildings; most walls, fences and hedges (kept 30%, 15%, 25%);
  mapped trees are a few per cent of the trees there are, street trees (8%) more than others
  (2%), as OSM maps them only where someone bothered. These completeness figures follow the
  content of the Oxford extract in the test data (982 buildings, 338 walls, 69 trees over
  central Oxford: buildings nearly complete, walls and trees sparse); the road network is
  complete, as in UK cities (Barrington-Leigh and Millard-Ball 2017, PLOS ONE 12(8): OSM's
  roads over 80% complete worldwide, near complete in Britain).
- **Roads** carry their class, not their width: the raster buffers each centreline by its
  class's typical width (``rslpf.data.osm``'s table), and centrelines are shifted sideways by
  their own 0.8 m.
- **Woods** are polygons around dense clusters of trees, not trees.
- **An older map**: buildings built after the map (``World.new_buildings``) are absent, those
  demolished since are present. **No cars**, no poles, no kerbs.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass

import cv2
import numpy as np

from ..maps.osm import OsmMap, render_osm_map
from ..maps.vector import OsmLine, OsmMapData, OsmPolygon
from .types import World

__all__ = ["OsmSimConfig", "world_osm_features", "render_world_osm", "ROAD_CLASSES", "HIGHWAY_WIDTH_M"]

#: The OSM highway class of each simulated road kind.
ROAD_CLASSES = {
    "street": "residential",
    "main": "primary",
    "roundabout": "primary",
    "carriageway": "trunk",
    "slip": "trunk_link",
}
#: The typical carriageway width of each OSM class (as ``rslpf.data.osm.HIGHWAY_WIDTH_M``).
HIGHWAY_WIDTH_M = {"residential": 6.0, "primary": 8.0, "trunk": 9.0, "trunk_link": 5.0}
_AREAS = {"car_park": ("parking", "parking"), "garden": ("vegetation", "garden"), "grass": ("vegetation", "grass"),
          "water": ("water", "water")}  # fmt: skip


@dataclass(frozen=True)
class OsmSimConfig:
    """The simulated OSM map's errors (metres, degrees, shares kept)."""

    shift_sigma_m: float = 1.0
    shift_max_m: float = 3.0
    rotation_sigma_deg: float = 0.03
    footprint_tolerance_m: float = 0.7
    footprint_shift_sigma_m: float = 0.7
    road_shift_sigma_m: float = 0.8
    line_shift_sigma_m: float = 0.5
    building_share: float = 0.97
    line_share: tuple[tuple[str, float], ...] = (("wall", 0.30), ("fence", 0.15), ("hedge", 0.25), ("barrier", 0.2))
    street_tree_share: float = 0.08
    tree_share: float = 0.02
    wood_share: float = 0.9
    wood_min_trees: int = 15
    area_share: float = 0.9


def _seed(world: World, seed: int | None) -> int:
    return int(seed) if seed is not None else int(np.random.SeedSequence([world.seed, 7412]).generate_state(1)[0])


def _simplify(ring: np.ndarray, tolerance: float) -> np.ndarray:
    """Douglas-Peucker on a closed ring (metres), keeping at least a triangle."""
    scale = 100.0  # approxPolyDP works in float32; centimetres keep the precision
    c = ring.mean(0)
    pts = ((ring - c) * scale).astype(np.float32).reshape(-1, 1, 2)
    out = cv2.approxPolyDP(pts, tolerance * scale, True).reshape(-1, 2).astype(np.float64) / scale + c
    return out if len(out) >= 3 else ring


def _canopy_labels(world: World, res: float) -> tuple[np.ndarray, np.ndarray, int]:
    """Connected components of the trees' canopies on a ``res`` m grid: (label image, each
    tree's label, number of labels)."""
    t = world.trees
    x0, y0, x1, y1 = world.bounds
    h, w = int(math.ceil((y1 - y0) / res)), int(math.ceil((x1 - x0) / res))
    mask = np.zeros((h, w), np.uint8)
    cols = np.clip(((t.xy[:, 0] - x0) / res).astype(int), 0, w - 1)
    rows = np.clip(((y1 - t.xy[:, 1]) / res).astype(int), 0, h - 1)
    for c, r, rad in zip(cols, rows, t.radius, strict=True):
        cv2.circle(mask, (int(c), int(r)), max(1, int(rad / res + 1.0)), 255, -1)
    n, labels = cv2.connectedComponents(mask, connectivity=8)
    return labels, labels[rows, cols], n


def _woods(world: World, rng: np.random.Generator, cfg: OsmSimConfig) -> tuple[list[OsmPolygon], np.ndarray]:
    """Polygons around dense clusters of trees (at least ``wood_min_trees``, one per 100 m^2 of
    canopy or denser), and which trees stand in them."""
    if len(world.trees) == 0:
        return [], np.zeros(0, bool)
    res = 2.0
    labels, tree_label, n = _canopy_labels(world, res)
    counts = np.bincount(tree_label, minlength=n)
    areas = np.bincount(labels.ravel(), minlength=n) * res * res
    dense = (counts >= cfg.wood_min_trees) & (counts / np.maximum(areas, 1.0) >= 0.01)
    dense[0] = False
    x0, _, _, y1 = world.bounds
    out = []
    for k in np.flatnonzero(dense):
        if rng.random() > cfg.wood_share:
            continue
        contours, _ = cv2.findContours((labels == k).astype(np.uint8), cv2.RETR_EXTERNAL, cv2.CHAIN_APPROX_SIMPLE)
        px = max(contours, key=cv2.contourArea).reshape(-1, 2).astype(np.float64)
        ring = _simplify(np.stack([x0 + (px[:, 0] + 0.5) * res, y1 - (px[:, 1] + 0.5) * res], -1), 3.0)
        out.append(OsmPolygon(ring if _area(ring) > 0 else ring[::-1], (), "wood", f"sw{k}"))
    return out, dense[tree_label]


def _near_roads(world: World, xy: np.ndarray, margin_m: float = 3.5) -> np.ndarray:
    """Whether points (N, 2) lie within ``margin_m`` of a carriageway's edge (street trees)."""
    res = 1.0
    x0, y0, x1, y1 = world.bounds
    h, w = int(math.ceil((y1 - y0) / res)), int(math.ceil((x1 - x0) / res))
    mask = np.zeros((h, w), np.uint8)
    for road in world.roads:
        pts = np.stack([(road.centreline[:, 0] - x0) / res, (y1 - road.centreline[:, 1]) / res], -1)
        thickness = max(1, int(round(road.width + 2 * margin_m) / res))
        cv2.polylines(mask, [np.round(pts).astype(np.int32)], False, 255, thickness)
    cols = np.clip(((xy[:, 0] - x0) / res).astype(int), 0, w - 1)
    rows = np.clip(((y1 - xy[:, 1]) / res).astype(int), 0, h - 1)
    return mask[rows, cols] > 0


def _area(ring: np.ndarray) -> float:
    x, y = ring[:, 0], ring[:, 1]
    return 0.5 * float(np.dot(x, np.roll(y, -1)) - np.dot(y, np.roll(x, -1)))


def _shift_lateral(points: np.ndarray, d: float) -> np.ndarray:
    t = np.gradient(points, axis=0)
    t /= np.maximum(np.linalg.norm(t, axis=1, keepdims=True), 1e-9)
    return points + d * np.stack([-t[:, 1], t[:, 0]], -1)


def world_osm_features(
    world: World, seed: int | None = None, config: OsmSimConfig | None = None
) -> tuple[OsmMapData, dict]:
    """The OSM features of ``world`` in the map's nominal frame, and the map's record (seed,
    config, ``georef_error``): see the module docstring for what is wrong with them."""
    cfg = config or OsmSimConfig()
    seed = _seed(world, seed)
    rng = np.random.default_rng(seed)
    x0, y0, x1, y1 = world.bounds
    centre = np.array([(x0 + x1) / 2, (y0 + y1) / 2])
    shift = np.clip(rng.normal(0.0, cfg.shift_sigma_m, 2), -cfg.shift_max_m, cfg.shift_max_m)
    rot = math.radians(float(rng.normal(0.0, cfg.rotation_sigma_deg)))
    c, s = math.cos(rot), math.sin(rot)
    R = np.array([[c, -s], [s, c]])

    def to_map(xy: np.ndarray) -> np.ndarray:
        return centre + (np.asarray(xy, np.float64) - centre) @ R.T + shift

    buildings = []
    for k, b in enumerate(world.buildings):  # the standing ones and the since demolished: an older map
        if rng.random() > cfg.building_share:
            continue
        ring = _simplify(np.asarray(b.footprint, np.float64), cfg.footprint_tolerance_m)
        ring = ring + rng.normal(0.0, cfg.footprint_shift_sigma_m, 2)
        ring = ring if _area(ring) > 0 else ring[::-1]
        buildings.append(OsmPolygon(to_map(ring), (), "yes", f"sb{k}"))
    shares = dict(cfg.line_share)
    barriers = []
    for k, ln in enumerate(world.lines):
        if rng.random() > shares.get(ln.kind, 0.0):
            continue
        pts = np.asarray(ln.points, np.float64) + rng.normal(0.0, cfg.line_shift_sigma_m, 2)
        kind = "guard_rail" if ln.kind == "barrier" else ln.kind
        barriers.append(OsmLine(to_map(pts), kind, f"sl{k}", closed=bool(np.allclose(pts[0], pts[-1]))))
    highways = []
    for k, road in enumerate(world.roads):
        cls = ROAD_CLASSES.get(road.kind, "unclassified")
        pts = _shift_lateral(np.asarray(road.centreline, np.float64), float(rng.normal(0.0, cfg.road_shift_sigma_m)))
        highways.append(
            OsmLine(to_map(pts), cls, f"sr{k}", width_m=HIGHWAY_WIDTH_M.get(cls, 6.0), width_source="default")
        )
    polygons: dict[str, list[OsmPolygon]] = {"parking": [], "vegetation": [], "water": []}
    for k, a in enumerate(world.areas):
        if a.kind not in _AREAS or rng.random() > cfg.area_share:
            continue
        collection, kind = _AREAS[a.kind]
        ring = np.asarray(a.polygon, np.float64)
        polygons[collection].append(OsmPolygon(to_map(ring if _area(ring) > 0 else ring[::-1]), (), kind, f"sa{k}"))
    woods, in_wood = _woods(world, rng, cfg)
    polygons["vegetation"] += [replace_ring(p, to_map(p.exterior)) for p in woods]
    t = world.trees
    share = np.where(_near_roads(world, t.xy), cfg.street_tree_share, cfg.tree_share)
    share[in_wood] = 0.0
    trees = to_map(t.xy[rng.random(len(t)) < share]) if len(t) else np.zeros((0, 2))
    record = {
        "seed": seed,
        "config": asdict(cfg),
        "georef_error": {
            "dx_m": float(shift[0]),
            "dy_m": float(shift[1]),
            "dtheta_rad": rot,
            "centre_xy": centre.tolist(),
        },
    }
    data = OsmMapData(
        crs="local",
        source=f"sim:{world.kind}:{world.seed}:osm{seed}",
        bounds=(x0, y0, x1, y1),
        bounds_lonlat=(math.nan,) * 4,
        timestamp=None,
        buildings=tuple(buildings),
        vegetation=tuple(polygons["vegetation"]),
        parking=tuple(polygons["parking"]),
        water=tuple(polygons["water"]),
        barriers=tuple(barriers),
        highways=tuple(highways),
        trees=trees,
    )
    return data, record


def replace_ring(polygon: OsmPolygon, exterior: np.ndarray) -> OsmPolygon:
    """``polygon`` with another exterior ring (holes dropped)."""
    return OsmPolygon(exterior, (), polygon.kind, polygon.osm_id)


def render_world_osm(
    world: World, resolution: float = 1.3, seed: int | None = None, config: OsmSimConfig | None = None
) -> OsmMap:
    """``world`` as a rasterised OSM map at ``resolution`` m/px over its bounds (crs "local"),
    its errors recorded in ``meta`` (``georef_error`` as a simulated satellite map's)."""
    from . import SIM_VERSION

    data, record = world_osm_features(world, seed, config)
    meta = {"sim_version": SIM_VERSION, "world_kind": world.kind, "world_seed": int(world.seed), **record}
    return render_osm_map(data, resolution, meta=meta)
