"""Simulated worlds: ``generate_world`` and the geometry helpers its generators share.

A world is vector geometry in metres (x east, y north; see ``rslpf.sim.types``). The urban
(north/central Oxford-like) and highway (rural dual carriageway) generators live in
``rslpf.sim.urban`` and ``rslpf.sim.highway``; both draw every random number from the one
``np.random.Generator`` made from the seed, so a seed gives the same world on any machine.

Per-edge road-graph metadata that ``RoadGraph`` has no field for is kept in ``world.meta``:
``edge_kind`` (road class: "street", "main", "ring", "roundabout", "carriageway", "slip"),
``lane_offset_m`` (left offset of the driving lane's centre from
the edge's polyline, in the direction of travel), ``one_way`` (if true, legal only from
``edges[e, 0]`` to ``edges[e, 1]``).
"""

from __future__ import annotations

import logging
import math
import time
from dataclasses import dataclass, field

import cv2
import numpy as np

from ..errors import ConfigError
from . import SIM_VERSION
from .types import CarSet, RoadGraph, World

__all__ = [
    "WORLD_KINDS",
    "generate_world",
    "polyline_length",
    "cumulative_length",
    "resample_polyline",
    "polyline_normals",
    "offset_polyline",
    "strip_polygon",
    "buffer_polyline",
    "rectangle",
    "ensure_ccw",
    "clip_polygon_to_box",
    "points_in_polygon",
    "Occupancy",
    "RoadGraphBuilder",
    "random_cars",
    "parked_car_sets",
    "traffic_cars",
]

MPH = 0.44704  # metres per second in one mile per hour (UK speed limits)

log = logging.getLogger(__name__)

WORLD_KINDS = ("urban", "highway")


def generate_world(kind: str, seed: int, route_length_m: float | None = None, extent_m: float | None = None) -> World:
    """Generate a world of ``kind`` ("urban" or "highway") from ``seed``.

    ``route_length_m``: the urban road graph holds a simple cycle at least this long
    (default 2800 m, listed in ``meta["loop_nodes"]``); the highway's main line allows a
    one-way drive at least this long (default 6000 m, ``meta["route_nodes"]``).
    ``extent_m``: urban side length / highway lateral width in metres (default: what the
    route needs, at least 1400 m urban and 640 m highway). Raises ConfigError on a bad kind
    or an extent too small for the route.
    """
    if kind not in WORLD_KINDS:
        raise ConfigError(f"generate_world: unknown world kind {kind!r}; expected one of {WORLD_KINDS}")
    if route_length_m is not None and not (math.isfinite(route_length_m) and route_length_m > 0):
        raise ConfigError(f"generate_world: route_length_m must be positive, got {route_length_m}")
    if extent_m is not None and not (math.isfinite(extent_m) and extent_m > 0):
        raise ConfigError(f"generate_world: extent_m must be positive, got {extent_m}")
    start = time.perf_counter()
    rng = np.random.default_rng(seed)
    # Imported here: the generators import this module's helpers.
    if kind == "urban":
        from .urban import generate_urban

        world = generate_urban(rng, int(seed), route_length_m, extent_m)
    else:
        from .highway import generate_highway

        world = generate_highway(rng, int(seed), route_length_m, extent_m)
    world.meta["sim_version"] = SIM_VERSION
    world.meta["seed"] = int(seed)
    world.meta["generation_seconds"] = time.perf_counter() - start
    log.debug("generated %s world seed %d in %.2f s", kind, seed, world.meta["generation_seconds"])
    return world


# --------------------------------------------------------------------------- polylines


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


# --------------------------------------------------------------------------- occupancy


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


# --------------------------------------------------------------------------- road graph


