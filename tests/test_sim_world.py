"""Tests of rslpf.sim.world: determinism, road-graph guarantees, placement constraints."""

from __future__ import annotations

import time

import numpy as np
import pytest
from scipy.sparse import coo_matrix
from scipy.sparse.csgraph import connected_components, dijkstra

from rslpf.errors import ConfigError
from rslpf.sim.polyline import (
    clip_polygon_to_box,
    cumulative_length,
    point_beside,
    points_in_polygon,
    polyline_length,
)
from rslpf.sim.types import World
from rslpf.sim.world import generate_world


@pytest.fixture(scope="module")
def small_urban() -> World:
    return generate_world("urban", 3, route_length_m=800.0, extent_m=400.0)


@pytest.fixture(scope="module")
def small_highway() -> World:
    return generate_world("highway", 4, route_length_m=1500.0)


def _edge_lengths(w: World) -> np.ndarray:
    return np.array([polyline_length(p) for p in w.road_graph.polylines])


def _connected(w: World) -> bool:
    g = w.road_graph
    n = len(g.nodes)
    adj = coo_matrix((np.ones(len(g.edges)), (g.edges[:, 0], g.edges[:, 1])), shape=(n, n))
    return connected_components(adj, directed=False)[0] == 1


def _seg_distance(points: np.ndarray, line: np.ndarray) -> np.ndarray:
    """Distance (N,) from points (N, 2) to a polyline (K, 2)."""
    a, b = line[:-1], line[1:]
    ab = b - a
    t = np.clip(np.einsum("nkd,kd->nk", points[:, None] - a[None], ab) / np.maximum((ab**2).sum(1), 1e-12), 0, 1)
    closest = a[None] + t[..., None] * ab[None]
    return np.linalg.norm(points[:, None] - closest, axis=2).min(1)


def _check_loop(w: World, nodes: list[int]) -> float:
    g = w.road_graph
    edge_of = {}
    for k, (a, b) in enumerate(g.edges):
        edge_of[(int(a), int(b))] = k
        if not w.meta["one_way"][k]:
            edge_of[(int(b), int(a))] = k
    assert len(set(nodes)) == len(nodes), "the loop repeats a node: not a simple cycle"
    total = 0.0
    for a, b in zip(nodes, nodes[1:] + nodes[:1], strict=True):
        assert (a, b) in edge_of, f"loop step {a}->{b} is not a (legal) edge"
        total += polyline_length(g.polylines[edge_of[(a, b)]])
    return total


@pytest.mark.parametrize("kind", ["urban", "highway"])
def test_same_seed_same_world_other_seed_other_world(kind: str) -> None:
    kw = dict(route_length_m=800.0, extent_m=400.0) if kind == "urban" else dict(route_length_m=1200.0)
    a, b, c = generate_world(kind, 11, **kw), generate_world(kind, 11, **kw), generate_world(kind, 12, **kw)
    assert len(a.buildings) == len(b.buildings)
    for x, y in zip(a.buildings, b.buildings, strict=True):
        np.testing.assert_array_equal(x.footprint, y.footprint)
    np.testing.assert_array_equal(a.road_graph.nodes, b.road_graph.nodes)
    np.testing.assert_array_equal(a.trees.xy, b.trees.xy)
    np.testing.assert_array_equal(a.cars_drive.xy, b.cars_drive.xy)
    assert a.removed_building_ids == b.removed_building_ids and a.tree_growth == b.tree_growth
    assert a.road_graph.nodes.shape != c.road_graph.nodes.shape or not np.allclose(
        a.road_graph.nodes, c.road_graph.nodes
    )


def test_bad_arguments_raise_config_error() -> None:
    with pytest.raises(ConfigError, match="unknown world kind"):
        generate_world("rural", 0)
    with pytest.raises(ConfigError, match="too short"):
        generate_world("urban", 0, route_length_m=5000.0, extent_m=600.0)
    with pytest.raises(ConfigError, match="positive"):
        generate_world("urban", 0, route_length_m=-1.0)


def test_default_urban_loop_is_a_long_simple_cycle() -> None:
    start = time.perf_counter()
    w = generate_world("urban", 0)
    seconds = time.perf_counter() - start
    print(f"\nurban default: {w.size[0]:.0f} x {w.size[1]:.0f} m in {seconds:.2f} s; {w.meta['counts']}")
    assert _connected(w)
    assert w.size[0] >= 1400 and w.size[1] >= 1400
    length = _check_loop(w, w.meta["loop_nodes"])
    assert length >= 2800.0
    assert length == pytest.approx(w.meta["loop_length_m"], rel=1e-6)
    assert w.meta["roundabouts"], "an urban world has at least one roundabout"
    speeds = w.road_graph.speed_limits
    assert np.all((speeds > 8.0) & (speeds < 19.0))
    assert len(w.buildings) > 1000 and len(w.trees) > 1000 and len(w.cars_drive) > 500


def test_default_highway_allows_a_long_one_way_drive() -> None:
    start = time.perf_counter()
    w = generate_world("highway", 0)
    seconds = time.perf_counter() - start
    print(f"\nhighway default: {w.size[0]:.0f} x {w.size[1]:.0f} m in {seconds:.2f} s; {w.meta['counts']}")
    g = w.road_graph
    assert _connected(w)
    route = w.meta["route_nodes"]
    n = len(g.nodes)
    adj = coo_matrix((_edge_lengths(w), (g.edges[:, 0], g.edges[:, 1])), shape=(n, n))
    dist = dijkstra(adj, directed=False, indices=route[0])[route[-1]]
    assert dist >= 6000.0
    kinds = w.meta["edge_kind"]
    assert sum(k == "slip" for k in kinds) >= 4 and w.meta["bridges"]
    main = [k for k, kind in enumerate(kinds) if kind == "carriageway"]
    assert np.allclose(g.speed_limits[main], 31.29, atol=0.1)
    assert w.meta["max_curvature_per_m"] < 1 / 500.0


