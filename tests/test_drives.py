"""rslpf.data.drives (names, load_drive, the drive cache) and rslpf.cache (atomic writes).

Most tests swap the world generator, satellite renderer and radar simulator for small fakes
(injected as modules), so they test this layer alone and stay fast; the slow tests at the
end load the built-in drives with the real simulator and print the timings.
"""

from __future__ import annotations

import os
import sys
import time
import types
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from rslpf import cache
from rslpf.data import drives
from rslpf.data.drives import (
    BUILTIN_DRIVES,
    TEST_SEEDS,
    TRAIN_SEEDS,
    VAL_SEEDS,
    list_drives,
    load_drive,
    parse_drive_name,
)
from rslpf.errors import ConfigError, DataFormatError, UnknownDriveError
from rslpf.geometry import RasterGeoref
from rslpf.maps.satellite import SatelliteMap
from rslpf.radar.scan import RadarScan
from rslpf.sim.radar import RadarConfig, check_radar_config, with_overrides

sys.path.insert(0, str(Path(__file__).parent))
from sim_scenes import dual_carriageway, grid_world  # noqa: E402


class FakeSim:
    """Fake world, satellite and radar modules that count their calls."""

    def __init__(self) -> None:
        self.worlds = 0
        self.renders = 0
        self.scans = 0
        self.configs: list = []

    def generate_world(self, kind: str, seed: int, route_length_m: float | None = None):
        self.worlds += 1
        return grid_world(seed=seed) if kind == "urban" else dual_carriageway(length=4000.0)

    def render_satellite(self, world, resolution: float = 0.8665, seed: int = 0) -> SatelliteMap:
        self.renders += 1
        x0, y0, x1, y1 = world.bounds
        res = 4.0  # coarse, to keep the test fast; the georef carries it
        w, h = int((x1 - x0) / res), int((y1 - y0) / res)
        rng = np.random.default_rng(seed)
        img = np.linspace(0, 1, w * h * 3, dtype=np.float32).reshape(h, w, 3)
        img[rng.integers(0, h, 50), rng.integers(0, w, 50)] = rng.random(3).astype(np.float32)
        return SatelliteMap(img, RasterGeoref(x0, y1, res, h, w), source="fake-satellite")

    def radar_module(self) -> types.ModuleType:
        sim = self

        class RadarSimulator:
            def __init__(self, world, config=None) -> None:
                self.world = world
                sim.configs.append(config)

            def simulate(self, poses, timestamps, rng, traffic=None) -> RadarScan:
                sim.scans += 1
                power = rng.random((400, 64)).astype(np.float32)  # not uint8-quantised
                az = np.round(np.arange(400) * 14.0) / 5600 * 2 * np.pi
                return RadarScan(
                    np.asarray(timestamps, np.int64), az, np.ones(400, bool), power, 0.0432, 0.0216, source="fake"
                )

        return types.SimpleNamespace(
            RadarSimulator=RadarSimulator, RadarConfig=RadarConfig, check_radar_config=check_radar_config
        )


@pytest.fixture()
def fake(monkeypatch: pytest.MonkeyPatch, tmp_path: Path) -> FakeSim:
    sim = FakeSim()
    monkeypatch.setenv("RSLPF_CACHE", str(tmp_path / "cache"))
    monkeypatch.setitem(sys.modules, "rslpf.sim.world", types.SimpleNamespace(generate_world=sim.generate_world))
    monkeypatch.setitem(
        sys.modules, "rslpf.sim.satellite", types.SimpleNamespace(render_satellite=sim.render_satellite)
    )
    monkeypatch.setitem(sys.modules, "rslpf.sim.radar", sim.radar_module())
    return sim


# --------------------------------------------------------------------------- names


