"""rslpf.sim drive simulation: routes, lane-centre trajectory, GNSS, odometry, traffic.

Unit tests run on small hand-made worlds (a grid of streets, a dual carriageway) so they are
fast and independent of the world generator; one test drives a generated world when
rslpf.sim.world is available.
"""

from __future__ import annotations

import numpy as np
import pytest
from sim_scenes import distance_to_roads, dual_carriageway, grid_world

from rslpf.errors import ConfigError
from rslpf.geometry import compose, relative, vehicle_frame_errors, wrap_angle
from rslpf.radar.scan import RadarScan
from rslpf.sim.drive import SimulatedDrive, simulate_drive
from rslpf.sim.gnss import GnssConfig, canyon_index, simulate_gnss
from rslpf.sim.odometry import OdometryConfig, simulate_odometry
from rslpf.sim.route import plan_loop, plan_one_way, route_from_nodes
from rslpf.sim.traffic import Traffic
from rslpf.sim.trajectory import PathConfig, SpeedConfig, Trajectory, lane_path, plan_speed
from rslpf.sim.types import Building, World

# --------------------------------------------------------------------------- test worlds


@pytest.fixture(scope="module")
def grid() -> World:
    return grid_world()


@pytest.fixture(scope="module")
def drive(grid: World) -> SimulatedDrive:
    return simulate_drive("urban", 5, 1500.0, world=grid)


# --------------------------------------------------------------------------- routes


class TestRoutes:
    def test_loop_is_a_long_simple_cycle_with_turns(self, grid: World) -> None:
        rng = np.random.default_rng(0)
        route = plan_loop(grid.road_graph, 1500.0, rng, bounds=grid.bounds)
        assert route.closed and route.length >= 1500.0
        assert route.nodes[0] == route.nodes[-1]
        assert len(set(route.nodes[:-1].tolist())) == len(route.nodes) - 1  # simple
        ends = grid.road_graph.edges[route.edges]
        frm = np.where(route.reverse, ends[:, 1], ends[:, 0])
        to = np.where(route.reverse, ends[:, 0], ends[:, 1])
        np.testing.assert_array_equal(frm, route.nodes[:-1])
        np.testing.assert_array_equal(to, route.nodes[1:])
        # more turns than a rectangle: count direction changes of > 45 deg at nodes.
        xy = grid.road_graph.nodes[route.nodes]
        h = np.arctan2(*np.diff(xy, axis=0).T[::-1])
        turns = np.abs(wrap_angle(np.diff(np.concatenate([h, h[:1]]))))
        assert int((turns > np.radians(45)).sum()) >= 6

    def test_loop_too_long_for_the_graph(self) -> None:
        with pytest.raises(ConfigError, match="no simple cycle"):
            plan_loop(grid_world(3, 3).road_graph, 5000.0, np.random.default_rng(0))

    def test_one_way_flags_are_respected(self) -> None:
        world = dual_carriageway()
        route = plan_one_way(
            world.road_graph, 2000.0, np.random.default_rng(1), one_way=np.array(world.meta["one_way"])
        )
        assert not route.reverse.any()

    def test_left_hand_carriageway_without_flags(self) -> None:
        world = dual_carriageway(one_way_meta=False)
        for seed in range(4):
            route = plan_one_way(world.road_graph, 2000.0, np.random.default_rng(seed))
            xy, _, _ = route.polyline(world.road_graph)
            eastward = xy[-1, 0] > xy[0, 0]
            north = xy[:, 1].mean() > 0
            assert eastward == north, "drives on the right-hand carriageway"

    def test_route_from_nodes_rejects_illegal_direction(self) -> None:
        world = dual_carriageway()
        with pytest.raises(ConfigError, match="not joined"):
            route_from_nodes(world.road_graph, [1, 0], np.array(world.meta["one_way"]))


# --------------------------------------------------------------------------- trajectory