@dataclass
class RoadGraphBuilder:
    """Accumulates nodes and edges; ``build`` drops nodes left without edges."""

    nodes: list[np.ndarray] = field(default_factory=list)
    edges: list[tuple[int, int]] = field(default_factory=list)
    polylines: list[np.ndarray] = field(default_factory=list)
    widths: list[float] = field(default_factory=list)
    speeds: list[float] = field(default_factory=list)
    kinds: list[str] = field(default_factory=list)
    lane_offsets: list[float] = field(default_factory=list)
    one_way: list[bool] = field(default_factory=list)

    def add_node(self, xy: np.ndarray) -> int:
        self.nodes.append(np.asarray(xy, dtype=np.float64).copy())
        return len(self.nodes) - 1

    def add_edge(
        self,
        a: int,
        b: int,
        polyline: np.ndarray,
        width: float,
        speed: float,
        kind: str,
        lane_offset: float,
        one_way: bool = False,
    ) -> int:
        """Edge a -> b; the polyline's ends are snapped onto the two nodes."""
        p = np.array(polyline, dtype=np.float64)
        p[0], p[-1] = self.nodes[a], self.nodes[b]
        self.edges.append((a, b))
        self.polylines.append(p)
        self.widths.append(float(width))
        self.speeds.append(float(speed))
        self.kinds.append(kind)
        self.lane_offsets.append(float(lane_offset))
        self.one_way.append(bool(one_way))
        return len(self.edges) - 1

    def build(self) -> tuple[RoadGraph, np.ndarray, dict]:
        """(graph, old->new node index map (-1 for dropped), per-edge meta)."""
        used = np.zeros(len(self.nodes), dtype=bool)
        for a, b in self.edges:
            used[a] = used[b] = True
        remap = np.full(len(self.nodes), -1, dtype=np.int64)
        remap[used] = np.arange(int(used.sum()))
        nodes = np.array([n for n, u in zip(self.nodes, used, strict=True) if u]).reshape(-1, 2)
        edges = remap[np.array(self.edges, dtype=np.int64).reshape(-1, 2)]
        graph = RoadGraph(
            nodes=nodes,
            edges=edges,
            polylines=tuple(self.polylines),
            widths=np.array(self.widths),
            speed_limits=np.array(self.speeds),
        )
        meta = {
            "edge_kind": list(self.kinds),
            "lane_offset_m": [round(v, 3) for v in self.lane_offsets],
            "one_way": list(self.one_way),
        }
        return graph, remap, meta


# --------------------------------------------------------------------------- vehicles

# Car paint as seen from above (UK fleet: many white, black, grey, silver).
_CAR_COLOURS = np.array(
    [
        [0.92, 0.92, 0.92],
        [0.08, 0.08, 0.09],
        [0.55, 0.56, 0.58],
        [0.75, 0.76, 0.78],
        [0.12, 0.2, 0.45],
        [0.6, 0.08, 0.07],
        [0.25, 0.27, 0.3],
        [0.2, 0.35, 0.25],
        [0.75, 0.6, 0.25],
    ]
)
_CAR_COLOUR_P = np.array([0.22, 0.18, 0.16, 0.14, 0.1, 0.08, 0.06, 0.03, 0.03])


def random_cars(rng: np.random.Generator, xy: np.ndarray, yaw: np.ndarray, lorry_share: float = 0.0) -> CarSet:
    """Cars (and a share of vans/lorries) at the given centres (N, 2) and yaws (N,)."""
    n = len(xy)
    lorry = rng.random(n) < lorry_share
    van = ~lorry & (rng.random(n) < 0.1)
    length = np.where(
        lorry, rng.uniform(10.0, 16.5, n), np.where(van, rng.uniform(5.0, 6.5, n), rng.uniform(3.9, 4.9, n))
    )
    width = np.where(lorry, 2.5, np.where(van, rng.uniform(1.95, 2.1, n), rng.uniform(1.72, 1.9, n)))
    height = np.where(
        lorry, rng.uniform(3.2, 4.0, n), np.where(van, rng.uniform(2.0, 2.6, n), rng.uniform(1.4, 1.65, n))
    )
    colour = _CAR_COLOURS[rng.choice(len(_CAR_COLOURS), n, p=_CAR_COLOUR_P)]
    colour = np.clip(colour * rng.uniform(0.9, 1.1, (n, 1)), 0.0, 1.0)
    colour[lorry] = np.clip(rng.uniform(0.55, 0.95, (int(lorry.sum()), 1)) * [1.0, 1.0, 1.0], 0, 1)
    return CarSet(np.asarray(xy, float).reshape(n, 2), np.asarray(yaw, float), length, width, height, colour)