class TestNames:
    def test_builtins_and_patterns(self) -> None:
        assert set(list_drives()) == {"robotcar_01", "highway_01"}
        assert parse_drive_name("robotcar_01").kind == "urban"
        assert parse_drive_name("highway_01").kind == "highway"
        spec = parse_drive_name("urban:17:600")
        assert (spec.kind, spec.seed, spec.length_m, spec.name) == ("urban", 17, 600.0, "urban:17:600")
        assert parse_drive_name("highway:3", length_m=900).name == "highway:3:900"
        assert parse_drive_name("urban:5").length_m is None
        assert parse_drive_name("urban:5:12000").name == "urban:5:12000"
        assert parse_drive_name("urban:5:650.5").name == "urban:5:650.5"

    @pytest.mark.parametrize(
        "name", ["nonsense", "urban", "urban:x", "urban:1:2:3", "forest:3", "urban:-1", "highway:2:-5", "robotcar_99"]
    )
    def test_unknown_names(self, name: str) -> None:
        with pytest.raises(UnknownDriveError) as info:
            load_drive(name)
        msg = str(info.value)
        assert "\n" not in msg and "robotcar_01" in msg and "highway:SEED" in msg

    def test_missing_and_unrecognised_folders(self, tmp_path: Path) -> None:
        with pytest.raises(UnknownDriveError, match="no such folder"):
            load_drive(tmp_path / "absent")
        with pytest.raises(UnknownDriveError, match="applanix"):
            load_drive(tmp_path)

    def test_conflicting_lengths(self) -> None:
        with pytest.raises(ConfigError, match="fixed length"):
            parse_drive_name("robotcar_01", length_m=500)
        with pytest.raises(ConfigError):
            parse_drive_name("urban:3:600", length_m=700)

    def test_seed_ranges_are_disjoint(self) -> None:
        sets = [set(TEST_SEEDS), set(TRAIN_SEEDS), set(VAL_SEEDS)]
        assert all(not (a & b) for i, a in enumerate(sets) for b in sets[i + 1 :])
        assert all(spec.seed in TEST_SEEDS for spec in BUILTIN_DRIVES.values())


# --------------------------------------------------------------------------- cache basics


class TestCacheFiles:
    def test_root_from_environment(self, monkeypatch: pytest.MonkeyPatch, tmp_path: Path) -> None:
        monkeypatch.setenv("RSLPF_CACHE", str(tmp_path / "a"))
        monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path / "x"))
        assert cache.cache_root() == tmp_path / "a"
        monkeypatch.delenv("RSLPF_CACHE")
        assert cache.cache_root() == tmp_path / "x" / "rslpf"
        monkeypatch.delenv("XDG_CACHE_HOME")
        assert cache.cache_root() == Path.home() / ".cache" / "rslpf"

    def test_error_mid_write_leaves_no_file(self, tmp_path: Path) -> None:
        target = tmp_path / "sub" / "arrays.npz"
        with pytest.raises(RuntimeError), cache.atomic_open(target) as f:
            f.write(b"half of the data")
            raise RuntimeError("disk on fire")
        assert not target.exists()
        assert list(target.parent.iterdir()) == []  # no temporary left behind

    def test_interrupt_keeps_the_previous_version(self, tmp_path: Path) -> None:
        target = tmp_path / "meta.json"
        cache.write_json(target, {"v": 1})
        with pytest.raises(KeyboardInterrupt), cache.atomic_open(target, "w") as f:
            f.write('{"v": 2')
            raise KeyboardInterrupt
        assert cache.read_json(target) == {"v": 1}
        assert [p.name for p in tmp_path.iterdir()] == ["meta.json"]

    def test_failed_encoder_leaves_nothing(self, tmp_path: Path) -> None:
        with pytest.raises(DataFormatError):
            cache.write_png(tmp_path / "x.png", np.zeros((4, 4), np.float32))
        assert list(tmp_path.iterdir()) == []

    def test_round_trips(self, tmp_path: Path) -> None:
        arrays = {"a": np.arange(5, dtype=np.int64), "b": np.random.default_rng(0).random((3, 3))}
        cache.write_npz(tmp_path / "z.npz", **arrays)
        back = cache.read_npz(tmp_path / "z.npz")
        for k, v in arrays.items():
            np.testing.assert_array_equal(back[k], v)
            assert back[k].dtype == v.dtype
        rgb = np.random.default_rng(1).integers(0, 256, (6, 7, 3), dtype=np.uint8)
        cache.write_png(tmp_path / "i.png", rgb)
        np.testing.assert_array_equal(cache.read_png(tmp_path / "i.png"), rgb)
        (tmp_path / "bad.npz").write_bytes(b"not a zip")
        with pytest.raises(DataFormatError, match="bad.npz"):
            cache.read_npz(tmp_path / "bad.npz")


# --------------------------------------------------------------------------- load_drive