class TestLanePath:
    def test_on_the_road_and_left_of_the_centreline(self, grid: World) -> None:
        route = plan_loop(grid.road_graph, 1500.0, np.random.default_rng(3), bounds=grid.bounds)
        path = lane_path(grid.road_graph, route, PathConfig())
        d, w = distance_to_roads(path.xy, grid.road_graph)
        assert np.all(d <= w / 2), f"{d.max():.2f} m off the centreline"
        # on straights the lane centre is a quarter width left of the direction of travel.
        straight = np.abs(path.curvature) < 1e-9
        p = path.xy[straight]
        ahead = p + 0.5 * np.stack([np.cos(path.theta[straight]), np.sin(path.theta[straight])], 1)
        left = p + 2.5 * np.stack([-np.sin(path.theta[straight]), np.cos(path.theta[straight])], 1)
        d_left, _ = distance_to_roads(left, grid.road_graph)
        d_here, _ = distance_to_roads(p, grid.road_graph)
        assert np.median(d_here) == pytest.approx(2.5, abs=0.3)
        assert np.mean(d_left > d_here) > 0.9  # further from the centreline when moving left
        del ahead

    def test_smooth_and_closed(self, grid: World) -> None:
        route = plan_loop(grid.road_graph, 1500.0, np.random.default_rng(4), bounds=grid.bounds)
        path = lane_path(grid.road_graph, route)
        step = np.hypot(*np.diff(path.xy, axis=0).T)
        np.testing.assert_allclose(step, path.ds, rtol=0.02)  # arc-length parameterised
        assert np.abs(np.diff(path.theta)).max() < path.ds / 3.5  # turn radius >= ~3.5 m
        np.testing.assert_allclose(path.xy[-1], path.xy[0], atol=1e-6)
        assert abs(path.theta[-1] - path.theta[0]) == pytest.approx(2 * np.pi, abs=1e-6)
        radius = 1 / np.abs(path.curvature[np.abs(path.curvature) > 1e-9])
        assert radius.min() >= 4.0

    def test_speed_profile_limits(self, grid: World) -> None:
        route = plan_loop(grid.road_graph, 1500.0, np.random.default_rng(5), bounds=grid.bounds)
        path = lane_path(grid.road_graph, route)
        cfg = SpeedConfig(stop_probability=0.5)
        v, dwell = plan_speed(path, cfg, np.random.default_rng(0))
        assert v[0] == 0 and v[-1] == 0 and (dwell > 0).sum() >= 1
        assert np.all(v <= path.speed_limit + 1e-9)
        assert np.all(v**2 * np.abs(path.curvature) <= cfg.lateral_accel + 1e-6)
        acc = np.diff(v**2) / (2 * path.ds)
        assert acc.max() <= cfg.accel + 1e-6 and acc.min() >= -cfg.decel - 1e-6
        traj = Trajectory.from_speed(path, v, dwell)
        t = np.linspace(0, traj.duration, 5000)
        s = traj.arc_length_at(t)
        assert np.all(np.diff(s) >= -1e-9) and s[-1] == pytest.approx(path.length)
        assert traj.duration > path.length / path.speed_limit.max() + dwell.sum()


class TestDrive:
    def test_frames_timestamps_and_azimuths(self, drive: SimulatedDrive) -> None:
        ts = drive.timestamps
        assert ts.dtype == np.int64 and np.all(np.diff(ts) == 250_000)
        assert drive.length_m >= 1500.0
        i = 40
        az_t = drive.azimuth_times(i)
        assert az_t.shape == (400,) and az_t[200] == ts[i]
        assert az_t[0] == ts[i] - 125_000 and np.all(np.diff(az_t) == 625)
        az_p = drive.azimuth_poses(i)
        np.testing.assert_allclose(az_p[200], drive.poses[i], atol=1e-9)
        # the pose at the first and last azimuth bracket the frame's pose along the motion
        moved = np.hypot(*(az_p[-1, :2] - az_p[0, :2]))
        v = drive.trajectory.speed_at(drive.seconds(ts[i : i + 1]))[0]
        assert moved == pytest.approx(v * 0.249375, abs=0.3)

    def test_ground_truth_on_the_roads(self, drive: SimulatedDrive, grid: World) -> None:
        d, w = distance_to_roads(drive.poses[:, :2], grid.road_graph)
        assert np.all(d <= w / 2)

    def test_closed_loop_returns_to_start(self, drive: SimulatedDrive) -> None:
        gap = np.hypot(*(drive.poses[-1, :2] - drive.poses[0, :2]))
        assert gap < 3.0

    def test_deterministic_by_seed(self, grid: World) -> None:
        a = simulate_drive("urban", 11, 700.0, world=grid)
        b = simulate_drive("urban", 11, 700.0, world=grid)
        c = simulate_drive("urban", 12, 700.0, world=grid)
        for name in ("timestamps", "poses", "odometry"):
            np.testing.assert_array_equal(getattr(a, name), getattr(b, name))
        np.testing.assert_array_equal(a.gnss.xy, b.gnss.xy)
        np.testing.assert_array_equal(a.cars_at_frame(7).xy, b.cars_at_frame(7).xy)
        assert a.timestamps[0] != c.timestamps[0]
        assert len(a) != len(c) or not np.allclose(a.poses, c.poses)

    def test_highway_drive_is_one_way_on_its_carriageway(self) -> None:
        world = dual_carriageway(length=4000.0)
        d = simulate_drive("highway", 3, 2000.0, world=world)
        assert 2000.0 <= d.length_m <= 2030.0  # frames span the length asked
        assert np.all(d.poses[:, 1] > 0) and np.all(np.abs(d.poses[:, 2]) < 0.05)  # east, north lane
        assert np.all(np.abs(d.poses[:, 1] - (8.0 + 1.8)) < 0.05)  # lane_offset_m from meta
        v = np.hypot(*np.diff(d.poses[:, :2], axis=0).T) / 0.25
        assert np.median(v) > 27.0

    def test_scans_depend_on_seed_and_frame_only(self, drive: SimulatedDrive) -> None:
        class Recorder:
            def simulate(self, poses, timestamps, rng, traffic=None) -> RadarScan:
                p = rng.random((400, 8)).astype(np.float32)
                return RadarScan(
                    timestamps,
                    np.arange(400) * 2 * np.pi / 400,
                    np.ones(400, bool),
                    p,
                    0.5,
                    0.25,
                    source=str(len(traffic)),
                )

        radar = Recorder()
        first = drive.simulate_scan(9, radar)
        drive.simulate_scan(3, radar)
        again = drive.simulate_scan(9, radar)
        np.testing.assert_array_equal(first.power, again.power)
        assert not np.array_equal(first.power, drive.simulate_scan(10, radar).power)
        with pytest.raises(IndexError):
            drive.simulate_scan(len(drive), radar)


