"""Navtech simulator: output format, determinism, geometry and handedness, occlusion,
partial penetration, weak flat ground, vehicles, the realism statistics."""

from __future__ import annotations

import argparse
import time
from dataclasses import replace

import numpy as np
import pytest

from rslpf.errors import ConfigError, ShapeError
from rslpf.geometry import radar_pixel_from_vehicle, transform_points
from rslpf.radar.scan import polar_to_cartesian
from rslpf.sim.compare_real import scan_statistics, street_world, sweep_poses
from rslpf.sim.radar import (
    RadarConfig,
    RadarSimulator,
    _row_pieces,
    check_radar_config,
    parse_setting,
    radar_from_settings,
    with_overrides,
)
from rslpf.sim.types import Area, Building, CarSet, LineFeature, PointSet, RoadGraph, World

CLEAN = RadarConfig(stochastic=False)
POSE = np.array([5.0, -3.0, 0.7])  # the radar's world pose in most tests


def rect(x0: float, y0: float, x1: float, y1: float) -> np.ndarray:
    return np.array([[x0, y0], [x1, y0], [x1, y1], [x0, y1]], float)


def make_world(buildings=(), lines=(), areas=None, trees=None, poles=None, cars=None, imagery=None) -> World:
    """A hand-made world; by default paved all over (little ground clutter)."""
    if areas is None:
        areas = (Area(rect(-250, -250, 250, 250), "pavement"),)
    graph = RoadGraph(np.zeros((0, 2)), np.zeros((0, 2), int), (), np.zeros(0), np.zeros(0))
    return World(
        "urban",
        3,
        (-250.0, -250.0, 250.0, 250.0),
        tuple(buildings),
        (),
        tuple(lines),
        tuple(areas),
        trees or PointSet.empty(),
        poles or PointSet.empty(),
        cars or CarSet.empty(),
        imagery or CarSet.empty(),
        graph,
    )


def poles_at(xy_world: np.ndarray, radius: float = 0.1, height: float = 6.0) -> PointSet:
    n = len(xy_world)
    return PointSet(
        np.asarray(xy_world, float), np.full(n, radius), np.full(n, height), np.zeros(n), np.full(n, "lamp")
    )


def cars_at(xy: np.ndarray, yaw: float = 0.0) -> CarSet:
    n = len(xy)
    return CarSet(
        np.asarray(xy, float), np.full(n, yaw), np.full(n, 4.5), np.full(n, 1.8), np.full(n, 1.5), np.full((n, 3), 0.5)
    )


def world_of(vehicle_xy: np.ndarray) -> np.ndarray:
    """World points of vehicle-frame points for the radar at POSE."""
    return transform_points(POSE, np.asarray(vehicle_xy, float))


def static(sim: RadarSimulator, pose: np.ndarray = POSE, seed: int = 0):
    cfg = sim.config
    ts = (1_000_000 + np.arange(cfg.azimuths) * 625).astype(np.int64)
    return sim.simulate(np.repeat(np.asarray(pose, float)[None], cfg.azimuths, 0), ts, np.random.default_rng(seed))


def polar_u8(scan) -> np.ndarray:
    return np.rint(scan.power * 255.0)


def window_peak(scan, r: float, phi: float, dr: float = 1.0, dphi: float = 0.05) -> float:
    """Max uint8 power within +-dr m and +-dphi rad of (r, phi)."""
    p = polar_u8(scan)
    rng = scan.bin_ranges()
    d = np.abs(np.angle(np.exp(1j * (scan.azimuths - phi))))
    return float(p[np.ix_(d < dphi, np.abs(rng - r) < dr)].max())


@pytest.fixture(scope="module")
def street():
    return street_world(1, blocks=2, block=100.0)


