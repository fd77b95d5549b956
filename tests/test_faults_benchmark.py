"""benchmarks/faults.py: its figures (ROC AUC, recovery time) on hand-checked numbers, the
injected faults land where they should, the wrong-place map keeps the right georeferencing, and
--help runs. (The benchmark itself runs for minutes; docs/faults.md has its table.)"""

from __future__ import annotations

import math
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from rslpf.data.drive import Drive
from rslpf.geometry import RasterGeoref
from rslpf.maps.satellite import SatelliteMap

BENCHMARKS = Path(__file__).resolve().parents[1] / "benchmarks"
sys.path.insert(0, str(BENCHMARKS))

import faults  # noqa: E402


def straight_drive(frames: int = 300) -> Drive:
    """10 m/s east, GNSS = truth (sigma 2 m), exact odometry, 4 Hz."""
    x = np.arange(frames) * 2.5
    poses = np.column_stack([x, np.zeros(frames), np.zeros(frames)])
    odometry = np.column_stack([np.r_[0.0, np.full(frames - 1, 2.5)], np.zeros(frames), np.zeros(frames)])
    return Drive(
        name="straight",
        timestamps=np.arange(frames, dtype=np.int64) * 250_000,
        poses=poses,
        gnss=poses[:, :2].copy(),
        gnss_sigma=np.full(frames, 2.0),
        odometry=odometry,
        satellite=None,
    )


class TestRocAuc:
    def test_hand_checked(self) -> None:
        assert faults.roc_auc(np.array([3.0, 4.0]), np.array([1.0, 2.0])) == 1.0
        assert faults.roc_auc(np.array([1.0, 2.0]), np.array([3.0, 4.0])) == 0.0
        # pairs (pos, neg): (2,1) win, (2,3) loss, (4,1) win, (4,3) win -> 3/4
        assert faults.roc_auc(np.array([2.0, 4.0]), np.array([1.0, 3.0])) == 0.75

    def test_ties_count_half_and_nan_is_dropped(self) -> None:
        assert faults.roc_auc(np.array([1.0, 1.0]), np.array([1.0])) == 0.5
        assert faults.roc_auc(np.array([2.0, np.nan]), np.array([1.0, 2.0])) == 0.75
        assert math.isnan(faults.roc_auc(np.array([np.nan]), np.array([1.0])))

    def test_matches_the_pairwise_definition(self) -> None:
        rng = np.random.default_rng(0)
        pos, neg = rng.integers(0, 5, 40).astype(float), rng.integers(0, 5, 30).astype(float)
        pairs = (pos[:, None] > neg[None, :]).mean() + 0.5 * (pos[:, None] == neg[None, :]).mean()
        assert faults.roc_auc(pos, neg) == pytest.approx(pairs)


class TestRecovery:
    times = np.arange(200) * 0.25
    window = (times >= 10.0) & (times < 20.0)

    def test_already_within_the_bound_is_zero(self) -> None:
        e = np.ones(200)
        assert faults.recovery_s(e, self.times, self.window, 1.0) == 0.0

    def test_recovers_after_the_bound_holds_for_five_seconds(self) -> None:
        e = np.ones(200)
        e[self.times >= 20.0] = 9.0
        e[self.times >= 23.0] = 4.0
        e[(self.times >= 25.0) & (self.times < 26.0)] = 9.0  # a relapse: not yet recovered
        assert faults.recovery_s(e, self.times, self.window, 1.0) == pytest.approx(6.0)

    def test_the_bound_is_twice_the_reference_at_least_five_metres(self) -> None:
        e = np.full(200, 7.0)
        assert faults.recovery_s(e, self.times, self.window, 4.0) == 0.0  # bound 8 m
        assert faults.recovery_s(e, self.times, self.window, 1.0) == math.inf  # bound 5 m

    def test_no_after_window(self) -> None:
        assert faults.recovery_s(np.ones(200), self.times, np.ones(200, bool), 1.0) is None


