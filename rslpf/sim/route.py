"""Route planning on a RoadGraph: closed urban loops and one-way highway runs.

A route is a sequence of graph edges with the direction each is driven in. Urban loops are
simple cycles (no node visited twice) grown block by block from the smallest cycle through a
random edge, so they turn several times instead of circling the network's outline; highway
routes follow the fastest carriageway end to end.
"""

from __future__ import annotations

import heapq
import logging
from dataclasses import dataclass

import numpy as np

from ..errors import ConfigError
from .types import RoadGraph, World

__all__ = [
    "Route",
    "adjacency",
    "end_directions",
    "edge_lengths",
    "plan_loop",
    "plan_one_way",
    "plan_route",
    "route_from_nodes",
    "edge_metadata",
]

log = logging.getLogger(__name__)


@dataclass(frozen=True)
class Route:
    """Edges ``edges`` (K,) driven in order; ``reverse[k]`` when edge k is driven from its
    second node to its first. ``nodes`` (K + 1,) are the nodes passed (first == last when
    ``closed``); ``length`` is the centreline length in metres."""

    edges: np.ndarray
    reverse: np.ndarray
    nodes: np.ndarray
    closed: bool
    length: float

    def polyline(self, graph: RoadGraph) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Centreline vertices (M, 2) in driving order, the edge index of each of the M - 1
        segments, and (M,) whether each vertex is a graph node (a junction) rather than a bend
        of a road (consecutive duplicate vertices are removed)."""
        pts, seg_edge, at_node = [], [], []
        for e, rev in zip(self.edges.tolist(), self.reverse.tolist(), strict=True):
            p = np.asarray(graph.polylines[e], dtype=np.float64)
            p = p[::-1] if rev else p
            flag = np.zeros(len(p), bool)
            flag[[0, -1]] = True
            pts.append(p if not pts else p[1:])
            at_node.append(flag if len(at_node) == 0 else flag[1:])
            seg_edge.append(np.full(len(p) - 1, e))
        xy = np.concatenate(pts, 0)
        node = np.concatenate(at_node)
        edge = np.concatenate(seg_edge)
        step = np.hypot(*np.diff(xy, axis=0).T)
        keep = step > 1e-6
        # a dropped duplicate vertex hands its junction flag to the one it duplicates.
        node_kept = node.copy()
        node_kept[:-1][~keep] |= node[1:][~keep]
        xy = np.concatenate([xy[:1], xy[1:][keep]], 0)
        node = np.concatenate([node_kept[:1], node_kept[1:][keep]])
        return xy, edge[keep], node


def edge_lengths(graph: RoadGraph) -> np.ndarray:
    """(E,) centreline length of each edge (m)."""
    return np.array([float(np.hypot(*np.diff(p, axis=0).T).sum()) for p in graph.polylines])


def adjacency(graph: RoadGraph, one_way: np.ndarray | None = None) -> list[list[tuple[int, int]]]:
    """adj[u] = [(v, e), ...] for every edge e that may be driven from u to v (a one-way
    edge only from its first node to its second)."""
    adj: list[list[tuple[int, int]]] = [[] for _ in range(len(graph.nodes))]
    for e, (u, v) in enumerate(np.asarray(graph.edges, dtype=np.int64).tolist()):
        if u != v:
            adj[u].append((v, e))
            if one_way is None or not one_way[e]:
                adj[v].append((u, e))
    return adj


def edge_metadata(world: World) -> tuple[np.ndarray | None, np.ndarray | None]:
    """Per-edge (one_way (E,) bool, lane_offset (E,) m) from ``world.meta`` where the world
    generator recorded them, else None."""
    n = len(world.road_graph.edges)
    one_way = world.meta.get("one_way")
    offset = world.meta.get("lane_offset_m")
    one_way = np.asarray(one_way, bool) if one_way is not None and len(one_way) == n else None
    offset = np.asarray(offset, float) if offset is not None and len(offset) == n else None
    return one_way, offset


def _shortest_path(
    adj: list[list[tuple[int, int]]],
    lengths: np.ndarray,
    src: int,
    dst: int,
    allowed: np.ndarray,
    banned_edge: int = -1,
) -> list[tuple[int, int]] | None:
    """Dijkstra from src to dst through allowed nodes; returns [(node, edge_into_node), ...]
    from src (exclusive) to dst (inclusive), or None."""
    dist = {src: 0.0}
    back: dict[int, tuple[int, int]] = {}
    heap = [(0.0, src)]
    while heap:
        d, u = heapq.heappop(heap)
        if u == dst:
            break
        if d > dist.get(u, np.inf):
            continue
        for v, e in adj[u]:
            if e == banned_edge or not (allowed[v] or v == dst):
                continue
            nd = d + lengths[e]
            if nd < dist.get(v, np.inf):
                dist[v], back[v] = nd, (u, e)
                heapq.heappush(heap, (nd, v))
    if dst not in back:
        return None
    path, v = [], dst
    while v != src:
        u, e = back[v]
        path.append((v, e))
        v = u
    return path[::-1]


def _route(graph: RoadGraph, nodes: list[int], edges: list[int], closed: bool) -> Route:
    ends = np.asarray(graph.edges, dtype=np.int64)[edges]
    reverse = ends[:, 0] != np.asarray(nodes[:-1])
    length = float(edge_lengths(graph)[edges].sum())
    return Route(np.asarray(edges, dtype=np.int64), reverse, np.asarray(nodes, dtype=np.int64), closed, length)


def route_from_nodes(graph: RoadGraph, nodes: list[int] | np.ndarray, one_way: np.ndarray | None = None) -> Route:
    """The route through consecutive ``nodes`` (closed when the last equals the first),
    taking the shortest legal edge between each pair; ConfigError if a pair is not joined."""
    adj, lengths = adjacency(graph, one_way), edge_lengths(graph)
    nodes = [int(n) for n in nodes]
    edges = []
    for a, b in zip(nodes[:-1], nodes[1:], strict=True):
        options = [e for v, e in adj[a] if v == b]
        if not options:
            raise ConfigError(f"route nodes {a} -> {b} are not joined by a drivable edge")
        edges.append(min(options, key=lambda e: lengths[e]))
    return _route(graph, nodes, edges, closed=len(nodes) > 2 and nodes[0] == nodes[-1])


def _allowed_nodes(graph: RoadGraph, bounds: tuple[float, float, float, float] | None, margin: float) -> np.ndarray:
    if bounds is None:
        return np.ones(len(graph.nodes), bool)
    x0, y0, x1, y1 = bounds
    n = np.asarray(graph.nodes)
    return (n[:, 0] >= x0 + margin) & (n[:, 0] <= x1 - margin) & (n[:, 1] >= y0 + margin) & (n[:, 1] <= y1 - margin)


def end_directions(graph: RoadGraph) -> tuple[np.ndarray, np.ndarray]:
    """Unit directions (E, 2) of each polyline's first segment (tail) and last (head)."""
    tails, heads = [], []
    for p in graph.polylines:
        p = np.asarray(p, dtype=np.float64)
        d0, d1 = p[1] - p[0], p[-1] - p[-2]
        tails.append(d0 / max(np.hypot(*d0), 1e-9))
        heads.append(d1 / max(np.hypot(*d1), 1e-9))
    return np.asarray(tails), np.asarray(heads)