def test_output_format(street):
    cfg = RadarConfig()
    sim = RadarSimulator(street, cfg)
    poses, ts = sweep_poses(np.array([0.0, -1.5, 0.0]), 10.0, 0.0, cfg, t0_us=1_547_131_046_353_776)
    t = time.perf_counter()
    scan = sim.simulate(poses, ts, np.random.default_rng(0))
    print(f"\nfirst scan (with rasterisation): {1e3 * (time.perf_counter() - t):.0f} ms")
    t = time.perf_counter()
    sim.simulate(poses, ts, np.random.default_rng(1))
    print(f"second scan: {1e3 * (time.perf_counter() - t):.0f} ms")
    assert scan.power.shape == (400, 3768) and scan.power.dtype == np.float32
    assert scan.power.min() >= 0.0 and scan.power.max() <= 1.0
    np.testing.assert_array_equal(np.round(scan.power * 255) / 255, scan.power)  # uint8 / 255
    assert scan.first_bin_range == pytest.approx(0.0216) and scan.range_resolution == 0.0432
    assert scan.valid.all() and scan.source == "sim"
    np.testing.assert_array_equal(scan.timestamps, ts)
    counts = np.round(np.arange(400) * 5600 / 400)
    np.testing.assert_allclose(scan.azimuths, counts / 5600 * 2 * np.pi)
    assert scan.power.max() > 80 / 255  # structure is seen


def test_bad_input_shapes(street):
    sim = RadarSimulator(street)
    with pytest.raises(ShapeError):
        sim.simulate(np.zeros((10, 3)), np.zeros(10, np.int64), np.random.default_rng(0))


def test_deterministic_by_seed(street):
    sim = RadarSimulator(street)
    a, b, c = (static(sim, np.array([0.0, -1.5, 0.3]), s) for s in (7, 7, 8))
    np.testing.assert_array_equal(a.power, b.power)
    assert np.mean(a.power != c.power) > 0.3
    # and independent of the cached raster window (a fresh simulator gives the same scan)
    np.testing.assert_array_equal(static(RadarSimulator(street), np.array([0.0, -1.5, 0.3]), 7).power, a.power)


def test_scan_independent_of_what_was_cast_before(street):
    """A scan is a function of the world, the poses and the seed alone: casting another scan
    first (whose raster window also covers this one, at another origin) changes no pixel."""
    pose = np.array([0.0, -1.5, 0.3])
    fresh = static(RadarSimulator(street), pose, 7).power
    sim = RadarSimulator(street)
    static(sim, np.array([30.3, 10.1, 1.0]), 3)
    np.testing.assert_array_equal(static(sim, pose, 7).power, fresh)


def test_windows_built_counts_the_rasterisations(street):
    sim = RadarSimulator(street)
    assert sim.windows_built == 0
    static(sim, np.array([0.0, -1.5, 0.3]))
    static(sim, np.array([10.0, -1.5, 0.3]))  # inside the window's margin: reused
    assert sim.windows_built == 1
    static(sim, np.array([0.0, -1.5 + sim.config.raster_margin, 0.3]))  # beyond it: a new window
    assert sim.windows_built == 2


def test_a_speckle_bank_keeps_the_speckle_and_the_determinism(street):
    """speckle_bank N: the fields are drawn once per simulator (a fresh one gives the same scan),
    each scan takes one of them circularly shifted (seeds differ), and the field is the same
    unit-mean speckle as fresh draws give."""
    banked = RadarSimulator(street, replace(RadarConfig(), speckle_bank=4))
    pose = np.array([0.0, -1.5, 0.3])
    a, b = static(banked, pose, 7), static(banked, pose, 8)
    np.testing.assert_array_equal(static(RadarSimulator(street, banked.config), pose, 7).power, a.power)
    assert np.mean(a.power != b.power) > 0.3
    fresh, no_a, no_b = RadarSimulator(street, replace(RadarConfig(), speckle_bank=0))._speckle(
        np.random.default_rng(0)
    )
    field, da, db = banked._speckle(np.random.default_rng(0))
    assert len(banked._speckle_bank) == 4 and field.shape == fresh.shape and no_a == no_b == 0
    for values in (fresh, field):
        assert values.mean() == pytest.approx(1.0, abs=0.02) and values.std() == pytest.approx(1.0, abs=0.05)
    # one of the bank's fields, at a random circular shift
    assert any(field is f for f in banked._speckle_bank) and (da, db) != (0, 0)


