"""rslpf.sim.osm_map: a simulated world as an OSM map, with OSM's errors, deterministic by seed."""

from __future__ import annotations

import numpy as np
import pytest

from rslpf.maps.alignment import known_map_alignment
from rslpf.maps.osm import OSM_CHANNELS
from rslpf.sim.osm_map import OsmSimConfig, render_world_osm, world_osm_features
from rslpf.sim.world import generate_world

pytest.importorskip("shapely")


@pytest.fixture(scope="module")
def world():
    return generate_world("urban", 31, route_length_m=700.0)


def test_deterministic_by_seed(world) -> None:
    a, ra = world_osm_features(world)
    b, rb = world_osm_features(world)
    c, rc = world_osm_features(world, seed=5)
    assert ra == rb and a.summary() == b.summary()
    np.testing.assert_array_equal(a.buildings[3].exterior, b.buildings[3].exterior)
    assert rc["seed"] == 5 and rc["georef_error"] != ra["georef_error"] and a.summary() != c.summary()


def test_what_the_map_holds_and_misses(world) -> None:
    data, record = world_osm_features(world)
    counts = data.summary()
    n_buildings = len(world.buildings)
    assert 0.93 * n_buildings <= counts["buildings"] <= n_buildings  # a few missing, none of the new ones
    assert counts["highways"] == len(world.roads)  # the road network is complete
    assert counts["barriers"] < 0.4 * sum(ln.kind != "kerb" for ln in world.lines)  # most walls, hedges missing
    assert 0 < len(data.trees) < 0.1 * len(world.trees)  # mapped trees are few
    assert all(h.width_source == "default" for h in data.highways)  # a class, not a width
    assert abs(record["georef_error"]["dx_m"]) <= OsmSimConfig().shift_max_m


def test_features_sit_where_the_recorded_error_puts_them(world) -> None:
    cfg = OsmSimConfig(footprint_shift_sigma_m=0.0, footprint_tolerance_m=0.01, building_share=1.0)
    data, record = world_osm_features(world, config=cfg)
    m = render_world_osm(world, 1.3, config=cfg)
    alignment = known_map_alignment(m)
    assert alignment is not None
    truth = alignment.to_map(np.asarray(world.buildings[0].footprint, np.float64))
    np.testing.assert_allclose(data.buildings[0].exterior.mean(0), truth.mean(0), atol=0.05)
    assert m.kind == "osm" and m.channel_names == OSM_CHANNELS and m.meta["georef_error"] == record["georef_error"]
    assert m.bounds == pytest.approx(world.bounds, abs=1.3)


def test_a_highway_world_gets_woods_not_every_tree() -> None:
    w = generate_world("highway", 32, route_length_m=900.0)
    data, _ = world_osm_features(w)
    woods = [p for p in data.vegetation if p.kind == "wood"]
    assert woods and len(data.trees) < 0.1 * len(w.trees)