class _LoopGrower:
    """Grows a simple cycle by replacing a stretch of it (a few consecutive edges between
    two of its nodes) with the shortest legal path between those nodes outside the cycle.
    Replacing a whole side pushes it out without new turns, a part of a side adds a notch
    with two or more; each step draws among candidate replacements, favouring those that
    keep the loop's turn count near ``turns_per_km`` (a town loop, not a staircase)."""

    def __init__(
        self,
        graph: RoadGraph,
        adj: list[list[tuple[int, int]]],
        lengths: np.ndarray,
        rng: np.random.Generator,
        turns_per_km: float = 2.0,
        turn_deg: float = 35.0,
        max_stretch: int = 8,
        tries_per_step: int = 24,
    ) -> None:
        self.graph, self.adj, self.lengths, self.rng = graph, adj, lengths, rng
        self.ends = np.asarray(graph.edges, dtype=np.int64)
        self.tails, self.heads = end_directions(graph)
        self.turns_per_km, self.cos_turn = turns_per_km, np.cos(np.radians(turn_deg))
        self.max_stretch, self.tries = max_stretch, tries_per_step

    def _direction(self, e: int, frm: int, at_end: bool) -> np.ndarray:
        forward = self.ends[e, 0] == frm
        if at_end:
            return self.heads[e] if forward else -self.tails[e]
        return self.tails[e] if forward else -self.heads[e]

    def turns(self, nodes: list[int], edges: list[int]) -> int:
        """Turns sharper than ``turn_deg`` at the cycle's nodes."""
        k = len(edges)
        count = 0
        for i in range(k):
            e_in, e_out = edges[i - 1], edges[i]
            arrive = self._direction(e_in, nodes[i - 1], at_end=True)
            leave = self._direction(e_out, nodes[i], at_end=False)
            count += int(arrive @ leave < self.cos_turn)
        return count

    def grow(self, allowed: np.ndarray, min_length: float) -> tuple[list[int], list[int]] | None:
        rng, ends, lengths = self.rng, self.ends, self.lengths
        ok_edges = np.flatnonzero(allowed[ends[:, 0]] & allowed[ends[:, 1]] & (ends[:, 0] != ends[:, 1]))
        if ok_edges.size == 0:
            return None
        xy = np.asarray(self.graph.nodes, dtype=np.float64)
        centre = xy[allowed].mean(0)
        mid = xy[ends[ok_edges]].mean(1)
        w = np.exp(-np.hypot(*(mid - centre).T) / max(1.0, np.ptp(mid, 0).max() / 4))
        e0 = int(rng.choice(ok_edges, p=w / w.sum()))
        u, v = (int(x) for x in ends[e0])
        forward_ok, backward_ok = (v, e0) in self.adj[u], (u, e0) in self.adj[v]
        if backward_ok and (not forward_ok or rng.random() < 0.5):
            u, v = v, u
        back = _shortest_path(self.adj, lengths, v, u, allowed, banned_edge=e0)
        if back is None:
            return None
        nodes = [u, v] + [n for n, _ in back]
        edges = [e0] + [e for _, e in back]
        length = float(lengths[edges].sum())
        while length < min_length:
            found = self._step(nodes, edges, length, allowed, min_length)
            if found is None:
                return None
            nodes, edges, length = found
        return nodes, edges

    def _step(
        self, nodes: list[int], edges: list[int], length: float, allowed: np.ndarray, target: float
    ) -> tuple[list[int], list[int], float] | None:
        rng, lengths = self.rng, self.lengths
        k = len(edges)
        on_cycle = np.zeros(len(self.graph.nodes), bool)
        on_cycle[nodes] = True
        free = allowed & ~on_cycle
        options = []
        for _ in range(self.tries * 3):
            if len(options) >= self.tries:
                break
            i = int(rng.integers(k))
            span = int(rng.integers(1, min(self.max_stretch, max(1, k - 2)) + 1))
            j = (i + span) % k
            banned = edges[i] if span == 1 else -1
            path = _shortest_path(self.adj, lengths, nodes[i], nodes[j], free, banned_edge=banned)
            if path is None or len(path) < 2:
                continue
            # rotate so the replaced stretch is nodes[i..i+span], then splice.
            rn, re = nodes[i:-1] + nodes[: i + 1], edges[i:] + edges[:i]
            new_nodes = [rn[0]] + [n for n, _ in path] + rn[span + 1 :]
            new_edges = [e for _, e in path] + re[span:]
            new_len = float(lengths[new_edges].sum())
            if new_len <= length + 1.0:
                continue
            options.append((new_nodes, new_edges, new_len, self.turns(new_nodes, new_edges)))
        if not options:
            return None
        want = 4 + self.turns_per_km * np.array([o[2] for o in options]) / 1000.0
        miss = np.abs(np.array([o[3] for o in options]) - want)
        new_len = np.array([o[2] for o in options])
        over = new_len > 1.5 * max(length, 1.0) + 400.0
        overshoot = np.maximum(new_len - target, 0.0)  # past the length asked: keep it small
        score = np.exp(-miss / 1.5 - overshoot / 150.0) * np.where(over, 0.05, 1.0)
        pick = options[int(rng.choice(len(options), p=score / score.sum()))]
        return pick[0], pick[1], pick[2]