def _concat_cars(parts: list[CarSet]) -> CarSet:
    parts = [p for p in parts if len(p)]
    if not parts:
        return CarSet.empty()
    return CarSet(
        *(np.concatenate([getattr(p, f) for p in parts]) for f in ("xy", "yaw", "length", "width", "height", "colour"))
    )


def parked_car_sets(
    rng: np.random.Generator,
    slot_xy: np.ndarray,
    slot_yaw: np.ndarray,
    occupancy: float = 0.55,
    same_car: float = 0.33,
    lorry_share: float = 0.0,
) -> tuple[CarSet, CarSet]:
    """(cars on the drive's day, parked cars on the imagery's day) over parking slots.

    Each slot is taken with probability ``occupancy`` on each day; a car present on the
    drive's day is the very same car in the imagery with probability ``same_car``.
    Cars may face either way along a slot's yaw.
    """
    n = len(slot_xy)
    if n == 0:
        return CarSet.empty(), CarSet.empty()
    flip = np.where(rng.random(n) < 0.5, 0.0, np.pi)
    yaw = np.asarray(slot_yaw) + flip
    jitter = rng.normal(0.0, 0.25, (n, 2))
    all_cars = random_cars(rng, np.asarray(slot_xy) + jitter, yaw, lorry_share)
    on_drive = rng.random(n) < occupancy
    kept = on_drive & (rng.random(n) < same_car)
    # Slots not kept from the drive's day fill so that the imagery holds ~as many cars.
    p_other = max(0.0, occupancy - occupancy * same_car) / max(1e-9, 1.0 - occupancy * same_car)
    other = ~kept & (rng.random(n) < p_other)
    redrawn = random_cars(
        rng,
        np.asarray(slot_xy) + rng.normal(0.0, 0.25, (n, 2)),
        np.asarray(slot_yaw) + np.where(rng.random(n) < 0.5, 0.0, np.pi),
        lorry_share,
    )

    def pick(cs: CarSet, m: np.ndarray) -> CarSet:
        return CarSet(cs.xy[m], cs.yaw[m], cs.length[m], cs.width[m], cs.height[m], cs.colour[m])

    drive = pick(all_cars, on_drive)
    imagery = _concat_cars([pick(all_cars, kept), pick(redrawn, other)])
    return drive, imagery


def traffic_cars(
    rng: np.random.Generator,
    lanes: list[tuple[np.ndarray, float]],
    per_metre: float,
    lorry_share: float = 0.05,
    clear_ends_m: float = 12.0,
) -> CarSet:
    """Moving vehicles frozen in time: Poisson along each lane, given as (polyline, signed
    left offset); a negative offset drives against the polyline's direction."""
    xy, yaw = [], []
    for p, offset in lanes:
        s = cumulative_length(p)
        if s[-1] <= 2 * clear_ends_m:
            continue
        k = rng.poisson(per_metre * (s[-1] - 2 * clear_ends_m))
        if k == 0:
            continue
        q = np.sort(rng.uniform(clear_ends_m, s[-1] - clear_ends_m, k))
        pts = np.stack([np.interp(q, s, p[:, 0]), np.interp(q, s, p[:, 1])], -1)
        t = np.stack(
            [
                np.interp(q + 0.5, s, p[:, 0]) - np.interp(q - 0.5, s, p[:, 0]),
                np.interp(q + 0.5, s, p[:, 1]) - np.interp(q - 0.5, s, p[:, 1]),
            ],
            -1,
        )
        heading = np.arctan2(t[:, 1], t[:, 0])
        normal = np.stack([-np.sin(heading), np.cos(heading)], -1)
        xy.append(pts + abs(offset) * np.sign(offset) * normal)
        yaw.append(heading + (np.pi if offset < 0 else 0.0))
    if not xy:
        return CarSet.empty()
    return random_cars(rng, np.concatenate(xy), np.concatenate(yaw), lorry_share)


def concat_cars(parts: list[CarSet]) -> CarSet:
    """One CarSet holding all of ``parts`` in order."""
    return _concat_cars(parts)
