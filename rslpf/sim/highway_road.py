"""The highway's road: the main line's geometry and its grade-separated junctions.

``MainLine`` is the central reservation's centreline with an (s, n) frame, n to the left.
``add_junction`` lays one junction on it: a side road on a bridge over the main line and four
one-way slip roads (a diamond), with their walls, barriers, lighting and signs.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import TYPE_CHECKING

import numpy as np

from .occupancy import Occupancy
from .plot_context import PlotContext
from .road_graph import RoadGraphBuilder
from .types import Area, LineFeature, Road

if TYPE_CHECKING:
    from .highway import HighwayParams

__all__ = ["HighwaySite", "MainLine", "add_junction", "line_feature"]


class MainLine:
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


@dataclass
class HighwaySite:
    """What the highway generator builds on, shared by its steps: the random generator, the
    parameters, the main line, the plots and occupancy (``ctx``), the road graph and the roads and
    areas laid so far; the map's ``bounds``, the main line's ``length`` and the map's ``lateral``
    half-width (m); ``main_nodes``: graph node of each main-line cut (by s)."""

    rng: np.random.Generator
    params: HighwayParams
    ml: MainLine
    ctx: PlotContext
    graph: RoadGraphBuilder
    bounds: tuple[float, float, float, float]
    length: float
    lateral: float
    main_nodes: dict[float, int]
    roads: list[Road] = field(default_factory=list)
    areas: list[Area] = field(default_factory=list)


def line_feature(pts: np.ndarray, kind: str, height: float, thickness: float) -> LineFeature:
    """A LineFeature of float points (m) and float sizes."""
    return LineFeature(np.asarray(pts, float), kind, float(height), float(thickness))


def add_junction(site: HighwaySite, c: float) -> tuple[dict, list[dict]]:
    """Lay the junction at main-line position ``c`` (m); returns its bridge's and its slips' meta."""
    ml, rng, p, ctx, gb, bounds = site.ml, site.rng, site.params, site.ctx, site.graph, site.bounds
    occ, roads, main_nodes = ctx.occ, site.roads, site.main_nodes
    hw = p.half_width
    n_out = hw + 0.8 + p.slip_width_m / 2
    slips_meta: list[dict] = []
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
        ctx.lines.append(line_feature(np.stack([edge - span * u, edge + span * u]), "wall", 7.5, 0.5))
    ctx.lines.append(line_feature(np.stack([cross - 1.5 * u, cross + 1.5 * u]), "wall", 6.0, 1.2))
    bridge = {"xy": cross.tolist(), "side_road_dir": u.tolist(), "deck_height_m": 6.5}
    for side, end in ((1, "north"), (-1, "south")):
        # Eastbound traffic uses the north carriageway: it leaves before the bridge.
        off_s, on_s = (
            (c - p.slip_length_m, c + p.slip_length_m) if side > 0 else (c + p.slip_length_m, c - p.slip_length_m)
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
        ctx.lines.append(line_feature(ml.at(np.linspace(c - 60, c + 60, 13), side * (hw + 0.8)), "barrier", 0.8, 0.3))
        for dist in (800.0, 400.0):
            ctx.add_pole(ml.at(c - side * dist, side * (hw + 2.5)), "sign", 4.0)

    return bridge, slips_meta


def _cubic(p0: np.ndarray, p1: np.ndarray, p2: np.ndarray, p3: np.ndarray, n: int) -> np.ndarray:
    t = np.linspace(0, 1, n)[:, None]
    return (1 - t) ** 3 * p0 + 3 * (1 - t) ** 2 * t * p1 + 3 * (1 - t) * t**2 * p2 + t**3 * p3


def _slip(
    ml: MainLine, s0: float, toward: float, side: int, target: np.ndarray, n_out: float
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


def _left(line: np.ndarray, q: np.ndarray) -> np.ndarray:
    k = int(np.argmin(np.linalg.norm(line - q, axis=1)))
    a, b = line[max(k - 1, 0)], line[min(k + 1, len(line) - 1)]
    t = (b - a) / max(np.linalg.norm(b - a), 1e-9)
    return np.array([-t[1], t[0]])