class TestInject:
    def test_each_fault_lands_in_its_window(self) -> None:
        drive = straight_drive()
        t = faults.frame_times(drive)
        by_kind = {f.kind + ("_whole" if math.isinf(f.duration_s) else ""): f for f in faults.FAULTS}
        outage = faults.inject(drive, by_kind["gnss_outage"], True, 0)
        assert np.isnan(outage.drive.gnss[(t >= 10) & (t < 70)]).all() and np.isfinite(outage.drive.gnss[t < 10]).all()
        jump = faults.inject(drive, by_kind["gnss_jump"], True, 0)
        moved = np.hypot(*(jump.drive.gnss - drive.gnss).T)
        np.testing.assert_allclose(moved[(t >= 20) & (t < 25)], 30.0)
        assert (moved[(t < 20) | (t >= 25)] == 0).all() and (jump.drive.gnss_sigma == 2.0).all()
        spike = faults.inject(drive, by_kind["odometry_spike"], True, 0)
        assert np.flatnonzero(spike.drive.odometry[:, 0] != drive.odometry[:, 0]).tolist() == [80]
        dropped = faults.inject(drive, by_kind["dropped"], True, 0)
        assert dropped.dropped.sum() == 24 and dropped.window[dropped.dropped].all()
        blank = faults.inject(drive, by_kind["blank"], True, 0)
        assert blank.blank.sum() == 20 and blank.blank[80:100].all()
        wrong = faults.inject(drive, by_kind["wrong_map_whole"], True, 0)
        assert wrong.wrong_map.all() and wrong.window.all()
        assert np.allclose(wrong.drive.gnss, drive.gnss) and wrong.drive.gnss is not drive.gnss

    def test_gnss_off_keeps_the_first_ten_seconds(self) -> None:
        drive = straight_drive()
        off = faults.inject(drive, faults.FAULTS[0], False, 0)
        t = faults.frame_times(drive)
        assert np.isfinite(off.drive.gnss[t < 10]).all() and np.isnan(off.drive.gnss_sigma[t >= 10]).all()

    def test_runs_skip_the_gnss_faults_without_gnss(self) -> None:
        args = faults._parser().parse_args(["--gnss", "off"])
        assert [f.kind for f, on in faults.runs_of(args)] == [
            "none",
            "odometry_spike",
            "dropped",
            "blank",
            "wrong_map",
            "wrong_map",
        ]


def test_wrong_place_map_keeps_the_georeferencing() -> None:
    right = SatelliteMap(
        np.zeros((40, 50, 3), np.float32), RasterGeoref(0.0, 40.0, 1.0, 40, 50), source="right", meta={"k": 1}
    )
    other = SatelliteMap(np.ones((30, 60, 3), np.float32), RasterGeoref(5.0, 30.0, 0.5, 30, 60), source="other")
    wrong = faults.wrong_place_map(right, other)
    assert wrong.image.shape == right.image.shape and (wrong.image == 1.0).all()
    assert wrong.georef == right.georef and wrong.meta == right.meta and wrong.meta is not right.meta


def test_help_runs_as_a_script() -> None:
    out = subprocess.run(
        [sys.executable, str(BENCHMARKS / "faults.py"), "--help"], capture_output=True, text=True, timeout=120
    )
    assert out.returncode == 0, out.stderr
    assert "--reuse-m" in out.stdout and "--gnss" in out.stdout


def test_bad_options_are_one_line() -> None:
    assert faults.main(["--frames", "10"]) == 2
    assert faults.main(["--reuse-m", "-1"]) == 2


class TestMapTrust:
    """The table's trust columns: untrusted shares and confident claims on a wrong map."""

    def _trace(self, n: int, quality: float, sigma: float = 1.0) -> faults.Trace:
        return faults.Trace(
            e_filter=np.full(n, 10.0),
            e_smoother=np.full(n, 10.0),
            quality=np.full(n, quality),
            lost=np.zeros(n, bool),
            injected=np.zeros(n, np.int64),
            sigma_xy=np.full(n, sigma),
            map_quality=np.full(n, quality),
        )

    def test_converged_on_an_untrusted_map_is_not_confident(self) -> None:
        fault = next(f for f in faults.FAULTS if f.name == "wrong map, whole drive")
        times = np.arange(40) * faults.FRAME_S
        row = faults.summarise(self._trace(40, 0.1), fault, times, None, trust_quality=0.3)
        assert row["claims_converged"] == 1.0 and row["claims_converged_and_wrong"] == 1.0
        assert row["claims_confident"] == 0.0 and row["untrusted_in"] == 1.0
        trusted = faults.summarise(self._trace(40, 0.5), fault, times, None, trust_quality=0.3)
        assert trusted["claims_confident"] == 1.0 and trusted["untrusted_in"] == 0.0
        assert "| 100% / - |" in faults.table([{**row, "gnss": "on"}])