# --------------------------------------------------------------------------- GNSS


class TestGnss:
    def test_open_sky_statistics(self) -> None:
        cfg = GnssConfig()
        n = 24_000  # 100 minutes at 4 Hz
        xy = np.stack([np.arange(n) * 2.5, np.zeros(n)], 1)
        g = simulate_gnss(xy, 0.25, np.zeros(n), np.random.default_rng(0), cfg)
        ok = np.isfinite(g.xy[:, 0])
        assert 0.97 < ok.mean() <= 1.0
        err = (g.xy - xy)[ok & ~g.multipath]
        expected = np.hypot(cfg.white_sigma, cfg.bias_sigma)
        np.testing.assert_allclose(err.std(0), expected, rtol=0.25)
        assert np.abs(err.mean(0)).max() < 0.5 * expected
        # white part: frame-to-frame differences see only the white noise.
        np.testing.assert_allclose(np.diff(err, axis=0).std(0) / np.sqrt(2), cfg.white_sigma, rtol=0.15)
        # the bias is slow: errors a few seconds apart stay strongly correlated.
        e = (g.xy - xy)[:, 0]
        both = np.isfinite(e[:-20]) & np.isfinite(e[20:])
        assert np.corrcoef(e[:-20][both], e[20:][both])[0, 1] > 0.5
        z = err / g.sigma[ok & ~g.multipath, None]
        assert 0.75 < z.std() < 1.3  # the reported sigma is honest in the open

    def test_urban_canyon_outages_and_optimistic_multipath(self) -> None:
        n = 24_000
        xy = np.stack([np.arange(n) * 2.5, np.zeros(n)], 1)
        open_sky = simulate_gnss(xy, 0.25, np.zeros(n), np.random.default_rng(1))
        canyon = simulate_gnss(xy, 0.25, np.full(n, 0.8), np.random.default_rng(1))
        out_open = np.mean(~np.isfinite(open_sky.xy[:, 0]))
        out_canyon = np.mean(~np.isfinite(canyon.xy[:, 0]))
        assert out_canyon > 3 * out_open and 0.03 < out_canyon < 0.5
        assert canyon.multipath.mean() > 3 * open_sky.multipath.mean()
        ok = np.isfinite(canyon.xy[:, 0])
        z = np.hypot(*(canyon.xy - xy).T) / canyon.sigma
        assert np.nanmedian(z[ok & canyon.multipath]) > 1.5 * np.nanmedian(z[ok & ~canyon.multipath])
        assert np.all(np.isnan(canyon.sigma[~ok]))

    def test_no_fix_under_a_bridge_until_reacquired(self) -> None:
        n = 400
        xy = np.stack([np.arange(n) * 7.5, np.zeros(n)], 1)
        overhead = np.zeros(n, bool)
        overhead[[100, 101]] = True
        g = simulate_gnss(xy, 0.25, np.zeros(n), np.random.default_rng(3), overhead=overhead)
        lost = np.flatnonzero(~np.isfinite(g.xy[:, 0]))
        assert {100, 101, 102, 103, 104, 105} <= set(lost.tolist())
        assert not set(range(120, 130)) & set(lost.tolist())

    def test_canyon_index(self) -> None:
        def wall(y0: float, y1: float) -> Building:
            return Building(np.array([[-50, y0], [50, y0], [50, y1], [-50, y1]], float), 20.0, (0.5, 0.5, 0.5))

        street = (wall(6, 20), wall(-20, -6))
        idx = canyon_index(np.array([[0.0, 0.0], [300.0, 0.0]]), street)
        assert idx[0] >= 0.4 and idx[1] == 0.0

    def test_drive_gnss_in_the_grid_canyons(self, drive: SimulatedDrive) -> None:
        assert drive.gnss.canyon.mean() > 0.3
        err = np.hypot(*(drive.gnss.xy - drive.poses[:, :2]).T)
        assert 1.0 < np.nanmedian(err) < 8.0


