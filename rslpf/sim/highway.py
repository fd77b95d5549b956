"""A rural dual carriageway: long gentle curves through fields, hedgerows and farms.

The main line runs west to east across the whole map (its end nodes are on the map's edge);
its graph edges follow the central reservation, and traffic keeps to the left carriageway
(``meta["lane_offset_m"]`` is lane 1's centre, left of the reservation). Grade-separated
junctions carry a side road over the main line on a bridge, with four one-way slip roads
(a diamond). Around it: verges with hedges or fences, fields in per-field colours with
hedgerows, hedgerow trees, tree lines and small woods, farms with barns and yards, lay-bys
with parked lorries, marker posts, signs and junction lighting.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass

import numpy as np

from .plot_context import ROOFS, PlotContext
from .types import Area, LineFeature, Road, World
from .world import (
    MPH,
    Occupancy,
    RoadGraphBuilder,
    clip_polygon_to_box,
    concat_cars,
    parked_car_sets,
    points_in_polygon,
    polyline_length,
    traffic_cars,
)

__all__ = ["HighwayParams", "generate_highway"]



@dataclass(frozen=True)
class HighwayParams:
    """Knobs of the highway generator (metres, m/s)."""

    lateral_half_width_m: float = 320.0
    end_margin_m: float = 300.0
    reservation_m: float = 2.5
    inner_strip_m: float = 0.7
    lane_m: float = 3.65
    outer_strip_m: float = 1.0
    speed: float = 70 * MPH
    side_road_speed: float = 50 * MPH
    slip_speed: float = 40 * MPH
    side_road_width_m: float = 7.3
    slip_width_m: float = 5.5
    junction_spacing_m: float = 1800.0
    slip_length_m: float = 300.0

    @property
    def half_width(self) -> float:
        """Centre of the reservation to the outer edge of a carriageway."""
        return self.reservation_m / 2 + self.inner_strip_m + 2 * self.lane_m + self.outer_strip_m


class _MainLine:
    """The main line's centre (central reservation) and its (s, n) frame, n to the left."""

    def __init__(self, rng: np.random.Generator, length: float, step: float = 5.0):
        s = np.linspace(0.0, length, int(math.ceil(length / step)) + 1)
        a = rng.uniform(0.04, 0.12, 3)
        lam = rng.uniform(1500, 4000, 3)
        phase = rng.uniform(0, 2 * np.pi, 3)
        ramp = np.clip(np.minimum(s, length - s) / 400.0, 0, 1)
        window = ramp * ramp * (3 - 2 * ramp)  # straight at both ends
        theta = window * np.sum(a[:, None] * np.sin(2 * np.pi * s[None] / lam[:, None] + phase[:, None]), 0)
        ds = np.diff(s)
        mid = 0.5 * (theta[1:] + theta[:-1])
        x = np.concatenate([[0.0], np.cumsum(ds * np.cos(mid))])
        y = np.concatenate([[0.0], np.cumsum(ds * np.sin(mid))])
        self.s, self.length = s, length
        self.xy = np.stack([x - 0.5 * x[-1], y - 0.5 * (y.max() + y.min())], -1)
        self.tangent = np.stack([np.cos(theta), np.sin(theta)], -1)
        self.normal = np.stack([-np.sin(theta), np.cos(theta)], -1)
        self.max_curvature = float(np.max(np.abs(np.diff(theta) / ds)))

    def at(self, s: np.ndarray | float, n: np.ndarray | float = 0.0) -> np.ndarray:
        """World points of (s, n), extrapolated straight beyond the ends."""
        s, n = np.broadcast_arrays(np.asarray(s, float), np.asarray(n, float))
        sc = np.clip(s, 0.0, self.length)
        c = np.stack([np.interp(sc, self.s, self.xy[:, k]) for k in range(2)], -1)
        t = np.stack([np.interp(sc, self.s, self.tangent[:, k]) for k in range(2)], -1)
        nn = np.stack([np.interp(sc, self.s, self.normal[:, k]) for k in range(2)], -1)
        return c + (s - sc)[..., None] * t + n[..., None] * nn

    def frame(self, s: float) -> tuple[np.ndarray, np.ndarray]:
        """(tangent, left normal) at s."""
        t = np.array([np.interp(s, self.s, self.tangent[:, k]) for k in range(2)])
        t /= np.linalg.norm(t)
        return t, np.array([-t[1], t[0]])

    def strip(self, s0: float, s1: float, n0: float, n1: float, step: float = 10.0) -> np.ndarray:
        s = np.linspace(s0, s1, max(2, int(abs(s1 - s0) / step) + 1))
        return np.concatenate([self.at(s, n0), self.at(s[::-1], n1)])