def test_row_pieces_cover_the_rows_with_their_shifted_sources():
    for n, shift in ((400, 0), (400, 7), (400, 399), (45, 33), (5, 2)):
        pieces = _row_pieces(n, shift)
        rows = np.concatenate([np.arange(n)[r] for r, _ in pieces])
        src = np.concatenate([np.arange(n)[s] for _, s in pieces])
        np.testing.assert_array_equal(rows, np.arange(n))
        np.testing.assert_array_equal(src, (np.arange(n) - shift) % n)
        assert all(r.stop - r.start <= 32 for r, _ in pieces)


def test_pole_geometry_and_handedness():
    """A pole at vehicle-frame (20, 10) (ahead, to the left) appears at azimuth phi with
    (r cos phi, -r sin phi) = (20, 10), range sqrt(500), and at the right Cartesian pixel."""
    target = np.array([20.0, 10.0])
    scan = static(RadarSimulator(make_world(poles=poles_at(world_of([target]))), CLEAN))
    p = polar_u8(scan)
    p[:, : int(4.0 / 0.0432)] = 0  # the near-range self return
    a, b = np.unravel_index(np.argmax(p), p.shape)
    phi = np.mod(np.arctan2(-target[1], target[0]), 2 * np.pi)
    assert abs(np.angle(np.exp(1j * (scan.azimuths[a] - phi)))) < np.radians(1.0)
    assert abs(scan.bin_ranges()[b] - np.hypot(*target)) < 0.3
    img = polar_to_cartesian(scan, 256, 0.25).image
    img[np.hypot(*np.mgrid[-127.5:128.5, -127.5:128.5]) < 4.0 / 0.25] = 0
    row, col = np.unravel_index(np.argmax(img), img.shape)
    exp_row, exp_col = radar_pixel_from_vehicle(target, 256, 0.25)
    assert abs(row - exp_row) <= 2 and abs(col - exp_col) <= 2
    # the mirrored position (vehicle right) is dark
    mirror = np.mod(np.arctan2(target[1], target[0]), 2 * np.pi)
    assert window_peak(scan, np.hypot(*target), mirror) < p.max() - 40


def test_wall_occludes_and_hedge_partly():
    """A tall building between the radar and a pole hides it (leak only); a hedge passes a
    fraction; a low garden wall close by hides little of a pole well behind it."""
    pole_v = np.array([40.0, 0.0])
    base = make_world(poles=poles_at(world_of([pole_v]), height=3.0))
    house = Building(world_of([[18, -6], [26, -6], [26, 6], [18, 6]]), 9.0, (0.5, 0.5, 0.5))
    hedge = LineFeature(world_of([[20, -8], [20, 8]]), "hedge", 3.0, 1.0)  # hides all the pole
    low_wall = LineFeature(world_of([[8, -8], [8, 8]]), "wall", 1.0, 0.25)
    level = {}
    for name, w in {
        "open": base,
        "house": replace(base, buildings=(house,)),
        "hedge": replace(base, lines=(hedge,)),
        "low wall": replace(base, lines=(low_wall,)),
    }.items():
        level[name] = window_peak(static(RadarSimulator(w, CLEAN)), 40.0, 0.0, dr=0.6)
    print(level)
    units_per_db = 1.98  # uint8 units per dB of power
    assert level["open"] > 75
    assert level["open"] - level["house"] > 25 * units_per_db or level["house"] < 20
    assert 2 * units_per_db < level["open"] - level["hedge"] < 20 * units_per_db
    assert level["open"] - level["low wall"] < 3 * units_per_db