def plan_loop(
    graph: RoadGraph,
    min_length: float,
    rng: np.random.Generator,
    bounds: tuple[float, float, float, float] | None = None,
    margin: float = 150.0,
    one_way: np.ndarray | None = None,
    turns_per_km: float = 2.0,
    attempts: int = 12,
) -> Route:
    """A simple cycle of at least ``min_length`` metres, legal on one-way edges, with about
    4 + ``turns_per_km`` turns per km where the graph allows, keeping its nodes ``margin``
    metres inside ``bounds`` (relaxed step by step otherwise). Raises ConfigError when no
    such cycle is found."""
    adj, lengths = adjacency(graph, one_way), edge_lengths(graph)
    grower = _LoopGrower(graph, adj, lengths, rng, turns_per_km=turns_per_km)
    for m in (margin, margin / 2, margin / 4, 0.0) if bounds is not None else (0.0,):
        allowed = _allowed_nodes(graph, bounds, m)
        for _ in range(attempts):
            found = grower.grow(allowed, min_length)
            if found is not None:
                nodes, edges = found
                # start on a random edge, not always where the loop was grown from.
                k = int(rng.integers(len(edges)))
                nodes = nodes[k:-1] + nodes[: k + 1]
                edges = edges[k:] + edges[:k]
                return _route(graph, nodes, edges, closed=True)
        log.debug("no loop >= %.0f m with margin %.0f m; relaxing", min_length, m)
    raise ConfigError(
        f"road graph ({len(graph.nodes)} nodes, {lengths.sum():.0f} m of road) holds no simple "
        f"cycle of {min_length:.0f} m"
    )


