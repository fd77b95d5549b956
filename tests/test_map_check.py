"""rslpf.evaluation.map_check: decoys on a ring, the rank test's figures, and the CLI's check."""

from __future__ import annotations

import json

import numpy as np
import pytest
import torch
from tiny_net import TINY

from rslpf.errors import ConfigError
from rslpf.evaluation.map_check import ALPHA, MIN_RANK, decoy_offsets, decoy_qualities, rank_test


class TestDecoyOffsets:
    def test_a_ring_of_the_radius_first_due_east(self) -> None:
        offsets = decoy_offsets(8, 250.0)
        assert offsets.shape == (8, 2)
        np.testing.assert_allclose(np.hypot(*offsets.T), 250.0)
        np.testing.assert_allclose(offsets[0], [250.0, 0.0], atol=1e-9)
        np.testing.assert_allclose(offsets[2], [0.0, 250.0], atol=1e-9)

    @pytest.mark.parametrize("count, radius", [(0, 250.0), (4, 0.0), (4, float("nan"))])
    def test_bad_arguments_are_refused(self, count: int, radius: float) -> None:
        with pytest.raises(ConfigError, match="decoy_offsets"):
            decoy_offsets(count, radius)


class TestRankTest:
    def test_a_map_that_beats_every_decoy_is_confirmed(self) -> None:
        scans = np.repeat(np.arange(11), 2)
        decoys = np.full((22, 8), 0.3)
        result = rank_test(np.full(22, 0.9), decoys, scans)
        assert result["rank_mean"] == 1.0 and result["scan_ranks"] == [1.0] * 11
        assert result["p_value"] == pytest.approx(0.5**11) and result["confirmed"]
        assert result["quality_map"] == pytest.approx(0.9) and result["quality_decoys"] == pytest.approx(0.3)

    def test_a_map_like_its_decoys_is_not(self) -> None:
        rng = np.random.default_rng(3)
        q = rng.uniform(size=(220, 9))  # the map as given is one more decoy
        result = rank_test(q[:, 0], q[:, 1:], np.repeat(np.arange(11), 20))
        assert 0.35 < result["rank_mean"] < 0.65 and result["p_value"] > ALPHA and not result["confirmed"]

    def test_ties_count_half_and_missing_decoys_are_left_out(self) -> None:
        decoys = np.array([[0.5, 0.2, np.nan, 0.9], [np.nan] * 4])
        result = rank_test(np.array([0.5, 0.7]), decoys, np.array([0, 1]))
        # trial 0: 0.2 below, 0.5 tied, 0.9 above, one decoy off the map: (1 + 0.5) / 3
        assert result["trials"] == 1 and result["scans"] == 1 and result["decoys_used"] == 3.0
        assert result["rank_mean"] == pytest.approx(0.5)
        assert result["p_value"] == 1.0 and not result["confirmed"]  # at chance: no evidence

    def test_a_small_but_consistent_edge_is_not_enough(self) -> None:
        # every scan at rank 0.625 (5 of 8 decoys beaten): significant, but below MIN_RANK
        decoys = np.tile(np.r_[np.zeros(5), np.ones(3)], (11, 1))
        result = rank_test(np.full(11, 0.5), decoys, np.arange(11))
        assert result["rank_mean"] == pytest.approx(0.625) and result["p_value"] < ALPHA
        assert result["min_rank"] == MIN_RANK and not result["confirmed"]

    def test_too_few_scans_cannot_confirm(self) -> None:
        result = rank_test(np.ones(6), np.zeros((6, 8)), np.arange(6))
        assert result["p_value"] == pytest.approx(0.5**6) and not result["confirmed"]

    def test_shapes_are_checked(self) -> None:
        with pytest.raises(ConfigError, match="rank_test"):
            rank_test(np.ones(3), np.ones((4, 2)), np.arange(3))


class _FakeMap:
    def __init__(self, shift: tuple[float, float] = (0.0, 0.0)) -> None:
        self.shift = shift

    def shifted(self, dx: float, dy: float) -> _FakeMap:
        return _FakeMap((self.shift[0] + dx, self.shift[1] + dy))


class _Quality:
    def __init__(self, value: float) -> None:
        self.value = value

    def quality(self) -> float:
        return self.value