@pytest.mark.parametrize("name", ["small_urban", "small_highway"])
def test_graph_polylines_join_their_nodes(name: str, request: pytest.FixtureRequest) -> None:
    w = request.getfixturevalue(name)
    g = w.road_graph
    assert _connected(w)
    assert g.edges.shape == (len(g.polylines), 2) and g.widths.shape == g.speed_limits.shape == (len(g.edges),)
    for (a, b), p in zip(g.edges, g.polylines, strict=True):
        np.testing.assert_allclose(p[0], g.nodes[a], atol=1e-9)
        np.testing.assert_allclose(p[-1], g.nodes[b], atol=1e-9)
        steps = np.linalg.norm(np.diff(p, axis=0), axis=1)
        assert steps.max() < 25.0 and steps.min() > 1e-6
    for key in ("edge_kind", "lane_offset_m", "one_way"):
        assert len(w.meta[key]) == len(g.edges)


@pytest.mark.parametrize("name", ["small_urban", "small_highway"])
def test_everything_lies_inside_the_bounds(name: str, request: pytest.FixtureRequest) -> None:
    w = request.getfixturevalue(name)
    x0, y0, x1, y1 = w.bounds
    tol = 1e-6

    def inside(xy: np.ndarray) -> bool:
        xy = np.asarray(xy).reshape(-1, 2)
        return bool(
            np.all((xy[:, 0] >= x0 - tol) & (xy[:, 0] <= x1 + tol) & (xy[:, 1] >= y0 - tol) & (xy[:, 1] <= y1 + tol))
        )

    assert all(inside(b.footprint) for b in w.buildings + w.new_buildings)
    assert all(inside(a.polygon) for a in w.areas)
    assert all(inside(ln.points) for ln in w.lines)
    assert all(inside(r.centreline) for r in w.roads)
    assert inside(w.trees.xy) and inside(w.poles.xy) and inside(w.road_graph.nodes)
    assert inside(w.cars_drive.xy) and inside(w.cars_imagery.xy)


@pytest.mark.parametrize("name", ["small_urban", "small_highway"])
def test_buildings_stay_off_the_roads(name: str, request: pytest.FixtureRequest) -> None:
    w = request.getfixturevalue(name)
    rng = np.random.default_rng(0)
    blds = list(w.buildings) + list(w.new_buildings)
    sample = [blds[i] for i in rng.choice(len(blds), min(60, len(blds)), replace=False)]
    for b in sample:
        fp = b.footprint
        pts = np.concatenate([fp, 0.5 * (fp + np.roll(fp, -1, axis=0)), fp.mean(0, keepdims=True)])
        for r in w.roads:
            assert _seg_distance(pts, r.centreline).min() > r.width / 2, "a building stands on a road"


def test_parked_cars_differ_between_drive_and_imagery(small_urban: World) -> None:
    d, i = small_urban.cars_drive, small_urban.cars_imagery
    assert len(d) > 20 and len(i) > 20
    dist = np.linalg.norm(d.xy[:, None] - i.xy[None], axis=2).min(1)
    same = np.mean(dist < 0.05)  # the very same car in the very same spot
    assert 0.1 < same < 0.6
    assert np.all(d.length > 3.5) and np.all(d.width > 1.6) and np.all(d.height > 1.3)


def test_changes_since_the_imagery(small_urban: World) -> None:
    w = small_urban
    assert 1 <= len(w.removed_building_ids) and len(w.new_buildings) >= 1
    assert all(0 <= i < len(w.buildings) for i in w.removed_building_ids)
    assert 1.05 <= w.tree_growth <= 1.15
    assert len(w.buildings_at_drive()) == len(w.buildings) - len(w.removed_building_ids) + len(w.new_buildings)


def test_polygon_helpers() -> None:
    square = np.array([[0.0, 0.0], [2.0, 0.0], [2.0, 2.0], [0.0, 2.0]])
    clipped = clip_polygon_to_box(square, (1.0, -1.0, 3.0, 1.0))
    assert clipped.min(0).tolist() == [1.0, 0.0] and clipped.max(0).tolist() == [2.0, 1.0]
    assert clip_polygon_to_box(square, (5.0, 5.0, 6.0, 6.0)).shape == (0, 2)
    assert points_in_polygon(np.array([[1.0, 1.0], [3.0, 1.0]]), square).tolist() == [True, False]


def test_point_beside_an_l_shaped_polyline() -> None:
    p = np.array([[0.0, 0.0], [10.0, 0.0], [10.0, 10.0]])
    s = cumulative_length(p)
    normals = np.array([[0.0, 1.0], [0.0, 1.0], [-1.0, 0.0]])  # left of east, then of north
    pts = point_beside(p, s, normals, np.array([0.0, 5.0, 15.0, 20.0]), 2.0)
    # between the corner vertex and the next the normal blends the two: (10, 5) + 2 * (-0.5, 0.5)
    np.testing.assert_allclose(pts, [[0.0, 2.0], [5.0, 2.0], [9.0, 6.0], [8.0, 10.0]])
    np.testing.assert_allclose(point_beside(p, s, normals, np.array([5.0]), -1.0), [[5.0, -1.0]])