class TestLoadSimulated:
    def test_cache_round_trip_is_identical(self, fake: FakeSim) -> None:
        first = load_drive("urban:4:600")
        assert (fake.worlds, fake.renders) == (1, 1)
        folder = Path(first.meta["cache_dir"])
        assert {"arrays.npz", "satellite.png", "satellite.json", "meta.json"} <= {p.name for p in folder.iterdir()}
        second = load_drive("urban:4", length_m=600)
        assert (fake.worlds, fake.renders) == (1, 1)  # nothing regenerated
        assert second.name == first.name == "urban:4:600"
        for k in ("timestamps", "poses", "gnss", "gnss_sigma", "odometry"):
            np.testing.assert_array_equal(getattr(first, k), getattr(second, k))
        np.testing.assert_array_equal(first.satellite.image, second.satellite.image)
        assert first.satellite.georef == second.satellite.georef
        assert first.length_m >= 600 and first.meta["kind"] == "urban"
        assert first.meta["seed"] == 4 and "sim_version" in first.meta

    def test_scans_lazy_deterministic_and_quantised(self, fake: FakeSim) -> None:
        first = load_drive("urban:4:600")
        assert fake.scans == 0
        a = first.scan(7)
        np.testing.assert_array_equal(a.power * 255, np.round(a.power * 255))
        assert a.mid_time_us == first.timestamps[7]
        second = load_drive("urban:4:600")  # from the cache: re-simulates the trajectory
        second.scan(2)
        b = second.scan(7)
        np.testing.assert_array_equal(a.power, b.power)
        np.testing.assert_array_equal(a.azimuths, b.azimuths)

    def test_scan_png_cache(self, fake: FakeSim) -> None:
        d = load_drive("urban:4:600", cache_scans=True)
        a = d.scan(5)
        n = fake.scans
        again = load_drive("urban:4:600", cache_scans=True).scan(5)
        assert fake.scans == n  # read back, not simulated
        for field in ("power", "azimuths", "timestamps", "valid"):
            np.testing.assert_array_equal(getattr(a, field), getattr(again, field))
        assert a.source == again.source
        pngs = list((Path(d.meta["cache_dir"]) / "scans").glob("*.png"))
        assert [p.name for p in pngs] == ["000005.png"]

    def test_scan_cache_budget(self, fake: FakeSim) -> None:
        d = load_drive("urban:4:600", cache_scans=True, scan_cache_mb=0.02)
        for i in range(4):
            d.scan(i)
        pngs = sorted(p.name for p in (Path(d.meta["cache_dir"]) / "scans").glob("*.png"))
        assert 1 <= len(pngs) < 4  # one PNG of this fake scan is ~26 kB

    def test_no_cache_writes_nothing(self, fake: FakeSim) -> None:
        d = load_drive("urban:4:600", cache=False, satellite=False)
        assert d.satellite is None and fake.renders == 0
        assert not cache.cache_root().exists()

    def test_given_satellite_is_used(self, fake: FakeSim) -> None:
        g = RasterGeoref(0.0, 10.0, 1.0, 10, 10)
        sat = SatelliteMap(np.zeros((10, 10, 3), np.float32), g, source="mine")
        d = load_drive("urban:4:600", satellite=sat, cache=False)
        assert d.satellite is sat and fake.renders == 0

    def test_satellite_from_a_file(self, fake: FakeSim, shared_data: Path) -> None:
        tif = shared_data / "aerial" / "rotterdam_pan1.tif"
        d = load_drive("urban:4:600", satellite=str(tif), cache=False)
        assert fake.renders == 0 and d.satellite is not None
        assert "rotterdam" in d.satellite.source

    def test_corrupt_cache_is_regenerated(self, fake: FakeSim) -> None:
        first = load_drive("urban:4:600")
        arrays = Path(first.meta["cache_dir"]) / "arrays.npz"
        arrays.write_bytes(arrays.read_bytes()[:100])
        second = load_drive("urban:4:600")
        np.testing.assert_array_equal(first.poses, second.poses)
        assert fake.worlds == 2
        assert cache.read_npz(arrays)["poses"].shape == first.poses.shape

    def test_key_separates_versions_and_lengths(self, fake: FakeSim, monkeypatch: pytest.MonkeyPatch) -> None:
        a = drives.drive_cache_dir(parse_drive_name("urban:4:600"))
        b = drives.drive_cache_dir(parse_drive_name("urban:4:700"))
        c = drives.drive_cache_dir(parse_drive_name("urban:5:600"))
        monkeypatch.setattr("rslpf.sim.SIM_VERSION", "9.9.9")
        d = drives.drive_cache_dir(parse_drive_name("urban:4:600"))
        assert len({a, b, c, d}) == 4

    def test_highway_drive(self, fake: FakeSim) -> None:
        d = load_drive("highway:2:1500", satellite=False)
        assert d.meta["kind"] == "highway" and d.length_m >= 1500
        assert not d.meta["closed_loop"]

    def test_unexpected_keyword(self, fake: FakeSim) -> None:
        with pytest.raises(ConfigError, match="unexpected"):
            load_drive("urban:4:600", colour="blue")

    def test_other_radar_physics(self, fake: FakeSim) -> None:
        own = load_drive("urban:4:600", cache_scans=True)
        own.scan(2)
        assert fake.configs == [None] and "radar_settings" not in own.meta
        louder = with_overrides(RadarConfig(), {"gain_db": 70.0})
        d = load_drive("urban:4:600", cache_scans=True, radar=louder)
        d.scan(2)
        assert fake.configs[-1] == louder and d.meta["radar_settings"] == {"gain_db": 70.0}
        assert d.meta["sim_version"].startswith(own.meta["sim_version"] + "+radar-")
        folders = sorted(p.name for p in Path(d.meta["cache_dir"]).iterdir() if p.name.startswith("scans"))
        assert folders == ["scans", "scans-" + d.meta["sim_version"].split("+")[1]]  # scans kept apart
        assert load_drive("urban:4:600", radar=RadarConfig()).meta["sim_version"] == own.meta["sim_version"]
        with pytest.raises(ConfigError, match="radar= takes a rslpf.sim.radar.RadarConfig"):
            load_drive("urban:4:600", radar={"gain_db": 70.0})
        with pytest.raises(ConfigError, match="bins=100 .the sensor's geometry is fixed"):
            load_drive("urban:4:600", radar=replace(RadarConfig(), bins=100))
        with pytest.raises(ConfigError, match="range_step_bins=0"):
            load_drive("urban:4:600", radar=replace(RadarConfig(), range_step_bins=0))
        same = load_drive("urban:4:600", radar=replace(RadarConfig(), gain_db=70))  # an int: the same setting
        assert same.meta["sim_version"] == d.meta["sim_version"]


