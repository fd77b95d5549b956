"""An Oxford-like town: a warped, jittered street grid inside a ring of main roads.

The street network is a lattice of varied block sizes, bent by a smooth warp, jittered,
with some streets curved and some removed (merging blocks). An outer ring of main roads
carries the long loop that a RobotCar-like drive follows (``meta["loop_nodes"]``); two main
roads cross the town and meet at a roundabout, and another roundabout sits on the ring.
Plots are laid along every street side: Victorian terraces, detached and semi-detached
houses with gardens, college quads, shop rows, flats, parks, car parks and churchyards, with
the fences, walls, hedges, trees, lamps, signs and parked cars that go with them.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass
from functools import partial

import numpy as np
from scipy.sparse import coo_matrix
from scipy.sparse.csgraph import connected_components

from ..errors import ConfigError
from .cars import concat_cars, parked_car_sets, traffic_cars
from .occupancy import Occupancy
from .plot_context import PlotContext
from .polyline import (
    clip_polygon_to_box,
    cumulative_length,
    point_beside,
    polyline_length,
    polyline_normals,
    resample_polyline,
    strip_polygon,
)
from .road_graph import RoadGraphBuilder
from .types import MPH, Area, CarSet, Road, RoadGraph, World
from .urban_plots import fill_frontage

__all__ = ["UrbanParams", "generate_urban"]


@dataclass(frozen=True)
class UrbanParams:
    """Knobs of the urban generator (metres, m/s)."""

    extent_m: float = 1400.0
    ring_margin_m: float = 150.0
    block_spacing_m: tuple[float, float] = (70.0, 145.0)
    warp_m: float = 14.0
    jitter_m: float = 5.0
    removal_share: float = 0.13
    curved_share: float = 0.3
    street_width_parking_m: float = 10.8
    street_width_m: float = 7.6
    main_width_m: float = 11.0
    ring_width_m: float = 12.0
    parking_lane_m: float = 2.1
    roundabout_radius_m: float = 15.0
    roundabout_width_m: float = 8.0
    street_speed: float = 30 * MPH
    ring_speed: float = 40 * MPH
    parking_share: float = 0.65


def _grid_lines(
    lo: float, hi: float, margin: float, spacing: tuple[float, float], rng: np.random.Generator
) -> tuple[np.ndarray, int, int]:
    """Street line coordinates across [lo, hi] and the indices of the two ring lines."""
    ring_lo, ring_hi = lo + margin, hi - margin
    span = ring_hi - ring_lo
    n = max(2, round(span / (0.5 * (spacing[0] + spacing[1]))))
    gaps = rng.uniform(spacing[0], spacing[1], n)
    inner = ring_lo + np.concatenate([[0.0], np.cumsum(gaps * span / gaps.sum())])
    outer_lo = [lo + margin * rng.uniform(0.42, 0.58)] if margin >= 60 else []
    outer_hi = [hi - margin * rng.uniform(0.42, 0.58)] if margin >= 60 else []
    coords = np.concatenate([outer_lo, inner, outer_hi])
    return coords, len(outer_lo), len(outer_lo) + n


def _warp(rng: np.random.Generator, amplitude: float):
    k = rng.uniform(2 * np.pi / 1100.0, 2 * np.pi / 700.0, (3, 2)) * rng.choice([-1, 1], (3, 2))
    phase = rng.uniform(0, 2 * np.pi, (3, 2))
    amp = amplitude / np.sqrt(3.0)

    def f(xy: np.ndarray) -> np.ndarray:
        arg_x = xy[..., 0:1] * k[:, 0] + xy[..., 1:2] * k[:, 1]
        arg_y = xy[..., 1:2] * k[:, 0] - xy[..., 0:1] * k[:, 1]
        return amp * np.stack([np.sin(arg_x + phase[:, 0]).sum(-1), np.sin(arg_y + phase[:, 1]).sum(-1)], -1)

    return f


def _bezier(a: np.ndarray, b: np.ndarray, bend: float, step: float = 4.0) -> np.ndarray:
    """Quadratic curve from a to b whose control point is ``bend`` x length off the chord."""
    d = b - a
    length = float(np.linalg.norm(d))
    n = max(2, int(math.ceil(length / step)) + 1)
    c = 0.5 * (a + b) + bend * length * np.array([-d[1], d[0]]) / max(length, 1e-9)
    t = np.linspace(0.0, 1.0, n)[:, None]
    return (1 - t) ** 2 * a + 2 * (1 - t) * t * c + t**2 * b


def _circle(centre: np.ndarray, r: float, n: int = 40) -> np.ndarray:
    a = np.linspace(0, 2 * np.pi, n, endpoint=False)
    return centre + r * np.stack([np.cos(a), np.sin(a)], -1)


@dataclass
class _Lattice:
    """The warped street lattice: node positions (nx, ny, 2), the ring's node sequence, the
    indices of the two main roads, and the lattice edges (node, node, class)."""

    pos: np.ndarray
    i_lo: int
    i_hi: int
    j_lo: int
    j_hi: int
    i_main: int
    j_main: int
    ring_seq: list[tuple[int, int]]
    edges: list[tuple[int, int, str]]

    @property
    def nx(self) -> int:
        return int(self.pos.shape[0])

    @property
    def ny(self) -> int:
        return int(self.pos.shape[1])

    def nid(self, i: int, j: int) -> int:
        return i * self.ny + j


def _town_extent(route: float, extent_m: float | None, p: UrbanParams) -> tuple[float, float]:
    """(extent, ring margin) in metres for a loop of ``route`` metres; ConfigError if too small."""
    extent = float(extent_m) if extent_m is not None else max(p.extent_m, route / 4 / 0.9 + 2 * p.ring_margin_m)
    margin = min(p.ring_margin_m, 0.2 * extent)
    if 4 * (extent - 2 * margin) * 0.9 < route:
        raise ConfigError(
            f"generate_world('urban'): extent {extent:.0f} m leaves a ring of about "
            f"{4 * (extent - 2 * margin):.0f} m, too short for a {route:.0f} m loop; "
            f"use extent_m >= {route / 4 / 0.9 + 2 * margin:.0f} or a shorter route"
        )
    return extent, margin


def _lattice(rng: np.random.Generator, half: float, margin: float, p: UrbanParams) -> _Lattice:
    """Grid lines, warp and jitter; the ring; lattice edges classed ring / main / street, some
    streets removed (bigger, varied blocks) while the network stays connected."""
    xs, i_lo, i_hi = _grid_lines(-half, half, margin, p.block_spacing_m, rng)
    ys, j_lo, j_hi = _grid_lines(-half, half, margin, p.block_spacing_m, rng)
    nx, ny = len(xs), len(ys)
    i_main = int(rng.integers(i_lo + 1, i_hi)) if i_hi - i_lo >= 2 else i_lo
    j_main = int(rng.integers(j_lo + 1, j_hi)) if j_hi - j_lo >= 2 else j_lo
    warp = _warp(rng, p.warp_m)
    base = np.stack(np.meshgrid(xs, ys, indexing="ij"), -1)  # (nx, ny, 2)
    pos = base + warp(base) + rng.normal(0, p.jitter_m, base.shape)
    pos = np.clip(pos, -half + 25, half - 25)
    ring_seq = (
        [(i, j_lo) for i in range(i_lo, i_hi + 1)]
        + [(i_hi, j) for j in range(j_lo + 1, j_hi + 1)]
        + [(i, j_hi) for i in range(i_hi - 1, i_lo - 1, -1)]
        + [(i_lo, j) for j in range(j_hi - 1, j_lo, -1)]
    )
    lat = _Lattice(pos, i_lo, i_hi, j_lo, j_hi, i_main, j_main, ring_seq, [])
    nid = lat.nid
    on_ring: set[tuple[int, int]] = set()
    for a, b in zip(ring_seq, ring_seq[1:] + ring_seq[:1], strict=True):
        on_ring.add((nid(*a), nid(*b)))
        on_ring.add((nid(*b), nid(*a)))
    edges: list[tuple[int, int, str]] = []
    for i in range(nx):
        for j in range(ny):
            for di, dj in ((1, 0), (0, 1)):
                if i + di >= nx or j + dj >= ny:
                    continue
                a, b = nid(i, j), nid(i + di, j + dj)
                if (a, b) in on_ring:
                    kind = "ring"
                elif (dj == 0 and j == j_main) or (di == 0 and i == i_main):
                    kind = "main"
                else:
                    kind = "street"
                edges.append((a, b, kind))
    n_nodes = nx * ny
    keep = np.ones(len(edges), dtype=bool)
    candidates = [k for k, e in enumerate(edges) if e[2] == "street"]
    rng.shuffle(candidates)
    for k in candidates[: int(p.removal_share * len(edges))]:
        keep[k] = False
        ab = np.array([edges[m][:2] for m in range(len(edges)) if keep[m]])
        adj = coo_matrix((np.ones(len(ab)), (ab[:, 0], ab[:, 1])), shape=(n_nodes, n_nodes))
        if connected_components(adj, directed=False)[0] != 1:
            keep[k] = True
    lat.edges = [e for e, k in zip(edges, keep, strict=True) if k]
    return lat


def _add_stubs(rng: np.random.Generator, lat: _Lattice, gb: RoadGraphBuilder, half: float, margin: float) -> None:
    """The lattice's nodes into ``gb``, and dead-end stubs out to the map's edge from the outer lines."""
    pos, nx, ny, nid = lat.pos, lat.nx, lat.ny, lat.nid
    for i in range(nx):
        for j in range(ny):
            gb.add_node(pos[i, j])
    node_xy = [pos[i, j] for i in range(nx) for j in range(ny)]
    if margin < 60:
        return
    for i in range(1, nx - 1):
        for j, yb in ((0, -half + 1.0), (ny - 1, half - 1.0)):
            if rng.random() < 0.5:
                node_xy.append(np.array([pos[i, j, 0] + rng.normal(0, 3), yb]))
                gb.add_node(node_xy[-1])
                lat.edges.append((nid(i, j), len(node_xy) - 1, "main" if i == lat.i_main else "street"))
    for j in range(1, ny - 1):
        for i, xb in ((0, -half + 1.0), (nx - 1, half - 1.0)):
            if rng.random() < 0.5:
                node_xy.append(np.array([xb, pos[i, j, 1] + rng.normal(0, 3)]))
                gb.add_node(node_xy[-1])
                lat.edges.append((nid(i, j), len(node_xy) - 1, "main" if j == lat.j_main else "street"))


def _centrelines(rng: np.random.Generator, edges: list, gb: RoadGraphBuilder, p: UrbanParams) -> list[np.ndarray]:
    """Gently bent main roads, some clearly curved streets."""
    polys: list[np.ndarray] = []
    for a, b, kind in edges:
        if kind == "street":
            bend = rng.uniform(-0.12, 0.12) if rng.random() < p.curved_share else rng.normal(0, 0.01)
        else:
            bend = rng.uniform(-0.035, 0.035)
        polys.append(_bezier(gb.nodes[a], gb.nodes[b], bend))
    return polys


def _add_roundabouts(lat: _Lattice, polys: list[np.ndarray], gb: RoadGraphBuilder, p: UrbanParams) -> list[dict]:
    """Roundabouts where the main roads cross and where the main east-west road meets the ring:
    the incident edges end at arm nodes on the circle, joined by clockwise arcs (UK)."""
    edges, nid = lat.edges, lat.nid
    roundabouts = []
    for centre in {nid(lat.i_main, lat.j_main), nid(lat.i_hi, lat.j_main)}:
        incident = [k for k, e in enumerate(edges) if centre in e[:2]]
        if len(incident) < 3:
            continue
        c = gb.nodes[centre]
        r = p.roundabout_radius_m
        arms: dict[int, int] = {}
        angles: dict[int, float] = {}
        for k in incident:
            a, b, kind = edges[k]
            q = polys[k] if a == centre else polys[k][::-1]
            s = cumulative_length(q)
            rest = q[s > r + 2.0]
            if len(rest) < 1:
                continue
            d = rest[0] - c
            arm_xy = c + r * d / np.linalg.norm(d)
            arm = gb.add_node(arm_xy)
            other = b if a == centre else a
            arms[other] = arm
            angles[arm] = math.atan2(d[1], d[0])
            q = np.concatenate([arm_xy[None], rest])
            if a == centre:
                edges[k], polys[k] = (arm, b, kind), q
            else:
                edges[k], polys[k] = (a, arm, kind), q[::-1]
        order = sorted(angles, key=lambda m: -angles[m])  # clockwise (UK circulation)
        for m, arm in enumerate(order):
            nxt = order[(m + 1) % len(order)]
            a0, a1 = angles[arm], angles[nxt]
            if a1 >= a0:
                a1 -= 2 * np.pi
            t = np.linspace(a0, a1, max(3, int((a0 - a1) * r / 2.5) + 1))
            edges.append((arm, nxt, "roundabout"))
            polys.append(c + r * np.stack([np.cos(t), np.sin(t)], -1))
        roundabouts.append({"centre_node": centre, "xy": c.tolist(), "radius_m": r, "arms": arms, "order": order})
    return roundabouts


def _add_edges(
    rng: np.random.Generator, edges: list, polys: list[np.ndarray], gb: RoadGraphBuilder, p: UrbanParams
) -> np.ndarray:
    """Widths, speeds and lane offsets per edge into ``gb``; returns which streets have kerbside parking."""
    parking = np.zeros(len(edges), dtype=bool)
    for k, (a, b, kind) in enumerate(edges):
        if kind == "street":
            parking[k] = rng.random() < p.parking_share
            w = p.street_width_parking_m if parking[k] else p.street_width_m
            lane = (w - 2 * p.parking_lane_m) / 4 if parking[k] else w / 4
            gb.add_edge(a, b, polys[k], w, p.street_speed, "street", lane)
        elif kind == "main":
            gb.add_edge(a, b, polys[k], p.main_width_m, p.street_speed, "main", p.main_width_m / 4)
        elif kind == "ring":
            gb.add_edge(a, b, polys[k], p.ring_width_m, p.ring_speed, "ring", p.ring_width_m / 4)
        else:
            gb.add_edge(a, b, polys[k], p.roundabout_width_m, p.street_speed, "roundabout", 0.0, one_way=True)
    return parking


def _ring_loop(
    lat: _Lattice, roundabouts: list[dict], graph: RoadGraph, remap: np.ndarray, route: float, seed: int
) -> tuple[list[int], float]:
    """The loop around the ring (new node indices), through the ring roundabout clockwise, and
    its length; ConfigError when it is shorter than ``route``."""
    by_centre = {rb["centre_node"]: rb for rb in roundabouts}
    seq = [lat.nid(*ij) for ij in lat.ring_seq]
    loop: list[int] = []
    for m, node in enumerate(seq):
        if node in by_centre:
            rb = by_centre[node]
            entry, leave = rb["arms"][seq[m - 1]], rb["arms"][seq[(m + 1) % len(seq)]]
            order = rb["order"]
            k = order.index(entry)
            while True:
                loop.append(order[k])
                if order[k] == leave:
                    break
                k = (k + 1) % len(order)
        else:
            loop.append(node)
    loop_new = [int(remap[v]) for v in loop]
    edge_of = {(int(a), int(b)): k for k, (a, b) in enumerate(graph.edges)}
    loop_len = 0.0
    for a, b in zip(loop_new, loop_new[1:] + loop_new[:1], strict=True):
        k = edge_of.get((a, b), edge_of.get((b, a)))
        if k is None:
            raise ConfigError(f"generate_world('urban', seed={seed}): internal error, loop edge {a}-{b} missing")
        loop_len += polyline_length(graph.polylines[k])
    if loop_len < route:
        raise ConfigError(
            f"generate_world('urban', seed={seed}): the ring loop is {loop_len:.0f} m, shorter than the "
            f"requested {route:.0f} m; use a larger extent_m"
        )
    return loop_new, loop_len


def _ground(
    rng: np.random.Generator,
    graph: RoadGraph,
    edge_meta: dict,
    roundabouts: list[dict],
    occ: Occupancy,
    p: UrbanParams,
) -> tuple[list[Road], list[Area], np.ndarray, list[np.ndarray]]:
    """Carriageways, pavements (verges on the ring), junction aprons and roundabout islands,
    stamped into ``occ``: (roads, areas, pavement width per edge, island tree positions)."""
    roads: list[Road] = []
    areas: list[Area] = []
    pavement_w = np.zeros(len(graph.polylines))
    for k, q in enumerate(graph.polylines):
        kind = edge_meta["edge_kind"][k]
        w = float(graph.widths[k])
        road_kind = {"ring": "main"}.get(kind, kind)
        lanes = 1 if kind == "roundabout" else 2
        roads.append(Road(q, w, road_kind, lanes, markings=kind != "roundabout"))
        pav = {"main": 3.0, "ring": 2.5, "roundabout": 2.0}.get(kind, rng.uniform(1.9, 2.8))
        verge = 3.0 if kind == "ring" else 0.0
        pavement_w[k] = pav + verge
        for side in (1, -1):
            if verge:
                areas.append(Area(strip_polygon(q, side * w / 2, side * (w / 2 + verge)), "grass"))
            areas.append(Area(strip_polygon(q, side * (w / 2 + verge), side * (w / 2 + verge + pav)), "pavement"))
        occ.stamp_polyline(q, w / 2 + pav + verge + 0.3, Occupancy.ROAD)
    degree = np.bincount(graph.edges.ravel(), minlength=len(graph.nodes))
    for v in range(len(graph.nodes)):
        inc = np.nonzero((graph.edges == v).any(1))[0]
        if degree[v] >= 2 and not any(edge_meta["edge_kind"][k] == "roundabout" for k in inc):
            r = float(max(graph.widths[k] / 2 + pavement_w[k] for k in inc))
            areas.append(Area(_circle(graph.nodes[v], r, 24), "pavement"))
            occ.stamp_polygon(_circle(graph.nodes[v], r + 0.5, 24), Occupancy.ROAD)
    island_trees = []
    for rb in roundabouts:
        c = np.array(rb["xy"])
        island = _circle(c, rb["radius_m"] - p.roundabout_width_m / 2 - 0.3, 48)
        areas.append(Area(island, "grass"))
        occ.stamp_polygon(_circle(c, rb["radius_m"] + 0.5, 48), Occupancy.ROAD)
        island_trees.append(c + rng.normal(0, 1.5, 2))
    return roads, areas, pavement_w, island_trees


def _street_furniture(
    ctx: PlotContext, graph: RoadGraph, edge_meta: dict, parking: np.ndarray, p: UrbanParams
) -> tuple[np.ndarray, np.ndarray]:
    """Lamps, signs and street trees along every street; returns the kerbside parking slots
    (positions (N, 2) m, yaws (N,) rad)."""
    rng = ctx.rng
    street_slots_xy, street_slots_yaw = [], []
    for k, q0 in enumerate(graph.polylines):
        kind = edge_meta["edge_kind"][k]
        if kind == "roundabout":
            continue
        q = resample_polyline(q0, 1.0)
        w = float(graph.widths[k])
        s = cumulative_length(q)
        nrm = polyline_normals(q)
        tangent = np.stack([nrm[:, 1], -nrm[:, 0]], -1)
        yaw = np.arctan2(tangent[:, 1], tangent[:, 0])

        at = partial(point_beside, q, s, nrm)  # (arc lengths, lateral m) -> points

        if s[-1] < 30:
            continue
        side_lamp = 1
        for sl in np.arange(rng.uniform(8, 20), s[-1] - 8, rng.uniform(26, 36)):
            ctx.add_pole(at(np.array([sl]), side_lamp * (w / 2 + 0.45))[0], "lamp", 10.0 if kind != "street" else 6.5)
            side_lamp = -side_lamp
        for end_s, side in ((9.0, -1), (s[-1] - 9.0, 1)):
            if rng.random() < 0.4:
                ctx.add_pole(at(np.array([end_s]), side * (w / 2 + 0.5))[0], "sign", rng.uniform(2.2, 3.2))
        if rng.random() < (0.75 if kind != "street" else 0.4):
            spacing = rng.uniform(9, 17)
            lateral = w / 2 + (1.5 if kind == "ring" else 0.9)
            for side in (1, -1):
                st = np.arange(rng.uniform(10, 16), s[-1] - 10, spacing)
                for xy in at(st, side * lateral):
                    if rng.random() < 0.85:
                        ctx.add_tree(xy, rng.uniform(2.5, 5.0), rng.uniform(7, 16), check=False, kind="street")
        if parking[k]:
            for side in (1, -1):
                st = np.arange(rng.uniform(10, 14), s[-1] - 10, rng.uniform(5.7, 6.3))
                st = st[rng.random(len(st)) > 0.15]
                street_slots_xy.append(at(st, side * (w / 2 - p.parking_lane_m / 2)))
                street_slots_yaw.append(np.interp(st, s, np.unwrap(yaw)))
    sxy = np.concatenate(street_slots_xy) if street_slots_xy else np.zeros((0, 2))
    syaw = np.concatenate(street_slots_yaw) if street_slots_yaw else np.zeros(0)
    return sxy, syaw


def _vehicles(
    ctx: PlotContext, kerb_slots: tuple[np.ndarray, np.ndarray], graph: RoadGraph, edge_meta: dict
) -> tuple[CarSet, CarSet, CarSet]:
    """(parked cars on the drive's day, cars in the imagery (parked and traffic), the imagery's traffic)."""
    rng = ctx.rng
    kerb_drive, kerb_img = parked_car_sets(rng, *kerb_slots, occupancy=0.6)
    drive_d, drive_i = parked_car_sets(rng, *ctx.slots("driveway"), occupancy=0.65, same_car=0.45)
    park_d, park_i = parked_car_sets(rng, *ctx.slots("car_park"), occupancy=0.5, same_car=0.2)
    lanes = []
    for k, q in enumerate(graph.polylines):
        off = edge_meta["lane_offset_m"][k]
        lanes.append((q, off if off > 0 else 0.01))
        if not edge_meta["one_way"][k]:
            lanes.append((q, -off))
    traffic = traffic_cars(rng, lanes, per_metre=1 / 120.0, lorry_share=0.03)
    return concat_cars([kerb_drive, drive_d, park_d]), concat_cars([kerb_img, drive_i, park_i, traffic]), traffic


def generate_urban(
    rng: np.random.Generator,
    seed: int,
    route_length_m: float | None,
    extent_m: float | None,
    params: UrbanParams | None = None,
) -> World:
    """An urban World (see the module docstring); ``rng`` drives every random choice, in the
    order of the phases below."""
    route = 2800.0 if route_length_m is None else float(route_length_m)
    p = params or UrbanParams()
    extent, margin = _town_extent(route, extent_m, p)
    half = extent / 2
    bounds = (-half, -half, half, half)

    lat = _lattice(rng, half, margin, p)
    gb = RoadGraphBuilder()
    _add_stubs(rng, lat, gb, half, margin)
    polys = _centrelines(rng, lat.edges, gb, p)
    roundabouts = _add_roundabouts(lat, polys, gb, p)
    parking = _add_edges(rng, lat.edges, polys, gb, p)
    graph, remap, edge_meta = gb.build()
    loop_new, loop_len = _ring_loop(lat, roundabouts, graph, remap, route, seed)

    occ = Occupancy(bounds)
    roads, areas, pavement_w, island_trees = _ground(rng, graph, edge_meta, roundabouts, occ, p)

    # Plots along every street side, then street furniture and parked cars.
    centre = np.array([rng.uniform(-0.2, 0.2), rng.uniform(-0.35, -0.1)]) * extent
    ctx = PlotContext(rng, occ, bounds, centre, 0.38 * extent)
    for t in island_trees:
        ctx.add_tree(t, rng.uniform(3, 5), rng.uniform(7, 12), check=False)
    for k in rng.permutation(len(graph.polylines)):
        kind = edge_meta["edge_kind"][k]
        if kind == "roundabout":
            continue
        q = resample_polyline(graph.polylines[k], 1.0)
        offset = float(graph.widths[k]) / 2 + pavement_w[k]
        for side in (1, -1):
            fill_frontage(ctx, q, offset, side, kind)
    kerb_slots = _street_furniture(ctx, graph, edge_meta, parking, p)
    ctx.add_backland_trees(extent * extent / 380.0)
    cars_drive, cars_imagery, traffic = _vehicles(ctx, kerb_slots, graph, edge_meta)

    removed, new_buildings = ctx.changes(rng.integers(3, 8), rng.integers(3, 8))
    tree_growth = float(rng.uniform(1.05, 1.15))
    areas = [
        Area(c, a.kind, a.colour) for a in areas + ctx.areas if len(c := clip_polygon_to_box(a.polygon, bounds)) >= 3
    ]
    meta = {
        "params": asdict(p),
        "extent_m": extent,
        "ring_margin_m": margin,
        "route_length_m": route,
        "loop_nodes": loop_new,
        "loop_length_m": round(loop_len, 2),
        "town_centre_xy": centre.tolist(),
        "roundabouts": [
            {"xy": rb["xy"], "radius_m": rb["radius_m"], "arm_nodes": [int(remap[a]) for a in rb["order"]]}
            for rb in roundabouts
        ],
        "parking_lane_m": p.parking_lane_m,
        "edge_parking": [bool(v) for v in parking],
        "cars_imagery_traffic": len(traffic),
        "counts": {},
        **edge_meta,
    }
    world = World(
        kind="urban",
        seed=seed,
        bounds=bounds,
        buildings=tuple(ctx.buildings),
        roads=tuple(roads),
        lines=tuple(ctx.lines),
        areas=tuple(areas),
        trees=ctx.trees(),
        poles=ctx.poles(),
        cars_drive=cars_drive,
        cars_imagery=cars_imagery,
        road_graph=graph,
        new_buildings=tuple(new_buildings),
        removed_building_ids=tuple(int(v) for v in removed),
        tree_growth=tree_growth,
        meta=meta,
    )
    meta["counts"] = {
        "buildings": len(world.buildings),
        "lines": len(world.lines),
        "areas": len(world.areas),
        "trees": len(world.trees),
        "poles": len(world.poles),
        "cars_drive": len(cars_drive),
        "cars_imagery": len(cars_imagery),
        "nodes": len(graph.nodes),
        "edges": len(graph.edges),
    }
    return world