def test_flat_ground_is_weak():
    grass = Area(rect(-150, -150, 150, 150), "grass")
    road = Area(world_of([[-100, -4], [100, -4], [100, 4], [-100, 4]]), "pavement")
    ground = static(RadarSimulator(make_world(areas=(grass, road)), CLEAN))
    wall = Building(world_of([[30, -20], [34, -20], [34, 20], [30, 20]]), 8.0, (0.5, 0.5, 0.5))
    built = static(RadarSimulator(make_world(areas=(grass, road), buildings=(wall,)), CLEAN))
    g = polar_u8(ground)[:, int(5 / 0.0432) :]
    assert np.percentile(g, 99) < 42 and g.mean() < 20
    assert window_peak(built, 30.0, 0.0, dr=1.0) - np.percentile(g, 99) > 40


def test_incidence_angle():
    """A facade seen head-on is brighter than the same facade seen obliquely."""
    face = Building(world_of([[30, -40], [36, -40], [36, 40], [30, 40]]), 8.0, (0.5, 0.5, 0.5))
    scan = static(RadarSimulator(make_world(buildings=(face,)), CLEAN))
    oblique = np.arctan2(30 / np.tan(np.radians(35)), 30)  # facade point seen 55 deg off its normal
    head_on = window_peak(scan, 30.0, 0.0, dr=0.8, dphi=0.02)
    r_ob = 30.0 / np.cos(oblique)
    side = max(
        window_peak(scan, r_ob, np.mod(-oblique, 2 * np.pi), dr=1.5, dphi=0.02),
        window_peak(scan, r_ob, oblique, dr=1.5, dphi=0.02),
    )
    assert head_on - side > 6


def test_opaque_depth_keeps_a_facade_as_bright_at_a_coarser_step():
    """A facade returns what its first bins intercept: sampled every 4 bins it came out 1.5 dB
    brighter than every 2; with opaque_depth_bins=2 it is as bright as at the finer step."""
    face = Building(world_of([[30, -40], [36, -40], [36, 40], [30, 40]]), 8.0, (0.5, 0.5, 0.5))
    world = make_world(buildings=(face,))

    def peaks(**settings) -> np.ndarray:
        base = replace(CLEAN, range_step_bins=2, opaque_depth_bins=0)
        scan = static(RadarSimulator(world, replace(base, **settings)))
        return np.array([window_peak(scan, 30.0, 0.0, dr=0.8, dphi=0.02), window_peak(scan, 33.0, 0.3, dr=1.5)])

    fine = peaks()
    np.testing.assert_array_equal(peaks(opaque_depth_bins=2), fine)  # the step itself: nothing changes
    assert np.all(peaks(range_step_bins=4) - fine >= 2)  # uint8 units, ~0.5 dB each
    assert np.all(np.abs(peaks(range_step_bins=4, opaque_depth_bins=2) - fine) <= 1)


def test_vehicles_parked_and_traffic_not_imagery():
    parked = cars_at(world_of([[15.0, 6.0]]), POSE[2])
    imagery = cars_at(world_of([[15.0, -6.0]]), POSE[2])
    w = make_world(cars=parked, imagery=imagery)
    sim = RadarSimulator(w, CLEAN)
    traffic = cars_at(world_of([[-20.0, 0.0]]), POSE[2])
    cfg = sim.config
    ts = np.arange(cfg.azimuths, dtype=np.int64) * 625
    scan = sim.simulate(np.repeat(POSE[None], cfg.azimuths, 0), ts, np.random.default_rng(0), traffic=traffic)

    def seen(v):
        r = np.hypot(*v) - 0.9  # the near face
        return window_peak(scan, r, np.mod(np.arctan2(-v[1], v[0]), 2 * np.pi), dr=1.5, dphi=0.12)

    assert seen([15.0, 6.0]) > 80  # parked on the drive's day
    assert seen([-20.0, 0.0]) > 80  # moving traffic
    assert seen([15.0, -6.0]) < 30  # only in the imagery
    # a car hides most of a pole right behind it
    pole = make_world(poles=poles_at(world_of([[21.0, 6.0 * 21 / 15]]), height=1.0), cars=parked)
    alone = make_world(poles=poles_at(world_of([[21.0, 6.0 * 21 / 15]]), height=1.0))
    phi = np.mod(np.arctan2(-6.0, 15.0), 2 * np.pi)
    hidden = window_peak(static(RadarSimulator(pole, CLEAN)), np.hypot(21, 8.4), phi, dr=0.5, dphi=0.02)
    clear = window_peak(static(RadarSimulator(alone, CLEAN)), np.hypot(21, 8.4), phi, dr=0.5, dphi=0.02)
    assert clear - hidden > 20


