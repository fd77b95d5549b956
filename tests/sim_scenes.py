"""Hand-built simulated worlds (a street grid, a dual carriageway) shared by the simulator and
drive tests. Not collected by pytest (no test_ prefix)."""

from __future__ import annotations

import numpy as np

from rslpf.sim.types import Building, CarSet, PointSet, Road, RoadGraph, World

__all__ = ["grid_world", "dual_carriageway", "distance_to_roads"]


def grid_world(
    nx: int = 6,
    ny: int = 6,
    block: float = 120.0,
    width: float = 10.0,
    speed: float = 11.0,
    seed: int = 0,
    bend: float = 4.0,
) -> World:
    """A jittered grid of two-way streets with slightly bent edges and a building per block."""
    rng = np.random.default_rng(seed)
    xs = np.arange(nx) * block + rng.uniform(-10, 10, nx)
    ys = np.arange(ny) * block + rng.uniform(-10, 10, ny)
    nodes = np.array([[x, y] for y in ys for x in xs])
    edges = []
    for j in range(ny):
        for i in range(nx):
            if i + 1 < nx:
                edges.append((j * nx + i, j * nx + i + 1))
            if j + 1 < ny:
                edges.append((j * nx + i, (j + 1) * nx + i))
    polys = []
    for u, v in edges:
        a, b = nodes[u], nodes[v]
        t = np.linspace(0, 1, 7)[:, None]
        d = (b - a) / np.linalg.norm(b - a)
        polys.append(a + t * (b - a) + np.array([-d[1], d[0]]) * bend * np.sin(np.pi * t))
    e = len(edges)
    graph = RoadGraph(nodes, np.array(edges), tuple(polys), np.full(e, width), np.full(e, speed))
    buildings = []
    for j in range(ny - 1):
        for i in range(nx - 1):
            x0, y0, x1, y1 = xs[i] + width, ys[j] + width, xs[i + 1] - width, ys[j + 1] - width
            buildings.append(
                Building(np.array([[x0, y0], [x1, y0], [x1, y1], [x0, y1]]), float(rng.uniform(6, 25)), (0.5, 0.4, 0.3))
            )
    bounds = (xs[0] - 100, ys[0] - 100, xs[-1] + 100, ys[-1] + 100)
    return World(
        "urban",
        seed,
        bounds,
        tuple(buildings),
        tuple(Road(p, width) for p in polys),
        (),
        (),
        PointSet.empty(),
        PointSet.empty(),
        CarSet.empty(),
        CarSet.empty(),
        graph,
    )


def dual_carriageway(
    length: float = 3000.0, gap: float = 16.0, width: float = 11.0, one_way_meta: bool = True
) -> World:
    """Two straight one-way carriageways along x, 'gap' m apart, each split every 500 m.

    Driving on the left, the northern one runs east and the southern one west."""
    xs = np.arange(0.0, length + 1e-9, 500.0)
    k = len(xs)
    nodes = np.concatenate([np.stack([xs, np.full(k, gap / 2)], 1), np.stack([xs, np.full(k, -gap / 2)], 1)])
    edges, polys = [], []
    for i in range(k - 1):
        edges.append((i, i + 1))  # north: west -> east
        polys.append(np.linspace(nodes[i], nodes[i + 1], 6))
    for i in range(k - 1):
        a, b = k + i + 1, k + i  # south: east -> west
        edges.append((a, b))
        polys.append(np.linspace(nodes[a], nodes[b], 6))
    e = len(edges)
    graph = RoadGraph(nodes, np.array(edges), tuple(polys), np.full(e, width), np.full(e, 31.0))
    meta = {"one_way": [True] * e, "lane_offset_m": [1.8] * e} if one_way_meta else {}
    return World(
        "highway",
        0,
        (-200.0, -300.0, length + 200.0, 300.0),
        (),
        tuple(Road(p, width, kind="carriageway") for p in polys),
        (),
        (),
        PointSet.empty(),
        PointSet.empty(),
        CarSet.empty(),
        CarSet.empty(),
        graph,
        meta=meta,
    )


def distance_to_roads(xy: np.ndarray, graph: RoadGraph) -> tuple[np.ndarray, np.ndarray]:
    """For points (N, 2): the distance (m) to the centreline of the road they lie deepest in
    (smallest distance / half width) and that road's width. A point is on the road network
    when the distance is at most half the width."""
    best = np.full(len(xy), np.inf)
    dist, width = np.full(len(xy), np.inf), np.zeros(len(xy))
    for poly, w in zip(graph.polylines, graph.widths, strict=True):
        a, b = poly[:-1], poly[1:]
        ab = b - a
        t = np.clip(((xy[:, None] - a[None]) * ab[None]).sum(-1) / (ab**2).sum(-1)[None], 0, 1)
        d = np.hypot(*(a[None] + t[..., None] * ab[None] - xy[:, None]).transpose(2, 0, 1)).min(1)
        deeper = d / (w / 2) < best
        best[deeper], dist[deeper], width[deeper] = d[deeper] / (w / 2), d[deeper], w
    return dist, width