def test_decoy_qualities_reads_each_scan_once_and_keeps_off_map_decoys_out() -> None:
    from rslpf.errors import OutsideMapError

    class Drive:
        name = "fake"
        satellite = _FakeMap()
        reads: list[int] = []
        poses = np.zeros((10, 3))
        timestamps = np.arange(10.0) * 250_000  # microseconds, 4 Hz
        odometry = np.zeros((10, 3))

        def __len__(self) -> int:
            return 10

        def scan(self, i: int) -> int:
            self.reads.append(i)
            return i

    class Sensor:
        def measure_batch(self, scans, decoy, priors, vels):
            if decoy.shift[0] < -1:
                raise OutsideMapError("off the map")
            return [_Quality(0.1 * s + decoy.shift[1] / 1000) for s in scans]

        def measure(self, scan, decoy, prior, vel):
            if decoy.shift[0] < -1 and scan == 2:
                raise OutsideMapError("off the map")
            return _Quality(0.5)

    drive = Drive()
    frames = np.array([2, 2, 4])
    offsets = np.array([[100.0, 0.0], [-100.0, 0.0], [0.0, 100.0]])
    q, ms = decoy_qualities(drive, Sensor(), frames, np.zeros((3, 3)), offsets, batch_size=2)
    assert drive.reads == [2, 4] and ms >= 0
    np.testing.assert_allclose(q[:, 0], [0.2, 0.2, 0.4])
    assert np.isnan(q[0, 1]) and np.isnan(q[1, 1]) and q[2, 1] == 0.5  # frame 4 measured alone
    np.testing.assert_allclose(q[:, 2], [0.3, 0.3, 0.5])


def test_cli_writes_the_map_check(tmp_path, monkeypatch) -> None:
    from rslpf.evaluate import main
    from rslpf.maps.osm import OSM_CHANNELS
    from rslpf.net.checkpoint import export_weights
    from rslpf.net.rslnet import RSLNet

    monkeypatch.setenv("RSLPF_CACHE", str(tmp_path / "cache"))
    torch.manual_seed(0)
    weights = tmp_path / "osm.pt"
    export_weights(
        RSLNet(TINY.replace(satellite_channels=6, map_kind="osm", map_channels=OSM_CHANNELS)),
        weights,
        {"name": "tiny-osm"},
    )
    args = ["--drive", "urban:3:300", "--map", "osm", "--frames", "2", "--every", "5", "--priors-per-frame", "2"]
    args += ["--figures", "0", "--no-classical", "--weights", str(weights), "--map-check", "3"]
    assert main([*args, "--map-check-radius", "120", "--out", str(tmp_path / "e")]) == 0
    check = json.loads((tmp_path / "e" / "metrics.json").read_text())["map_check"]
    assert check["decoys"] == 3 and check["radius_m"] == 120.0 and len(check["offsets_m"]) == 3
    assert check["scans"] == 2 and not check["confirmed"]  # two scans can never reach p < 0.01
    assert 0.0 <= check["rank_mean"] <= 1.0 and check["ms_per_localisation"] > 0


def test_the_benchmark_runs_right_and_wrong_maps_and_counts_verdicts(tmp_path, monkeypatch, capsys) -> None:
    import sys
    from pathlib import Path

    sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "benchmarks"))
    import map_check

    calls: list[list[str]] = []

    def fake_run(argv: list[str]) -> dict:
        calls.append(argv)
        wrong = "--map-shift" in argv
        check = dict(rank_mean=0.5 if wrong else 1.0, p_value=0.4 if wrong else 0.0005, confirmed=not wrong)
        check.update(quality_map=0.9, quality_decoys=0.3, scans=11, decoys_used=8.0)
        return {"e_xy_mean": 20.0 if wrong else 1.0, "map_check": check}

    monkeypatch.setattr(map_check, "run_once", fake_run)
    out = tmp_path / "mc.json"
    assert map_check.main(["--worlds", "urban:2040:600", "--maps", "osm", "--json", str(out)]) == 0
    assert len(calls) == 2 and calls[1][-4:] == ["--map-shift", "0", "300", "--allow-partial"]
    assert calls[0][calls[0].index("--map-check") + 1] == "8" and "--no-classical" in calls[0]
    report = json.loads(out.read_text())
    assert report["summary"] == {"osm": {"right_confirmed": 1.0, "wrong_confirmed": 0.0}}
    assert "right maps confirmed 1 of 1, wrong maps confirmed 0 of 1" in capsys.readouterr().out


def test_check_map_on_your_own_scans_confirms_the_map_that_beats_its_decoys() -> None:
    from rslpf.evaluation.map_check import check_map

    class Sensor:  # quality 0.9 on the map as given, less the further a decoy lies
        def measure_batch(self, scans, satellite_map, priors, velocities):
            assert len(velocities) == len(scans) == len(priors)
            far = np.hypot(*satellite_map.shift)
            return [_Quality(0.9 - far / 1000 - 0.01 * s) for s in scans]

    priors = np.zeros((11, 3))
    result = check_map(Sensor(), list(range(11)), _FakeMap(), priors, count=4, radius_m=100.0)
    assert result["scans"] == 11 and result["decoys"] == 4 and result["radius_m"] == 100.0
    assert result["rank_mean"] == 1.0 and result["confirmed"]
    assert result["quality_decoys"] == pytest.approx(result["quality_map"] - 0.1)
