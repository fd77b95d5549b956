"""Moving traffic on a RoadGraph: cars, vans and lorries driving in both directions.

Every vehicle follows its own random walk through the graph (mostly straight on at
junctions, never a U-turn) in a lane left of its direction of travel, at a constant speed
below the limit. The walk extends both before and after time 0, so vehicles are already on
the road when the drive starts and keep going after it ends. ``cars_at(t)`` gives the
vehicles at any time as a CarSet for the radar; the satellite never shows them.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from ..geometry import wrap_angle
from .route import Route, adjacency, edge_lengths, end_directions
from .trajectory import LanePath, PathConfig, lane_path
from .types import CarSet, RoadGraph

__all__ = ["TrafficConfig", "Traffic"]

#: (share, length range m, width range m, height range m) of vehicle classes.
_CLASSES = (
    (0.80, (3.9, 4.9), (1.70, 1.95), (1.40, 1.65)),  # cars
    (0.13, (5.0, 6.5), (1.95, 2.10), (2.0, 2.7)),  # vans
    (0.07, (9.0, 12.5), (2.45, 2.55), (3.0, 4.0)),  # buses and lorries
)


@dataclass(frozen=True)
class TrafficConfig:
    """Traffic density (vehicles per km of road, both directions), speeds as fractions of
    the limit, lane width (m) for choosing among a wide road's lanes, and the ego's
    clearance (m): vehicles closer than that to the ego are hidden (no collisions)."""

    density_per_km: float = 20.0
    speed_fraction: tuple[float, float] = (0.65, 1.0)
    lane_width: float = 3.6
    heavy_share_scale: float = 1.0  # scales the van and lorry shares (highways: more lorries)
    ego_clearance_m: float = 9.0
    max_vehicles: int = 600


def _walk(
    adj: list[list[tuple[int, int]]],
    ends: np.ndarray,
    lengths: np.ndarray,
    heads: np.ndarray,
    tails: np.ndarray,
    start_edge: int,
    reverse: bool,
    length: float,
    rng: np.random.Generator,
) -> tuple[list[int], list[bool]]:
    """Edges (and whether each is driven backwards) of a walk starting with ``start_edge``
    until ``length`` metres or a dead end: at each node a random legal onward edge (never
    back the same way), weighted towards straight on."""
    edges, revs, total = [start_edge], [reverse], lengths[start_edge]
    while total < length:
        e, rev = edges[-1], revs[-1]
        node = int(ends[e, 0] if rev else ends[e, 1])
        arrive = -tails[e] if rev else heads[e]
        options = [f for _, f in adj[node] if f != e]
        if not options:
            break
        f_rev = [bool(ends[f, 1] == node and ends[f, 0] != node) for f in options]
        leave = np.array([-heads[f] if r else tails[f] for f, r in zip(options, f_rev, strict=True)])
        w = 0.15 + (1.0 + leave @ arrive) ** 2
        k = int(rng.choice(len(options), p=w / w.sum()))
        edges.append(options[k])
        revs.append(f_rev[k])
        total += lengths[options[k]]
    return edges, revs


def _lane_choices(base: np.ndarray, widths: np.ndarray, one_way: np.ndarray, lane_width: float) -> list[np.ndarray]:
    """Per edge, the lane-centre offsets (m, left of travel) a vehicle may drive at: the
    edge's driving lane and its neighbours that still fit on the vehicle's side."""
    out = []
    for o, w, ow in zip(base, widths, one_way, strict=True):
        cand = o + lane_width * np.arange(-2, 3)
        lo, hi = (-w / 2 + 1.2, w / 2 - 1.2) if ow else (0.9, w / 2 - 0.9)
        ok = cand[(cand >= lo) & (cand <= hi)]
        out.append(ok if ok.size else np.array([o]))
    return out


class Traffic:
    """Vehicles moving on ``graph`` over [0, duration] s, legal on ``one_way`` (E,) edges,
    in lanes around ``lane_offsets`` (E,) m (default a quarter of the width). ``ego``
    (optional) maps times (s) to the ego vehicle's poses (..., 3): vehicles within
    ``ego_clearance_m`` of it are hidden."""

    def __init__(
        self,
        graph: RoadGraph,
        duration: float,
        rng: np.random.Generator,
        config: TrafficConfig = TrafficConfig(),
        ego: Callable[[np.ndarray], np.ndarray] | None = None,
        one_way: np.ndarray | None = None,
        lane_offsets: np.ndarray | None = None,
        ds: float = 1.0,
    ) -> None:
        self.config, self.ego = config, ego
        ends = np.asarray(graph.edges, dtype=np.int64)
        n_edges = len(ends)
        widths = np.asarray(graph.widths, dtype=np.float64)
        one_way = np.zeros(n_edges, bool) if one_way is None else np.asarray(one_way, bool)
        base = 0.25 * widths if lane_offsets is None else np.asarray(lane_offsets, float)
        lanes = _lane_choices(base, widths, one_way, config.lane_width)
        lengths = edge_lengths(graph)
        usable = np.flatnonzero((lengths > 1.0) & (ends[:, 0] != ends[:, 1]))
        n = min(config.max_vehicles, int(rng.poisson(config.density_per_km * lengths[usable].sum() / 1000.0)))
        adj = adjacency(graph, one_way)
        back_adj = adjacency(graph, None)  # walking backwards in time: reversed legality
        tails, heads = end_directions(graph)
        limits = np.asarray(graph.speed_limits, dtype=np.float64)
        shares = np.array([c[0] for c in _CLASSES]) * np.array(
            [1.0, config.heavy_share_scale, config.heavy_share_scale]
        )
        paths: list[LanePath] = []
        s0, speed, dims = np.zeros(n), np.zeros(n), np.zeros((n, 3))
        for i in range(n):
            e = int(rng.choice(usable, p=lengths[usable] / lengths[usable].sum()))
            rev = bool(rng.random() < 0.5) and not one_way[e]
            frac = rng.uniform(*config.speed_fraction)
            reach = frac * limits[e] * duration + 100.0
            fwd, fwd_rev = _walk(adj, ends, lengths, heads, tails, e, rev, reach, rng)
            back, back_rev = _walk(back_adj, ends, lengths, heads, tails, e, not rev, reach, rng)
            # the backward walk may only use edges legal in the direction it will be driven.
            legal = [k for k, (f, r) in enumerate(zip(back, back_rev, strict=True)) if k > 0 and one_way[f] and not r]
            if legal:
                back, back_rev = back[: legal[0]], back_rev[: legal[0]]
            edges = back[:0:-1] + fwd
            revs = [not r for r in back_rev[:0:-1]] + fwd_rev
            route = Route(
                np.asarray(edges),
                np.asarray(revs),
                np.zeros(len(edges) + 1, int),
                closed=False,
                length=float(lengths[edges].sum()),
            )
            pick = float(rng.random())  # the same relative lane on every edge of the walk
            offsets = np.array([c[min(int(pick * len(c)), len(c) - 1)] for c in lanes])
            path = lane_path(graph, route, PathConfig(ds=ds, merge_corners=False), offsets)
            behind = float(lengths[back[1:]].sum()) + rng.uniform(0, lengths[e])
            s0[i] = behind * path.length / max(route.length, 1e-9)
            speed[i] = frac * float(np.median(limits[edges]))
            paths.append(path)
            cls = int(rng.choice(len(_CLASSES), p=shares / shares.sum()))
            _, lr, wr, hr = _CLASSES[cls]
            dims[i] = (rng.uniform(*lr), rng.uniform(*wr), rng.uniform(*hr))
        self.s0, self.speed, self.dims = s0, speed, dims
        self.colour = rng.uniform(0.05, 0.95, size=(n, 3))
        self.step = np.array([p.ds for p in paths], dtype=np.float64)
        self.start = np.cumsum([0] + [len(p.theta) for p in paths])[:-1].astype(np.int64)
        self.count = np.array([len(p.theta) for p in paths], dtype=np.int64)
        self.xy = np.concatenate([p.xy for p in paths], 0) if paths else np.zeros((0, 2))
        self.theta = np.concatenate([p.theta for p in paths]) if paths else np.zeros(0)

    def __len__(self) -> int:
        return int(self.s0.shape[0])

    def cars_at(self, t: float) -> CarSet:
        """The vehicles on the road at time ``t`` (s since the start of the drive)."""
        if len(self) == 0:
            return CarSet.empty()
        s = self.s0 + self.speed * float(t)
        u = s / self.step
        on_road = (u >= 0) & (u <= self.count - 1)
        i0 = np.clip(np.floor(u).astype(np.int64), 0, self.count - 2)
        f = np.clip(u - i0, 0.0, 1.0)
        a, b = self.start + i0, self.start + i0 + 1
        xy = self.xy[a] * (1 - f)[:, None] + self.xy[b] * f[:, None]
        yaw = self.theta[a] * (1 - f) + self.theta[b] * f
        keep = on_road
        if self.ego is not None:
            ego = np.asarray(self.ego(np.array([float(t)])), dtype=np.float64).reshape(-1)
            keep &= np.hypot(*(xy - ego[:2]).T) > self.config.ego_clearance_m
        yaw = wrap_angle(yaw[keep])
        return CarSet(xy[keep], yaw, self.dims[keep, 0], self.dims[keep, 1], self.dims[keep, 2], self.colour[keep])