def plan_one_way(
    graph: RoadGraph,
    min_length: float,
    rng: np.random.Generator,
    one_way: np.ndarray | None = None,
    speed_fraction: float = 0.85,
) -> Route:
    """A one-way route along the fastest roads: the longest shortest path (double sweep)
    through legal edges whose speed limit is at least ``speed_fraction`` of the fastest.

    Where the edges carry no one-way flags and the fast roads form two parallel
    carriageways, the one with the other on its right is driven (driving on the left).
    Raises ConfigError when the route is shorter than ``min_length``.
    """
    lengths = edge_lengths(graph)
    limits = np.asarray(graph.speed_limits, dtype=np.float64)
    fast = limits >= speed_fraction * limits.max()
    adj = [[(v, e) for v, e in nbrs if fast[e]] for nbrs in adjacency(graph, one_way)]
    n = len(graph.nodes)
    allowed = np.zeros(n, bool)
    allowed[np.asarray(graph.edges)[fast].ravel()] = True

    def farthest(src: int) -> tuple[int, float]:
        dist = np.full(n, np.inf)
        dist[src] = 0.0
        heap = [(0.0, src)]
        while heap:
            d, u = heapq.heappop(heap)
            if d > dist[u]:
                continue
            for v, e in adj[u]:
                if d + lengths[e] < dist[v]:
                    dist[v] = d + lengths[e]
                    heapq.heappush(heap, (dist[v], v))
        far = np.where(np.isfinite(dist), dist, -1.0)
        return int(np.argmax(far)), float(far.max())

    # the ends of the fast network (and a few random nodes) as starts; keep the farthest pair.
    nodes_fast = np.flatnonzero(allowed)
    degree = np.bincount(np.asarray(graph.edges)[fast].ravel(), minlength=n)
    starts = set(np.flatnonzero(degree == 1).tolist())
    starts |= set(rng.choice(nodes_fast, size=min(12, nodes_fast.size), replace=False).tolist())
    best = max(((src, *farthest(src)) for src in sorted(starts)), key=lambda r: r[2])
    a, b = best[0], best[1]
    candidates = []
    for src, dst in ((a, b), (b, a)):
        path = _shortest_path(adj, lengths, src, dst, allowed) if src != dst else None
        if path:
            candidates.append(_route(graph, [src] + [n for n, _ in path], [e for _, e in path], closed=False))
    if not candidates:
        raise ConfigError("road graph has no path along its fastest roads")
    if one_way is None and len(candidates) == 2:
        candidates.sort(key=lambda r: -_others_on_right(graph, r, fast))
    route = max(candidates, key=lambda r: r.length) if one_way is not None else candidates[0]
    if route.length < min_length:
        raise ConfigError(f"longest fast road is {route.length:.0f} m, shorter than the {min_length:.0f} m asked")
    return route


