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

from dataclasses import asdict, dataclass

import numpy as np

from .cars import concat_cars, parked_car_sets, traffic_cars
from .highway_land import add_farms, add_fields, add_laybys
from .highway_road import HighwaySite, MainLine, add_junction
from .occupancy import Occupancy
from .plot_context import PlotContext
from .polyline import clip_polygon_to_box, polyline_length
from .road_graph import RoadGraphBuilder
from .types import MPH, Area, Road, World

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
    ml = MainLine(rng, length)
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

    site = HighwaySite(rng, p, ml, ctx, gb, bounds, length, lateral, main_nodes, roads, areas)
    bridges, slips_meta = [], []
    for c in centres:
        bridge, slips = add_junction(site, c)
        bridges.append(bridge)
        slips_meta += slips
    lay_xy, lay_yaw = add_laybys(site, centres)
    farm_slots = add_farms(site)  # before the fields, whose hedges then avoid them
    add_fields(site, verge)

    # Vehicles, changes since the imagery, meta.
    lay_d, lay_i = parked_car_sets(rng, np.array(lay_xy).reshape(-1, 2), np.array(lay_yaw), 0.5, 0.1, lorry_share=0.6)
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
        Area(c, a.kind, a.colour) for a in areas + ctx.areas if len(c := clip_polygon_to_box(a.polygon, bounds)) >= 3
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
