"""rslpf.sim.osm_world and rslpf.evaluation.real_street: the real street through the simulator."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from rslpf.data.drives import load_drive
from rslpf.evaluation.real_street import compare, format_summary, structure_statistics
from rslpf.maps.vector import OsmLine, OsmMapData, OsmPolygon
from rslpf.radar.scan import RadarScan
from rslpf.run import subsample_drive
from rslpf.sim.cars import clear_of
from rslpf.sim.osm_world import (
    TYPICAL_HEIGHT_M,
    OsmWorldConfig,
    to_local,
    traffic_lanes,
    traffic_snapshot,
    world_from_osm,
)
from rslpf.sim.radar import RadarConfig, with_overrides

pytest.importorskip("shapely")


def test_world_from_osm_heights_lines_and_what_the_map_lacks() -> None:
    tall = OsmPolygon(np.array([[1000.0, 1000.0], [1020.0, 1000.0], [1020.0, 1020.0], [1000.0, 1020.0]]), (), "yes",
                      "w1", height_m=21.0)  # fmt: skip
    levels = OsmPolygon(tall.exterior + [40.0, 0.0], (), "house", "w2", levels=3.0)
    plain = OsmPolygon(tall.exterior + [80.0, 0.0], (), "church", "w3")
    road = OsmLine(np.array([[900.0, 990.0], [1200.0, 990.0]]), "residential", "w4", width_m=7.0)
    wall = OsmLine(np.array([[1000.0, 1030.0], [1100.0, 1030.0]]), "wall", "w5")
    data = OsmMapData("EPSG:32630", "t", (850.0, 900.0, 1250.0, 1100.0), (np.nan,) * 4, None,
                      buildings=(tall, levels, plain), highways=(road,), barriers=(wall,))  # fmt: skip
    world, origin = world_from_osm(data, data.bounds, seed=1)
    assert [b.height for b in world.buildings] == [21.0, 10.0, TYPICAL_HEIGHT_M["church"]]
    np.testing.assert_allclose(world.buildings[0].footprint + origin, tall.exterior)
    assert world.lines[0].kind == "wall" and len(world.roads) == 1
    assert len(world.cars_drive) > 10 and len(world.poles) > 3  # parked cars and lamps along the street
    inside = [(c[0] > 1000 - origin[0]) & (c[0] < 1020 - origin[0]) for c in world.cars_drive.xy]
    assert not any(inside[k] and 1000 - origin[1] < world.cars_drive.xy[k, 1] < 1020 - origin[1]
                   for k in range(len(inside)))  # fmt: skip
    again, _ = world_from_osm(data, data.bounds, seed=1)
    np.testing.assert_array_equal(again.cars_drive.xy, world.cars_drive.xy)
    np.testing.assert_allclose(to_local(np.array([1000.0, 1000.0, 0.3]), origin)[:2], [1000.0, 1000.0] - origin)


def test_traffic_on_the_mapped_carriageways() -> None:
    two_way = OsmLine(np.array([[0.0, 0.0], [2000.0, 0.0]]), "primary", "w1", width_m=8.0)
    one_way = OsmLine(np.array([[0.0, 100.0], [2000.0, 100.0]]), "secondary", "w2", width_m=4.0, oneway=True)
    path = OsmLine(np.array([[0.0, 50.0], [2000.0, 50.0]]), "footway", "w3")
    tunnel = OsmLine(np.array([[0.0, 150.0], [2000.0, 150.0]]), "primary", "w4", tunnel=True)
    data = OsmMapData("EPSG:32630", "t", (-10.0, -10.0, 2010.0, 160.0), (np.nan,) * 4, None,
                      highways=(two_way, one_way, path, tunnel))  # fmt: skip
    origin = np.array([1000.0, 0.0])
    lanes = traffic_lanes(data, data.bounds, origin)
    assert [off for _, off in lanes[0]] == [1.75, -1.75] and [off for _, off in lanes[1]] == [0.0]
    np.testing.assert_allclose(lanes[0][0][0], two_way.points - origin)
    cars = traffic_snapshot(lanes, np.random.default_rng(0), per_km=100.0)
    # 100 a km over 2 km of each road, less 12 m clear of each end: about 200 on each
    on_two_way = np.abs(cars.xy[:, 1]) < 3
    assert 150 < on_two_way.sum() < 250 and 150 < (np.abs(cars.xy[:, 1] - 100) < 1).sum() < 250
    assert len(cars) == on_two_way.sum() + (np.abs(cars.xy[:, 1] - 100) < 1).sum()  # nothing on the path or tunnel
    left = cars.xy[:, 1] > 0  # left-hand traffic: the lane left of the polyline drives along it
    np.testing.assert_allclose(np.cos(cars.yaw[on_two_way & left]), 1.0, atol=1e-6)
    np.testing.assert_allclose(np.cos(cars.yaw[on_two_way & ~left]), -1.0, atol=1e-6)
    again = traffic_snapshot(lanes, np.random.default_rng(0), per_km=100.0)
    np.testing.assert_array_equal(again.xy, cars.xy)
    near = clear_of(cars, np.array([0.0, 0.0]), 30.0)
    assert len(near) < len(cars) and np.hypot(*near.xy.T).min() > 30.0
    assert len(near.yaw) == len(near.length) == len(near.colour) == len(near)


def test_structure_statistics_of_a_known_scan() -> None:
    power = np.zeros((400, 1000), np.float32)
    power[:, 200] = 0.5  # a ring at bin 200 on every azimuth: first return, nothing behind
    power[:10, 500] = 0.5  # something 13 m behind it on ten azimuths
    power[20] = 0.2  # one bright streak (above 40, below the strong level)
    scan = RadarScan(np.arange(400, dtype=np.int64), np.arange(400) * 2 * np.pi / 400, np.ones(400, bool), power,
                     0.0432, 0.0216)  # fmt: skip
    s = structure_statistics(scan)
    assert s["streaks"] == 1 and s["behind_first_share"] == pytest.approx(
        10 / 409, abs=1e-6
    )  # the streak hides one ring bin
    assert s["median_strong_range_m"] == pytest.approx(0.0216 + 200 * 0.0432)
    # by range: the ring (8.7 m) in 3-10 m, the ten returns behind it (21.6 m) in 20-40 m
    assert s["strong_share_3_10m"] > 0 and s["strong_share_10_20m"] == 0
    assert s["strong_share_20_40m"] == pytest.approx(10 / (400 * 463), rel=0.01) and s["strong_share_40_60m"] == 0
    assert np.isnan(s["strong_share_60_100m"])  # beyond the 43 m scan


def test_mean_structure_over_scans() -> None:
    from rslpf.sim.compare_real import mean_structure

    power = np.zeros((400, 1000), np.float32)
    power[:, 200] = 0.5
    scans = [RadarScan(np.arange(400, dtype=np.int64), np.arange(400) * 2 * np.pi / 400, np.ones(400, bool),
                       power * k, 0.0432, 0.0216) for k in (1.0, 0.0)]  # fmt: skip
    m = mean_structure(scans)
    assert m["strong_share"] == pytest.approx(0.5 * 400 / 400_000) and m["streaks"] == 0
    assert m["median_strong_range_m"] == pytest.approx(0.0216 + 200 * 0.0432)  # the blank scan has none
    assert np.isnan(m["strong_share_100_165m"]) and mean_structure([]) == {}


def test_the_real_street(shared_data: Path) -> None:
    drive = load_drive(shared_data / "oxford_radar_tiny", map=shared_data / "osm" / "oxford.osm",
                       extrinsics_dir=shared_data / "oxford_sdk_extrinsics")  # fmt: skip
    sub, _ = subsample_drive(drive, every=5)
    result = compare(sub, shifts=1)
    s = result["summary"]
    quiet = compare(sub, shifts=1, config=OsmWorldConfig(traffic_per_km=0.0))["summary"]
    assert quiet["strong_share_10_20m_sim"] < s["strong_share_10_20m_sim"]  # the street's traffic
    brighter = compare(sub, shifts=1, radar=with_overrides(RadarConfig(), {"gain_db": 73.0}))
    assert brighter["radar_config"]["gain_db"] == 73.0 and result["radar_config"]["gain_db"] == RadarConfig().gain_db
    assert brighter["summary"]["strong_share_sim"] > s["strong_share_sim"]  # the same scenes, 6 dB more gain
    assert brighter["summary"]["strong_share_real"] == s["strong_share_real"]
    assert len(result["scans"]) == 3 and result["world"]["buildings"] > 100
    assert -1 <= s["cartesian_correlation"] <= 1 and 0 <= s["near_structure_all"] <= 1
    assert s["streaks_real"] >= 0 and "| Cartesian correlation |" in format_summary(s)


def test_the_simulated_street_replaces_only_the_scans(shared_data: Path) -> None:
    from rslpf.evaluation.real_street import simulated_street

    drive = load_drive(shared_data / "oxford_radar_tiny", map=shared_data / "osm" / "oxford.osm")
    sub, _ = subsample_drive(drive, every=5)
    street = simulated_street(sub)
    assert street.name == f"{sub.name}:simulated_street" and street.meta["simulated_street"]["seed"] == 0
    for field in ("poses", "gnss", "odometry", "timestamps"):
        np.testing.assert_array_equal(getattr(street, field), getattr(sub, field))
    assert street.satellite is sub.satellite
    real, sim = sub.scan(1), street.scan(1)
    assert sim.power.shape[0] == real.power.shape[0] and not np.array_equal(sim.power[:, :100], real.power[:, :100])
    assert abs(sim.mid_time_us - int(sub.timestamps[1])) < 1000  # the real scan's time, within 1 ms
    np.testing.assert_array_equal(simulated_street(sub).scan(1).power, sim.power)  # deterministic


def test_evaluate_refuses_a_simulated_street_without_a_real_drive_and_osm_map() -> None:
    from rslpf.errors import ConfigError
    from rslpf.evaluate import parse_args

    with pytest.raises(ConfigError, match="--simulated-street"):
        parse_args(["--drive", "robotcar_01", "--simulated-street", "--out", "x"])