def _others_on_right(graph: RoadGraph, route: Route, fast: np.ndarray) -> float:
    """Share of nearby (within 60 m) fast road off the route lying to its right, minus the
    share to its left: positive when the route is the left-hand carriageway."""
    xy, _, _ = route.polyline(graph)
    d = np.diff(xy, axis=0)
    mid = xy[:-1] + d / 2
    right = np.stack([d[:, 1], -d[:, 0]], 1) / np.maximum(np.hypot(*d.T), 1e-9)[:, None]
    used = set(route.edges.tolist())
    others = [np.asarray(graph.polylines[e]) for e in np.flatnonzero(fast) if e not in used]
    if not others:
        return 0.0
    pts = np.concatenate(others, 0)
    score = 0.0
    for k in range(0, len(mid), max(1, len(mid) // 200)):
        rel = pts - mid[k]
        near = np.hypot(*rel.T) < 60.0
        if near.any():
            score += float(np.sign(rel[near] @ right[k]).mean())
    return score


def plan_route(world: World, min_length: float, rng: np.random.Generator) -> Route:
    """An urban world's loop or a highway world's one-way run of at least ``min_length`` m.

    Respects the world's one-way edges (``world.meta["one_way"]``). A highway drives the
    world's own main-line route (``world.meta["route_nodes"]``) when it records one; an urban
    loop falls back on the world's recorded loop (``meta["loop_nodes"]``) if none is found.
    """
    graph = world.road_graph
    one_way, _ = edge_metadata(world)
    if world.kind == "highway":
        nodes = world.meta.get("route_nodes")
        if nodes is not None:
            route = route_from_nodes(graph, nodes, one_way)
            if route.length >= min_length:
                return route
            log.debug("world's highway route is %.0f m < %.0f m; planning", route.length, min_length)
        return plan_one_way(graph, min_length, rng, one_way)
    if world.kind == "urban":
        try:
            return plan_loop(graph, min_length, rng, bounds=world.bounds, one_way=one_way)
        except ConfigError:
            nodes = world.meta.get("loop_nodes")
            if nodes is None:
                raise
            nodes = list(nodes) + ([] if nodes[0] == nodes[-1] else [nodes[0]])
            route = route_from_nodes(graph, nodes, one_way)
            if route.length < min_length:
                raise
            return route
    raise ConfigError(f"world {world.seed}: unknown kind {world.kind!r} (urban or highway)")