class TestQualityGate:
    def test_threshold_leaves_the_allowed_share_below_it(self) -> None:
        import quality_gate

        right = np.linspace(0.0, 1.0, 101)  # 0.00, 0.01, ..., 1.00
        assert quality_gate.choose_threshold(right, 0.05) == pytest.approx(0.05)
        assert quality_gate.choose_threshold(np.array([np.nan, 0.9, 0.8]), 0.0) == pytest.approx(0.8)

    def test_no_frames_is_one_error(self) -> None:
        import quality_gate

        from rslpf.errors import ConfigError

        with pytest.raises(ConfigError, match="no right-map frames"):
            quality_gate.choose_threshold(np.array([np.nan]), 0.05)
        with pytest.raises(ConfigError, match="lowest threshold 0.01 leaves 1.0% .* more than --false-alarms 0"):
            quality_gate.choose_threshold(np.linspace(0.0, 1.0, 101), 0.0)

    def test_suite_traces_by_kind_after_the_settling_time(self, tmp_path) -> None:
        import json

        import quality_gate

        from rslpf.errors import ConfigError

        q = [None] * 5 + [0.2] * 35 + [0.9] * 10  # the first 40 frames (10 s at 4 Hz) left out
        worlds = [{"drive": "urban:2010:1200", "map_quality": q}, {"drive": "highway:2016:3000", "map_quality": q}]
        path = tmp_path / "suite.json"
        path.write_text(json.dumps({"worlds": worlds}))
        traces = quality_gate.suite_traces(path)
        assert sorted(traces) == ["highway", "urban"] and np.all(traces["urban"][0] == 0.9)
        path.write_text(json.dumps({"worlds": [{"drive": "urban:2010:1200"}]}))
        with pytest.raises(ConfigError, match="has no per-frame map quality"):
            quality_gate.suite_traces(path)