def _cubic(p0: np.ndarray, p1: np.ndarray, p2: np.ndarray, p3: np.ndarray, n: int) -> np.ndarray:
    t = np.linspace(0, 1, n)[:, None]
    return (1 - t) ** 3 * p0 + 3 * (1 - t) ** 2 * t * p1 + 3 * (1 - t) * t**2 * p2 + t**3 * p3


def _slip(
    ml: _MainLine, s0: float, toward: float, side: int, target: np.ndarray, n_out: float
) -> tuple[np.ndarray, int]:
    """Slip-road centreline from the main line at s0 (on the reservation) to ``target``;
    and the index from which it is clear of the carriageway (for drawing)."""
    taper = 110.0
    t = np.linspace(0, 1, 23)
    ramp = t * t * (3 - 2 * t)
    head = ml.at(s0 + toward * taper * t, side * n_out * ramp)
    tan, _ = ml.frame(s0 + toward * taper)
    d = toward * tan
    ell = 0.4 * float(np.linalg.norm(target - head[-1]))
    tail = _cubic(head[-1], head[-1] + ell * d, target - ell * d, target, 40)
    line = np.concatenate([head, tail[1:]])
    clear = int(np.argmax(side * ramp * n_out >= 8.5))
    return line, clear


def generate_highway(
    rng: np.random.Generator,
    seed: int,
    route_length_m: float | None,
    extent_m: float | None,
    params: HighwayParams | None = None,
) -> World:
    """A highway World (see the module docstring); ``rng`` drives every random choice."""
    p = params or HighwayParams()
    route = 6000.0 if route_length_m is None else float(route_length_m)
    lateral = p.lateral_half_width_m if extent_m is None else float(extent_m) / 2
    length = route + 2 * p.end_margin_m
    ml = _MainLine(rng, length)
    hw = p.half_width
    x0, x1 = float(ml.xy[0, 0]), float(ml.xy[-1, 0])
    bounds = (x0, float(ml.xy[:, 1].min()) - lateral, x1, float(ml.xy[:, 1].max()) + lateral)
    occ = Occupancy(bounds, resolution=0.5)
    ctx = PlotContext(rng, occ, bounds, np.zeros(2), 1.0)
    gb = RoadGraphBuilder()
    roads: list[Road] = []
    areas: list[Area] = []
    lane1 = p.reservation_m / 2 + p.inner_strip_m + 1.5 * p.lane_m

    # Junction positions and main-line nodes.
    n_junctions = int(max(1 if length >= 1500 else 0, round((length - 1400) / p.junction_spacing_m)))
    centres = 700 + (np.arange(n_junctions) + 0.5) / max(n_junctions, 1) * (length - 1400)
    if n_junctions > 1:
        centres += rng.uniform(-150, 150, n_junctions)
    cuts = sorted({0.0, length, *(c + d for c in centres for d in (-p.slip_length_m, p.slip_length_m))})
    main_nodes = {sv: gb.add_node(ml.at(sv)) for sv in cuts}
    route_nodes = [main_nodes[sv] for sv in cuts]
    for a, b in zip(cuts[:-1], cuts[1:], strict=True):
        s = np.concatenate([[a], ml.s[(ml.s > a) & (ml.s < b)], [b]])
        gb.add_edge(main_nodes[a], main_nodes[b], ml.at(s), 2 * hw, p.speed, "carriageway", lane1)
    carriage_w = p.inner_strip_m + 2 * p.lane_m + p.outer_strip_m
    for side in (1, -1):
        line = ml.at(ml.s, side * (hw - carriage_w / 2))
        line[:, 0] = np.clip(line[:, 0], x0, x1)
        roads.append(Road(line if side > 0 else line[::-1], carriage_w, "carriageway", 2, True))
    areas.append(Area(ml.strip(0, length, -p.reservation_m / 2, p.reservation_m / 2), "grass"))
    verge = {1: rng.uniform(7, 14), -1: rng.uniform(7, 14)}
    for side in (1, -1):
        areas.append(Area(ml.strip(0, length, side * hw, side * (hw + verge[side])), "grass"))
        occ.stamp_polygon(ml.strip(-20, length + 20, 0, side * (hw + verge[side] - 0.5)), Occupancy.ROAD)
    ctx.add_line(ml.at(ml.s), "barrier", 0.8, 0.3)

    # Junctions: side road on a bridge, four one-way slips (a diamond).
    bridges, slips_meta = [], []
    n_out = hw + 0.8 + p.slip_width_m / 2
    for c in centres:
        tan, nrm = ml.frame(c)
        beta = rng.uniform(-0.3, 0.3)
        u = math.cos(beta) * nrm + math.sin(beta) * tan
        cross = ml.at(c)
        cos_un = float(u @ nrm)
        t_ends = []  # where the side road leaves the map, 1 m inside
        for sign in (1, -1):
            lim = []
            for axis, lo, hi in ((0, bounds[0], bounds[2]), (1, bounds[1], bounds[3])):
                if abs(u[axis]) > 1e-9:
                    edge = hi if sign * u[axis] > 0 else lo
                    lim.append((edge - cross[axis]) / (sign * u[axis]))
            t_ends.append(sign * (min(lim) - 1.0))
        t_side = 55.0 / cos_un
        pts = {
            "north_end": cross + t_ends[0] * u,
            "north": cross + t_side * u,
            "south": cross - t_side * u,
            "south_end": cross + t_ends[1] * u,
        }
        ids = {k: gb.add_node(v) for k, v in pts.items()}
        lane_side = p.side_road_width_m / 4
        for a, b in (("south_end", "south"), ("south", "north"), ("north", "north_end")):
            seg = np.linspace(pts[a], pts[b], max(2, int(np.linalg.norm(pts[b] - pts[a]) / 5) + 1))
            gb.add_edge(ids[a], ids[b], seg, p.side_road_width_m, p.side_road_speed, "main", lane_side)
        side_line = np.linspace(pts["south_end"], pts["north_end"], 200)
        roads.append(Road(side_line, p.side_road_width_m, "main", 2, True))
        occ.stamp_polyline(side_line, p.side_road_width_m / 2 + 2.5, Occupancy.ROAD)
        span = (hw + 4) / cos_un
        for side in (1, -1):
            edge = cross + side * (p.side_road_width_m / 2 + 0.5) * np.array([-u[1], u[0]])
            ctx.lines.append(_line(np.stack([edge - span * u, edge + span * u]), "wall", 7.5, 0.5))
        ctx.lines.append(_line(np.stack([cross - 1.5 * u, cross + 1.5 * u]), "wall", 6.0, 1.2))
        bridges.append({"xy": cross.tolist(), "side_road_dir": u.tolist(), "deck_height_m": 6.5})
        for side, end in ((1, "north"), (-1, "south")):
            # Eastbound traffic uses the north carriageway: it leaves before the bridge.
            off_s, on_s = (
                (c - p.slip_length_m, c + p.slip_length_m)
                if side > 0
                else (c + p.slip_length_m, c - p.slip_length_m)
            )
            for s0, leaving in ((off_s, True), (on_s, False)):
                line, clear = _slip(ml, s0, math.copysign(1.0, c - s0), side, pts[end], n_out)
                draw = line[clear:]
                if leaving:
                    gb.add_edge(
                        main_nodes[s0],
                        ids[end],
                        line,
                        p.slip_width_m,
                        p.slip_speed,
                        "slip",
                        0.0,
                        one_way=True,
                    )
                else:
                    gb.add_edge(
                        ids[end],
                        main_nodes[s0],
                        line[::-1],
                        p.slip_width_m,
                        p.slip_speed,
                        "slip",
                        0.0,
                        one_way=True,
                    )
                    draw = draw[::-1]
                roads.append(Road(draw, p.slip_width_m, "slip", 1, True))
                occ.stamp_polyline(draw, p.slip_width_m / 2 + 2.0, Occupancy.ROAD)
                slips_meta.append({"from_main": bool(leaving), "side": int(side), "s_main_m": float(s0)})
                for q in draw[5::9]:
                    ctx.add_pole(q + 4.5 * _left(draw, q), "lamp", 10.0)
        for s_l in np.arange(c - 340, c + 341, 40.0):
            ctx.add_pole(ml.at(s_l, 0.6), "lamp", 12.0)
        for side in (1, -1):
            ctx.lines.append(
                _line(ml.at(np.linspace(c - 60, c + 60, 13), side * (hw + 0.8)), "barrier", 0.8, 0.3)
            )
            for dist in (800.0, 400.0):
                ctx.add_pole(ml.at(c - side * dist, side * (hw + 2.5)), "sign", 4.0)

    # Lay-bys with parked lorries, clear of the junctions.
    lay_xy, lay_yaw = [], []
    for side in (1, -1):
        for _ in range(int(rng.integers(0, 3))):
            s_l = rng.uniform(500, length - 600)
            if len(centres) and np.min(np.abs(centres - s_l)) < 600:
                continue
            areas.append(Area(ml.strip(s_l, s_l + 90, side * hw, side * (hw + 4.0), 5.0), "car_park"))
            for sv in np.arange(s_l + 10, s_l + 85, 16.0):
                tan, _ = ml.frame(sv)
                lay_xy.append(ml.at(sv, side * (hw + 2.0)))
                lay_yaw.append(math.atan2(tan[1], tan[0]) + (0 if side > 0 else math.pi))

    # Farms (before the fields, whose hedges then avoid them).
    farm_slots = []
    for _ in range(max(1, int(length // 1500))):
        for _attempt in range(30):
            side = 1 if rng.random() < 0.5 else -1
            s_f, n_f = rng.uniform(200, length - 200), side * rng.uniform(90, max(100, lateral - 70))
            yard_c = ml.at(s_f, n_f)
            tan, _ = ml.frame(s_f)
            yaw = math.atan2(tan[1], tan[0]) + rng.uniform(-0.3, 0.3)
            ux = np.array([math.cos(yaw), math.sin(yaw)])
            uy = np.array([-ux[1], ux[0]])
            a, b = rng.uniform(40, 70), rng.uniform(30, 50)
            yard = _box(yard_c, ux, uy, a / 2, b / 2)
            if not occ.polygon_is_free(
                _box(yard_c, ux, uy, a / 2 + 35, b / 2 + 35), Occupancy.ROAD | Occupancy.LOT
            ):
                continue
            occ.stamp_polygon(_box(yard_c, ux, uy, a / 2 + 8, b / 2 + 8), Occupancy.LOT)
            areas.append(
                Area(
                    yard,
                    "car_park",
                    tuple(float(v) for v in rng.uniform(0.5, 0.6) * np.array([1, 0.98, 0.94])),
                )
            )
            along = -a / 2
            for _ in range(int(rng.integers(2, 5))):
                ln, wd = rng.uniform(12, 32), rng.uniform(8, 16)
                if along + ln > a / 2:
                    break
                c_b = yard_c + ux * (along + ln / 2) + uy * (b / 2 - wd / 2)
                roof = ROOFS[str(rng.choice(["light_metal", "green_metal", "dark", "concrete"]))]
                ctx.add_building(
                    _box(c_b, ux, uy, ln / 2, wd / 2), rng.uniform(5, 9), roof, "gable", "metal", tag="barn"
                )
                along += ln + rng.uniform(3, 8)
            house_c = yard_c - uy * (b / 2 + 9) + ux * rng.uniform(-a / 3, a / 3)
            ctx.add_building(
                _box(house_c, ux, uy, rng.uniform(5, 7), rng.uniform(4, 5)),
                rng.uniform(7, 9),
                ctx.roof((["slate", "red_tile"], [0.6, 0.4])),
                "gable",
                "brick",
                tag="house",
            )
            for _ in range(int(rng.integers(3, 9))):
                ctx.add_tree(house_c + rng.normal(0, 12, 2), rng.uniform(3, 6), rng.uniform(8, 16))
            for _ in range(int(rng.integers(2, 6))):
                farm_slots.append(yard_c + ux * rng.uniform(-a / 3, a / 3) - uy * (b / 2 - 4))
            break

    # Fields in bands either side, with hedgerows, hedgerow trees, tree lines and woods.
    field_colours = np.array(
        [
            [0.33, 0.43, 0.22],
            [0.4, 0.5, 0.24],
            [0.7, 0.64, 0.4],
            [0.46, 0.39, 0.3],
            [0.62, 0.56, 0.4],
            [0.36, 0.46, 0.27],
        ]
    )
    n_max = lateral + float(np.ptp(ml.xy[:, 1])) + 80.0
    for side in (1, -1):
        n_verge = hw + verge[side]
        ctx.add_line(
            ml.at(ml.s, side * (n_verge + 0.4)),
            "hedge" if rng.random() < 0.6 else "fence",
            rng.uniform(1.5, 3.0),
            rng.uniform(1.0, 2.0),
        )
        s_belt = rng.uniform(0, 300)
        while s_belt < length:  # belts of trees planted along the road
            run = rng.uniform(80, 400)
            if rng.random() < 0.35:
                for sv in np.arange(s_belt, min(s_belt + run, length), rng.uniform(5, 8)):
                    for _ in range(int(rng.integers(1, 3))):
                        q = ml.at(sv + rng.normal(0, 1.5), side * (n_verge + rng.uniform(1.5, 9)))
                        ctx.add_tree(q, rng.uniform(2.5, 5), rng.uniform(7, 16), kind="broad")
            s_belt += run
        lo = n_verge
        lo_wobble = (0.0, 1.0, 0.0)
        while lo < n_max:
            hi = lo + rng.uniform(90, 230)
            hi_wobble = (rng.uniform(0, 12), rng.uniform(300, 900), rng.uniform(0, 2 * np.pi))
            breaks = np.cumsum(np.concatenate([[-60.0], rng.uniform(110, 330, int(length / 100) + 4)]))
            breaks = breaks[breaks < length + 400]
            slant = rng.uniform(-0.3, 0.3, len(breaks))
            for k in range(len(breaks) - 1):
                poly, top, right = _field(
                    ml, breaks[k], breaks[k + 1], slant[k], slant[k + 1], lo, hi, lo_wobble, hi_wobble, side
                )
                wood = rng.random() < 0.07
                colour = field_colours[rng.integers(len(field_colours))] * rng.uniform(0.9, 1.1, 3) ** 0.5
                areas.append(
                    Area(
                        poly,
                        "grass" if wood else "field",
                        (0.2, 0.27, 0.14) if wood else tuple(float(v) for v in colour),
                    )
                )
                if wood:
                    _wood(ctx, poly, rng)
                for edge in (top, right):
                    _hedgerow(ctx, edge, rng)
            lo, lo_wobble = hi, hi_wobble

    # Vehicles, changes since the imagery, meta.
    lay_d, lay_i = parked_car_sets(
        rng, np.array(lay_xy).reshape(-1, 2), np.array(lay_yaw), 0.5, 0.1, lorry_share=0.6
    )
    farm_xy = np.array(farm_slots).reshape(-1, 2)
    farm_d, farm_i = parked_car_sets(rng, farm_xy, rng.uniform(0, np.pi, len(farm_xy)), 0.6, 0.4)
    graph, _, edge_meta = gb.build()
    lanes = []
    for k, q in enumerate(graph.polylines):
        kind = edge_meta["edge_kind"][k]
        if kind == "carriageway":
            lanes += [(q, lane1), (q, lane1 - p.lane_m), (q, -lane1), (q, -(lane1 - p.lane_m))]
        elif kind == "slip":
            lanes.append((q, 0.01))
        else:
            lanes += [(q, edge_meta["lane_offset_m"][k]), (q, -edge_meta["lane_offset_m"][k])]
    traffic = traffic_cars(rng, lanes, per_metre=1 / 260.0, lorry_share=0.25)
    removed, new_buildings = ctx.changes(int(rng.integers(1, 3)), int(rng.integers(1, 4)))
    areas = [
        Area(c, a.kind, a.colour)
        for a in areas + ctx.areas
        if len(c := clip_polygon_to_box(a.polygon, bounds)) >= 3
    ]
    route_len = sum(
        polyline_length(graph.polylines[k])
        for k in range(len(graph.polylines))
        if edge_meta["edge_kind"][k] == "carriageway"
    )
    meta = {
        "params": asdict(p),
        "route_length_m": route,
        "route_nodes": route_nodes,
        "main_line_length_m": round(route_len, 2),
        "lane_centres_left_m": [round(lane1, 3), round(lane1 - p.lane_m, 3)],
        "max_curvature_per_m": ml.max_curvature,
        "junctions_s_m": [float(v) for v in centres],
        "bridges": bridges,
        "slips": slips_meta,
        "cars_imagery_traffic": len(traffic),
        **edge_meta,
    }
    world = World(
        kind="highway",
        seed=seed,
        bounds=bounds,
        buildings=tuple(ctx.buildings),
        roads=tuple(roads),
        lines=tuple(ctx.lines),
        areas=tuple(areas),
        trees=ctx.trees(),
        poles=ctx.poles(),
        cars_drive=concat_cars([lay_d, farm_d]),
        cars_imagery=concat_cars([lay_i, farm_i, traffic]),
        road_graph=graph,
        new_buildings=tuple(new_buildings),
        removed_building_ids=tuple(int(v) for v in removed),
        tree_growth=float(rng.uniform(1.05, 1.15)),
        meta=meta,
    )
    meta["counts"] = {
        "buildings": len(world.buildings),
        "lines": len(world.lines),
        "areas": len(world.areas),
        "trees": len(world.trees),
        "poles": len(world.poles),
        "cars_drive": len(world.cars_drive),
        "cars_imagery": len(world.cars_imagery),
        "nodes": len(graph.nodes),
        "edges": len(graph.edges),
    }
    return world


def _line(pts: np.ndarray, kind: str, height: float, thickness: float) -> LineFeature:
    return LineFeature(np.asarray(pts, float), kind, float(height), float(thickness))


def _left(line: np.ndarray, q: np.ndarray) -> np.ndarray:
    k = int(np.argmin(np.linalg.norm(line - q, axis=1)))
    a, b = line[max(k - 1, 0)], line[min(k + 1, len(line) - 1)]
    t = (b - a) / max(np.linalg.norm(b - a), 1e-9)
    return np.array([-t[1], t[0]])


def _box(c: np.ndarray, ux: np.ndarray, uy: np.ndarray, hx: float, hy: float) -> np.ndarray:
    return np.stack(
        [c - hx * ux - hy * uy, c + hx * ux - hy * uy, c + hx * ux + hy * uy, c - hx * ux + hy * uy]
    )


def _field(
    ml: _MainLine,
    s_a: float,
    s_b: float,
    slant_a: float,
    slant_b: float,
    lo: float,
    hi: float,
    lo_w: tuple[float, float, float],
    hi_w: tuple[float, float, float],
    side: int,
):
    """A field between two band boundaries (wobbly lines n(s)) and two slanted break lines."""

    def n_of(s: np.ndarray, base: float, w: tuple[float, float, float]) -> np.ndarray:
        return base + w[0] * np.sin(2 * np.pi * s / w[1] + w[2])

    depth = hi - lo
    sa_lo, sb_lo = s_a, s_b
    sa_hi, sb_hi = s_a + slant_a * depth, s_b + slant_b * depth
    s_bottom = np.linspace(sa_lo, sb_lo, max(2, int((sb_lo - sa_lo) / 15) + 1))
    s_top = np.linspace(sb_hi, sa_hi, max(2, int(abs(sb_hi - sa_hi) / 15) + 1))
    bottom = ml.at(s_bottom, side * n_of(s_bottom, lo, lo_w))
    top = ml.at(s_top, side * n_of(s_top, hi, hi_w))
    poly = np.concatenate([bottom, top])
    right = np.stack([bottom[-1], top[0]])
    return poly, top, right


def _hedgerow(ctx: PlotContext, edge: np.ndarray, rng: np.random.Generator) -> None:
    kind = rng.choice(["hedge", "fence", "none"], p=[0.78, 0.1, 0.12])
    if kind == "none":
        return
    length = polyline_length(edge)
    parts = [edge]
    if length > 40 and rng.random() < 0.5:  # a field gate
        s = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(edge, axis=0), axis=1))])
        g = rng.uniform(10, length - 15)

        def cut(a: float, b: float) -> np.ndarray:
            t = np.linspace(a, b, max(2, int((b - a) / 15) + 2))
            return np.stack([np.interp(t, s, edge[:, 0]), np.interp(t, s, edge[:, 1])], -1)

        parts = [cut(0, g), cut(g + 5, length)]
    bits = Occupancy.ROAD | Occupancy.LOT | Occupancy.BUILDING
    for part in parts:
        for piece in ctx.occ.split_free(part, bits, 1.0, 3.0):
            if kind == "hedge":
                ctx.lines.append(_line(piece, "hedge", rng.uniform(1.5, 3.5), rng.uniform(1.2, 2.5)))
            else:
                ctx.lines.append(_line(piece, "fence", 1.2, 0.05))
            if kind == "hedge":
                spacing = rng.uniform(7, 10) if rng.random() < 0.15 else rng.uniform(15, 45)
                s = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(piece, axis=0), axis=1))])
                for sv in np.arange(rng.uniform(0, spacing), s[-1], spacing):
                    if rng.random() < 0.7:
                        xy = np.array([np.interp(sv, s, piece[:, 0]), np.interp(sv, s, piece[:, 1])])
                        ctx.add_tree(xy, rng.uniform(3, 7), rng.uniform(8, 20), check=True, kind="broad")


def _wood(ctx: PlotContext, poly: np.ndarray, rng: np.random.Generator) -> None:
    lo, hi = poly.min(0), poly.max(0)
    spacing = rng.uniform(6.5, 8.5)
    gx, gy = np.meshgrid(np.arange(lo[0], hi[0], spacing), np.arange(lo[1], hi[1], spacing))
    pts = np.stack([gx.ravel(), gy.ravel()], -1) + rng.uniform(-2.5, 2.5, (gx.size, 2))
    pts = pts[points_in_polygon(pts, poly)]
    pts = pts[ctx.occ.points_free(pts, Occupancy.ROAD | Occupancy.BUILDING)]
    conifer = rng.random() < 0.25
    for q in pts:
        ctx.add_tree(
            q, rng.uniform(3, 5.5), rng.uniform(10, 22), check=False, kind="conifer" if conifer else "broad"
        )