def test_motion_distortion_within_a_sweep():
    """Driving forward during the sweep shifts late azimuths' returns: a pole behind the
    vehicle (seen mid-sweep) sits at its mid-sweep range, one ahead (azimuth 0, seen first)
    is seen from the earlier pose, further away."""
    pole_ahead, pole_behind = np.array([30.0, 0.0]), np.array([-30.0, 0.0])
    w = make_world(poles=poles_at(world_of([pole_ahead, pole_behind])))
    cfg = CLEAN
    poses, ts = sweep_poses(POSE, 20.0, 0.0, cfg)  # 5 m during the sweep
    scan = RadarSimulator(w, cfg).simulate(poses, ts, np.random.default_rng(0))
    p = polar_u8(scan)
    ahead = p[0, : int(60 / 0.0432)].argmax() * 0.0432
    behind = p[200, : int(60 / 0.0432)].argmax() * 0.0432
    assert ahead == pytest.approx(30.0 + 20.0 * 0.125, abs=0.3)  # seen 125 ms before mid-sweep
    assert behind == pytest.approx(30.0, abs=0.3)


def test_realism_statistics_in_range(street):
    """The street scene's figures stay within broad bounds of the real Oxford ones (mean 11.6,
    median 6, p99 74, lag-1 range 0.98, azimuth 0.70): a guard against regressions."""
    cfg = RadarConfig()
    sim = RadarSimulator(street, cfg)
    rng = np.random.default_rng(0)
    scans = []
    for mid in (np.array([0.0, -1.75, 0.0]), np.array([1.75, 30.0, np.pi / 2])):
        poses, ts = sweep_poses(mid, 9.0, 0.0, cfg)
        scans.append(np.rint(sim.simulate(poses, ts, rng).power * 255))
    s = scan_statistics(scans)
    print(s)
    assert 5 < s["mean"] < 20 and s["median"] <= 12 and 45 < s["p99"] < 100
    assert s["lag1_range"] > 0.95 and 0.5 < s["lag1_azimuth"] < 0.9
    assert s["tenths"][0] > s["tenths"][-1]


def test_scan_of_a_generated_world():
    from rslpf.sim.world import generate_world

    world = generate_world("urban", 0)
    from rslpf.sim.compare_real import road_poses

    mid = road_poses(world, 1, np.random.default_rng(0))[0]
    poses, ts = sweep_poses(mid, 10.0, 0.0, RadarConfig())
    scan = RadarSimulator(world).simulate(poses, ts, np.random.default_rng(0))
    assert scan.power.max() > 80 / 255


def test_radar_overrides_change_the_physics_not_the_sensor():
    cfg = with_overrides(RadarConfig(), {"gain_db": 70.5, "rays_per_azimuth": 3})
    assert cfg.gain_db == 70.5 and cfg.rays_per_azimuth == 3 and isinstance(cfg.rays_per_azimuth, int)
    assert with_overrides(RadarConfig(), {}) == RadarConfig()
    for bad, words in (({"bins": 10}, "not numeric physics fields"), ({"stochastic": 0}, "not numeric physics"),
                       ({"gain_db": float("nan")}, "must be a finite float"),
                       ({"rays_per_azimuth": 2.5}, "must be a finite int")):  # fmt: skip
        with pytest.raises(ConfigError, match=words):
            with_overrides(RadarConfig(), bad)
    assert parse_setting(" gain_db=70") == ("gain_db", 70.0)
    for text in ("gain_db", "gain=3", "gain_db=x", "gain_db=nan", "range_step_bins=1.5"):
        with pytest.raises(argparse.ArgumentTypeError):
            parse_setting(text)