class TestWorldsSuite:
    def test_suites_are_disjoint_from_training_and_named_seeds(self) -> None:
        import worlds

        from rslpf.data.drives import TEST_SEEDS, TRAIN_SEEDS, VAL_SEEDS

        test = [s for seeds in worlds.SUITES["test"].values() for s in seeds]
        val = [s for seeds in worlds.SUITES["validation"].values() for s in seeds]
        assert all(s in TEST_SEEDS for s in test) and all(s in VAL_SEEDS for s in val)
        assert not set(test) & ({0, 1, 777} | set(TRAIN_SEEDS)) and len(set(test)) == len(test) == 10
        names = worlds.world_names("test", 1200, 3000)
        assert names[0] == "urban:421:1200" and names[-1] == "highway:487:3000"

    def test_summary_means_spreads_and_shares(self) -> None:
        import worlds

        def record(name: str, pf: float, gnss: float, untrusted: float, frames: int) -> dict:
            methods = {m: {"e_xy_mean": 2.0} for m in worlds.METHODS}
            methods["particle_filter"] = {"e_xy_mean": pf}
            methods["gnss"] = {"e_xy_mean": gnss}
            final = {"map_untrusted_share": untrusted, "map_trusted": untrusted < 0.5}
            return {"drive": name, "methods": methods, "frames": frames, "filter_final": final}

        records = [record("urban:1:1", 1.0, 2.0, 0.0, 300), record("urban:2:1", 3.0, 2.0, 0.6, 100)]
        summary = worlds.summarise_suite(records)
        assert set(summary) == {"urban"}
        urban = summary["urban"]
        assert urban["worlds"] == 2 and urban["particle_filter"]["mean"] == pytest.approx(2.0)
        assert urban["particle_filter"]["std"] == pytest.approx(np.sqrt(2.0))
        assert urban["filter_below_gnss"] == 0.5 and urban["smoother_below_gnss"] == 0.0
        assert urban["map_untrusted_share"] == pytest.approx(0.15) and urban["map_untrusted_at_end"] == 0.5
        assert "trust_quality_for_5pct" not in urban  # records without per-frame traces
        for r, trace in zip(records, ([None] + [0.5] * 19, [0.05] + [0.9] * 19), strict=True):
            r["map_quality"] = trace
        # 39 frames with a quality: only the 0.05 lies below 0.5 (2.6%); below 0.51 lie 20 (51%)
        assert worlds.summarise_suite(records)["urban"]["trust_quality_for_5pct"] == pytest.approx(0.5)

    def test_parallel_suite_reads_each_world_in_order(self, tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
        import json

        import worlds

        monkeypatch.setenv("RSLPF_CACHE", str(tmp_path))
        names = ["urban:1:1", "highway:2:1", "urban:3:1"]
        for i, name in enumerate(names):
            path = worlds.world_cache_path(name, 10, 0, "sha", {})
            path.parent.mkdir(parents=True, exist_ok=True)
            path.write_text(json.dumps({"drive": name, "index": i}))
        records = worlds.suite_records(names, 10, 0, "sha", jobs=2, threads=1)
        assert [r["drive"] for r in records] == names and [r["index"] for r in records] == [0, 1, 2]

    def test_settings_parse_reach_the_run_and_key_the_cache(
        self, tmp_path: Path, monkeypatch: pytest.MonkeyPatch
    ) -> None:
        import argparse
        import json

        import worlds

        assert worlds.setting_argument("likelihood_exponent=0.7") == ("likelihood_exponent", 0.7)
        for bad in ("likelihood_exponent", "particles=5", "gnss_exponent=nan"):
            with pytest.raises(argparse.ArgumentTypeError):
                worlds.setting_argument(bad)
        monkeypatch.setenv("RSLPF_CACHE", str(tmp_path))
        seen: list[dict] = []

        def fake_run(name: str, particles: int, seed: int, settings: dict | None = None) -> dict:
            seen.append(dict(settings or {}))
            return {"drive": name, "seconds": 1.0}

        monkeypatch.setattr(worlds, "run_world", fake_run)  # the cache key has run_world's source
        plain = worlds.world_cache_path("urban:1:1", 10, 0, "sha", {})
        tempered = worlds.world_cache_path("urban:1:1", 10, 0, "sha", {"likelihood_exponent": 0.7})
        assert plain != tempered
        worlds.suite_records(["urban:1:1"], 10, 0, "sha", jobs=1, threads=1, settings={"likelihood_exponent": 0.7})
        assert seen == [{"likelihood_exponent": 0.7}] and json.loads(tempered.read_text())["drive"] == "urban:1:1"
        assert not plain.exists()

    def test_run_config_takes_every_setting(self) -> None:
        import dataclasses

        import worlds

        from rslpf.run import RunConfig

        fields = {f.name for f in dataclasses.fields(RunConfig)}
        assert set(worlds.SETTINGS) <= fields

    def test_parallel_suite_raises_a_failing_world_error(self, tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
        import worlds

        from rslpf.errors import RslpfError

        monkeypatch.setenv("RSLPF_CACHE", str(tmp_path))
        with pytest.raises(RslpfError, match="nowhere"):
            worlds.suite_records(["nowhere:1:1", "nowhere:2:1"], 10, 0, "sha", jobs=2, threads=1)

    def test_mean_offset_is_the_constant_part_of_the_error(self) -> None:
        import worlds

        truth = np.column_stack([np.arange(5.0), np.zeros(5), np.zeros(5)])
        track = truth + [2.0, -1.0, 0.0]
        track[1] += [10.0, 0.0, 0.0]
        track[3, :2] = np.nan  # a frame without an estimate
        assert worlds.mean_offset(track, truth) == pytest.approx([4.5, -1.0])
        assert worlds.mean_offset(np.full((5, 2), np.nan), truth) is None