class TestFolders:
    @pytest.mark.parametrize(
        "layout, module, func",
        [
            ("gt/radar_odometry.csv", "rslpf.data.oxford", "load_oxford_drive"),
            ("gps/gps.csv", "rslpf.data.oxford", "load_oxford_drive"),
            ("applanix/radar_poses.csv", "rslpf.data.boreas", "load_boreas_drive"),
        ],
    )
    def test_dispatch_by_content(
        self, tmp_path: Path, monkeypatch: pytest.MonkeyPatch, layout: str, module: str, func: str
    ) -> None:
        calls = []
        monkeypatch.setitem(
            sys.modules,
            module,
            types.SimpleNamespace(
                **{func: lambda folder, satellite=None, **kw: calls.append((folder, satellite, kw)) or "loaded"}
            ),
        )
        (tmp_path / layout).parent.mkdir(parents=True)
        (tmp_path / layout).write_text("")
        assert load_drive(tmp_path, satellite="map.tif", frames=3) == "loaded"
        assert calls == [(tmp_path, "map.tif", {"frames": 3})]

    def test_real_oxford_folder(self, shared_data: Path) -> None:
        d = load_drive(shared_data / "oxford_radar_tiny")
        assert len(d) >= 2


# --------------------------------------------------------------------------- built-ins (slow)


@pytest.mark.slow
@pytest.mark.parametrize("name, min_length, closed", [("robotcar_01", 2500.0, True), ("highway_01", 5000.0, False)])
def test_builtin_drives_report(
    name: str, min_length: float, closed: bool, tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    """Lengths of the built-ins, and (printed with -s) generation, cache and scan timings."""
    monkeypatch.setenv("RSLPF_CACHE", str(tmp_path))
    t0 = time.perf_counter()
    d = load_drive(name)
    t_gen = time.perf_counter() - t0
    t0 = time.perf_counter()
    again = load_drive(name)
    t_load = time.perf_counter() - t0
    np.testing.assert_array_equal(d.poses, again.poses)
    assert d.length_m >= min_length and bool(d.meta["closed_loop"]) == closed
    t0 = time.perf_counter()
    d.scan(0)
    t_first = time.perf_counter() - t0
    t0 = time.perf_counter()
    for i in (10, 20, 30):
        d.scan(i)
    t_scan = (time.perf_counter() - t0) / 3
    size = sum(p.stat().st_size for p in Path(d.meta["cache_dir"]).rglob("*") if p.is_file())
    print(
        f"\n{name}: {d.length_m:.0f} m, {len(d)} frames, {d.duration_s:.0f} s; generate "
        f"{t_gen:.1f} s (simulate {d.meta.get('simulate_s', float('nan')):.1f} s, satellite "
        f"{d.meta.get('render_satellite_s', float('nan')):.1f} s), load from cache "
        f"{t_load * 1e3:.0f} ms, cache {size / 1e6:.1f} MB; first scan {t_first:.2f} s, then "
        f"{t_scan * 1e3:.0f} ms per scan; GNSS outages {d.meta['gnss_outage_share']:.1%}, "
        f"multipath {d.meta['gnss_multipath_share']:.1%}"
    )
    assert os.path.isdir(d.meta["cache_dir"])