def test_radar_settings_out_of_their_domain_are_refused():
    for bad, words in (({"range_step_bins": 0}, r"range_step_bins=0 \(in \[1, 64\]\)"),
                       ({"rays_per_azimuth": 1000}, r"rays_per_azimuth=1000 \(in \[1, 16\]\)"),
                       ({"raster_resolution": -1}, r"raster_resolution=-1 \(in \[0.05, 2\]\)"),
                       ({"reference_range": 0}, r"reference_range=0 \(> 0\)"),
                       ({"range_exponent": -0.1}, r"range_exponent=-0.1 \(>= 0\)"),
                       ({"gain_db": "loud"}, "gain_db='loud': not a number")):  # fmt: skip
        with pytest.raises(ConfigError, match=words):
            with_overrides(RadarConfig(), bad)
    assert with_overrides(RadarConfig(), {"streak_db": -60.0, "range_exponent": 0.0}).streak_db == -60.0  # dB: any
    with pytest.raises(ConfigError, match="the sensor's geometry is fixed"):
        check_radar_config(replace(RadarConfig(), bins=100))
    check_radar_config(RadarConfig())
    assert radar_from_settings([("gain_db", 68.0)]) == replace(RadarConfig(), gain_db=68.0)
    with pytest.raises(ConfigError, match="--radar: gain_db given more than once"):
        radar_from_settings([("gain_db", 68.0), ("gain_db", 69.0)])


def test_more_gain_brightens_the_same_scene(street):
    poses, ts = sweep_poses(np.array([0.0, 0.0, 0.0]), 0.0, 0.0, CLEAN)
    base = RadarSimulator(street, CLEAN).simulate(poses, ts, np.random.default_rng(0))
    louder = RadarSimulator(street, with_overrides(CLEAN, {"gain_db": CLEAN.gain_db + 6.0})).simulate(
        poses, ts, np.random.default_rng(0)
    )
    assert louder.power.mean() > base.power.mean() and (louder.power > 60 / 255).sum() > (base.power > 60 / 255).sum()


def test_quantisation_table_matches_the_formula():
    """The level table gives round(19.8 log10 k) / 255 of every count, as computed directly,
    for small and strong counts alike, and NaN or negative counts as the formula does."""
    from rslpf.sim.radar import _quantise

    def direct(counts: np.ndarray) -> np.ndarray:
        level = np.rint(19.8 * np.log10(np.maximum(counts, 1.0)))
        return (np.clip(level, 0, 255) / 255.0).astype(np.float32)

    rng = np.random.default_rng(3)
    small = np.rint(rng.exponential(20.0, (40, 300))).astype(np.float32)
    strong = small.copy()
    strong[::7, ::11] = np.rint(rng.uniform(1 << 20, 10**7.1, strong[::7, ::11].shape)).astype(np.float32)
    odd = small.copy()
    odd[0, :3] = (np.nan, -4.0, 0.0)
    everything = np.arange(1 << 21, dtype=np.float32)
    for counts in (small, strong, odd, everything):
        np.testing.assert_array_equal(_quantise(counts.copy(), 19.8), direct(counts))


def test_pixel_maps_match_remap_coordinate():
    """ScatterWindow.pixel_maps (in blocks) is remap_coordinate of x / res - 0.5 and -y / res - 0.5."""
    from rslpf.geometry import RasterGeoref
    from rslpf.sim.scatter import ScatterWindow, remap_coordinate

    window = ScatterWindow(None, None, RasterGeoref(-812.25, 903.5, 0.25, 2000, 2100))  # type: ignore[arg-type]
    rng = np.random.default_rng(5)
    x = rng.uniform(-810.0, -300.0, (300, 500)).astype(np.float32)
    y = rng.uniform(410.0, 900.0, (300, 500)).astype(np.float32)
    col, row = window.pixel_maps(x, y)
    np.testing.assert_array_equal(col, remap_coordinate(x.astype(np.float64) / 0.25 - 0.5, round(-812.25 / 0.25)))
    np.testing.assert_array_equal(row, remap_coordinate(-y.astype(np.float64) / 0.25 - 0.5, -round(903.5 / 0.25)))