# --------------------------------------------------------------------------- odometry


class TestOdometry:
    def test_frame_errors_and_bounded_drift(self, drive: SimulatedDrive) -> None:
        odo = drive.odometry
        true = relative(drive.poses[:-1], drive.poses[1:])
        assert np.all(odo[0] == 0)
        dist = np.hypot(*true[:, :2].T)
        moving = dist > 1.0
        rel_err = np.abs(odo[1:, 0] - true[:, 0])[moving] / dist[moving]
        assert 0.003 < np.median(rel_err) < 0.03
        yaw_err = np.degrees(np.abs(wrap_angle(odo[1:, 2] - true[:, 2])))
        assert 0.03 < np.median(yaw_err) < 0.3
        poses = [drive.poses[0]]
        for o in odo[1:]:
            poses.append(compose(poses[-1], o))
        e = vehicle_frame_errors(np.array(poses), drive.poses)
        assert np.hypot(*e[:, :2].T).max() < 0.08 * drive.length_m
        assert np.degrees(np.abs(e[:, 2])).max() < 25.0

    def test_noise_free_config_integrates_exactly(self, drive: SimulatedDrive) -> None:
        quiet = OdometryConfig(0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 60.0, 0.0)
        odo = simulate_odometry(drive.poses, 0.25, np.random.default_rng(0), quiet)
        pose = drive.poses[0]
        for o in odo[1:]:
            pose = compose(pose, o)
        np.testing.assert_allclose(pose[:2], drive.poses[-1, :2], atol=1e-6)


# --------------------------------------------------------------------------- traffic


class TestTraffic:
    def test_vehicles_on_lanes_both_ways_and_moving(self, grid: World) -> None:
        traffic = Traffic(grid.road_graph, 120.0, np.random.default_rng(2))
        cars = traffic.cars_at(30.0)
        assert len(cars) >= 20
        d, w = distance_to_roads(cars.xy, grid.road_graph)
        assert np.all(d <= w / 2)
        # both directions on east-west streets: headings near 0 and near pi.
        ew = np.abs(np.sin(cars.yaw)) < 0.3
        assert (np.cos(cars.yaw[ew]) > 0).any() and (np.cos(cars.yaw[ew]) < 0).any()
        later = traffic.cars_at(31.0)
        assert not np.allclose(later.xy[: len(cars)], cars.xy) or len(later) != len(cars)

    def test_ego_clearance(self, drive: SimulatedDrive) -> None:
        for i in range(0, len(drive), 50):
            cars = drive.cars_at_frame(i)
            gap = np.hypot(*(cars.xy - drive.poses[i, :2]).T)
            assert gap.size == 0 or gap.min() > drive.config.traffic.ego_clearance_m

    def test_one_way_traffic_is_legal(self) -> None:
        world = dual_carriageway(length=4000.0)
        traffic = Traffic(
            world.road_graph,
            60.0,
            np.random.default_rng(0),
            one_way=np.array(world.meta["one_way"]),
            lane_offsets=np.array(world.meta["lane_offset_m"]),
        )
        cars = traffic.cars_at(20.0)
        assert len(cars) > 10
        north = cars.xy[:, 1] > 0
        assert np.all(np.cos(cars.yaw[north]) > 0.99) and np.all(np.cos(cars.yaw[~north]) < -0.99)


# --------------------------------------------------------------------------- generated world


def test_drive_on_a_generated_world() -> None:
    from rslpf.sim.world import generate_world

    world = generate_world("urban", 3, route_length_m=800.0)
    d = simulate_drive("urban", 3, 800.0, world=world)
    assert d.length_m >= 800.0 and d.trajectory.path.closed
    dist, w = distance_to_roads(d.poses[:, :2], world.road_graph)
    assert np.all(dist <= w / 2 + 0.5)
