"""rslpf.run: the pipeline's outputs on a short drive with a tiny model; helpers on hand-made data."""

from __future__ import annotations

import csv
import json
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest
import torch
from landmark_scene import landmark_drive
from tiny_net import TINY

import rslpf
import rslpf.errors
from rslpf.estimators.filter import FILTER_MAP_SHIFT_SIGMA_M, ParticleFilter, ParticleFilterConfig
from rslpf.estimators.presets import PRESETS, filter_preset, smoother_preset
from rslpf.estimators.smoother import PoseGraphSmoother, SmootherConfig
from rslpf.net.checkpoint import export_weights
from rslpf.net.rslnet import RSLNet
from rslpf.run import METHODS, RunConfig, dead_reckoning, estimator_configs, main, parse_args, subsample_drive


def test_subsample_composes_odometry() -> None:
    from rslpf.data.drive import Drive
    from rslpf.geometry import relative

    t = np.arange(7)
    poses = np.column_stack([3.0 * t, 0.5 * t**2, 0.1 * t])
    odo = np.vstack([np.zeros(3), relative(poses[:-1], poses[1:])])
    d = Drive("seven", t * 250_000, poses, poses[:, :2], np.ones(7), odo, None)
    sub, idx = subsample_drive(d, every=3)
    assert idx.tolist() == [0, 3, 6]
    np.testing.assert_allclose(sub.odometry[1:], relative(poses[[0, 3]], poses[[3, 6]]), atol=1e-9)
    assert len(subsample_drive(d, every=2, frames=2)[0]) == 2


def test_dead_reckoning_starts_at_the_first_fix() -> None:
    d = landmark_drive()
    d.gnss[:] = [[0.0, 0.0], [20.0, 0.0]]  # course east
    d.odometry[1] = [20.0, 0.0, 0.0]
    dr = dead_reckoning(d)
    np.testing.assert_allclose(dr[1], [20.0, 0.0, 0.0], atol=1e-9)


@pytest.fixture()
def tiny_weights(tmp_path):
    torch.manual_seed(0)
    path = tmp_path / "w.pt"
    export_weights(RSLNet(TINY), path, {"name": "tiny-random"})
    return path


def test_pipeline_outputs(tmp_path, monkeypatch, tiny_weights, capsys) -> None:
    monkeypatch.setenv("RSLPF_CACHE", str(tmp_path / "cache"))
    out = tmp_path / "run"
    args = ["--drive", "urban:3:300", "--frames", "10", "--particles", "300", "--weights", str(tiny_weights)]
    assert main([*args, "--out", str(out)]) == 0
    metrics = json.loads((out / "metrics.json").read_text())
    for name in METHODS:
        for key in ("e_x_mean", "e_y_mean", "e_theta_mean_deg", "e_xy_mean", "e_xy_max", "within_2m", "within_5m"):
            assert key in metrics[name]
    assert metrics["frames"] == 10 and metrics["seconds_per_frame"] > 0
    assert metrics["smoother_secondary_peak_frames"] >= 0
    alignment = metrics["map_alignment"]  # on by default; the simulated map's own error beside it
    for name in ("particle_filter", "smoother", "simulated_map_error"):
        assert set(alignment[name]) == {"pivot", "shift_m", "rotation_deg"}
    assert alignment["smoother"]["pivot"] == alignment["simulated_map_error"]["pivot"]
    config = json.loads((out / "config.json").read_text())
    assert config["smoother_factor"] == "max_mixture"
    assert config["particle_filter_config"]["gnss_outlier_weight"] == pytest.approx(0.05)
    assert config["particle_filter_config"]["gnss_exponent"] == 1.0  # every default resolved
    assert config["smoother_config"]["gnss_bias"] == {"sigma_m": 1.5, "tau_s": 40.0}
    with (out / "trajectory.csv").open() as fh:
        rows = list(csv.reader(fh))
    assert len(rows) == 11 and rows[0][:4] == ["time_s", "gt_x", "gt_y", "gt_theta"]
    assert (out / "trajectory.png").is_file() and (out / "errors.png").is_file() and (out / "config.json").is_file()
    assert "particle_filter" in capsys.readouterr().out


def test_prefetching_the_scans_changes_no_estimate(tmp_path, monkeypatch, tiny_weights) -> None:
    """The scans made in a background thread are the ones the loop would make itself: with the
    same torch threads the two runs write the same trajectories; the run restores torch's
    thread count."""
    import threading

    from rslpf.data.prefetch import ScanPrefetcher

    makers = []
    make = ScanPrefetcher._make

    def spy(self, i, in_thread):
        makers.append(threading.current_thread().name)
        return make(self, i, in_thread)

    monkeypatch.setattr(ScanPrefetcher, "_make", spy)
    args = ["--drive", "urban:3:300", "--frames", "8", "--particles", "200", "--weights", str(tiny_weights)]
    threads = torch.get_num_threads()
    for flag in ("--prefetch", "--no-prefetch"):
        monkeypatch.setenv("RSLPF_CACHE", str(tmp_path / f"cache{flag}"))  # each run simulates its scans
        assert main([*args, flag, "--threads", "1", "--out", str(tmp_path / flag)]) == 0
        assert torch.get_num_threads() == threads
    assert makers and set(makers) == {"rslpf-scan-prefetch"}  # the prefetched run's scans, all in its thread
    assert (tmp_path / "--prefetch" / "trajectory.csv").read_text() == (
        tmp_path / "--no-prefetch" / "trajectory.csv"
    ).read_text()
    metrics = json.loads((tmp_path / "--prefetch" / "metrics.json").read_text())
    assert metrics["prefetch"] is True and metrics["torch_threads"] == 1
    assert metrics["seconds_per_frame_scan"] > 0 and metrics["seconds_per_frame_data"] >= 0


def test_prefetching_leaves_one_core_to_the_thread(monkeypatch) -> None:
    from rslpf import run

    monkeypatch.setattr(run, "available_cores", lambda: 4)
    before = torch.get_num_threads()
    with run.torch_threads(parse_args(["--drive", "robotcar_01"])) as n:
        assert n == 3
    with run.torch_threads(parse_args(["--drive", "robotcar_01", "--threads", "2"])) as n:
        assert n == 2
    with run.torch_threads(parse_args(["--drive", "robotcar_01", "--no-prefetch"])) as n:
        assert n == before
    assert torch.get_num_threads() == before


def test_map_alignment_can_be_switched_off() -> None:
    assert parse_args(["--drive", "robotcar_01"]).map_alignment is True
    assert parse_args(["--drive", "robotcar_01", "--no-map-alignment"]).map_alignment is False


def test_gnss_outlier_mixture_is_on_by_default_and_can_be_turned_off() -> None:
    assert estimator_configs(parse_args(["--drive", "robotcar_01"]))[0].gnss_outlier_weight == pytest.approx(0.05)
    off = estimator_configs(parse_args(["--drive", "robotcar_01", "--gnss-outlier-weight", "0"]))[0]
    assert off.gnss_outlier_weight == 0.0


def test_estimator_configs_resolve_the_run_config() -> None:
    pf, sm = estimator_configs(RunConfig(drive="robotcar_01", out="", particles=500, gnss_outlier_weight=0.1))
    assert pf.n_particles == 500 and pf.gnss_outlier_weight == 0.1 and pf.gnss_gate
    # the same alignment model in both, the filter's with its own prior on the map's shift
    assert pf.map_alignment is not None and pf.map_alignment.shift_sigma_m == FILTER_MAP_SHIFT_SIGMA_M
    assert replace(sm.map_alignment, shift_sigma_m=FILTER_MAP_SHIFT_SIGMA_M) == pf.map_alignment
    pf, sm = estimator_configs(RunConfig(drive="robotcar_01", out="", map_alignment=False, smoother_factor="gaussian"))
    assert pf.map_alignment is None and sm.map_alignment is None and sm.measurement_factor == "gaussian"
    pf, sm = estimator_configs(parse_args(["--drive", "robotcar_01", "--map-shift-sigma", "4"]))
    assert pf.map_alignment.shift_sigma_m == 4.0 and sm.map_alignment.shift_sigma_m == 4.0
    assert pf.map_alignment.gnss_bias is not None and sm.map_alignment.gnss_bias is not None  # the rest kept
    pf, _ = estimator_configs(parse_args(["--drive", "robotcar_01", "--map-shift-sigma", "4", "--no-map-alignment"]))
    assert pf.map_alignment is None


def test_the_default_estimators_are_the_ones_the_run_runs() -> None:
    pf, sm = estimator_configs(parse_args(["--drive", "robotcar_01"]))
    assert pf == ParticleFilterConfig() and sm == SmootherConfig()
    assert ParticleFilter().config == pf and PoseGraphSmoother().config == sm
    assert rslpf.ParticleFilter is ParticleFilter and rslpf.PoseGraphSmoother is PoseGraphSmoother
    assert (pf, sm) == (filter_preset(), smoother_preset())


@pytest.mark.parametrize("preset", sorted(PRESETS))
def test_each_preset_is_a_run_setting(preset: str) -> None:
    alignment, bias = PRESETS[preset]
    args = (
        ["--drive", "robotcar_01"]
        + ([] if alignment else ["--no-map-alignment"])
        + ([] if bias else ["--no-gnss-bias"])
    )
    assert estimator_configs(parse_args(args)) == (filter_preset(preset), smoother_preset(preset))


def test_gnss_bias_model_is_on_by_default_with_its_exponent() -> None:
    assert parse_args(["--drive", "robotcar_01"]).gnss_bias is True
    pf, sm = estimator_configs(parse_args(["--drive", "robotcar_01"]))
    assert pf.gnss_exponent == 1.0 and pf.map_alignment.gnss_bias is not None
    assert sm.gnss_bias is not None and sm.gnss_sigma_scale == pytest.approx(5.0)
    pf, sm = estimator_configs(parse_args(["--drive", "robotcar_01", "--no-gnss-bias"]))
    assert pf.gnss_exponent == 0.5 and pf.map_alignment.gnss_bias is None and sm.gnss_bias is None
    assert sm.gnss_sigma_scale == pytest.approx(np.sqrt(2.0))
    pf, _ = estimator_configs(parse_args(["--drive", "robotcar_01", "--no-map-alignment"]))
    assert pf.gnss_exponent == 0.5 and pf.map_alignment is None  # the filter's bias lives in the alignment
    assert estimator_configs(parse_args(["--drive", "x", "--gnss-exponent", "0.3"]))[0].gnss_exponent == 0.3


def test_pipeline_on_an_osm_map(tmp_path, monkeypatch, capsys) -> None:
    from rslpf.maps.osm import OSM_CHANNELS

    monkeypatch.setenv("RSLPF_CACHE", str(tmp_path / "cache"))
    torch.manual_seed(0)
    weights = tmp_path / "osm.pt"
    export_weights(RSLNet(TINY.replace(satellite_channels=6, map_kind="osm", map_channels=OSM_CHANNELS)), weights, {})
    out = tmp_path / "run"
    args = ["--drive", "urban:3:300", "--map", "osm", "--frames", "6", "--particles", "200", "--weights", str(weights)]
    assert main([*args, "--out", str(out)]) == 0
    metrics = json.loads((out / "metrics.json").read_text())
    assert metrics["frames"] == 6 and metrics["particle_filter"]["frames"] == 6
    assert json.loads((out / "config.json").read_text())["map"] == "osm"


# -- short runs, partial maps, failed runs ---------------------------------------------------
def test_a_short_run_says_why_its_figures_are_unreliable(tmp_path, monkeypatch, tiny_weights, capsys) -> None:
    """3 frames of urban:3:300: the car has not yet moved 10 m (no course over ground, so no
    heading prior), the filter's heading is still spread and the tiny untrained weights'
    surfaces agree with no map: one warning line each, on stderr and in metrics.json."""
    monkeypatch.setenv("RSLPF_CACHE", str(tmp_path / "cache"))
    out = tmp_path / "run"
    args = ["--drive", "urban:3:300", "--frames", "3", "--particles", "300", "--weights", str(tiny_weights)]
    assert main([*args, "--out", str(out)]) == 0
    err = [line for line in capsys.readouterr().err.splitlines() if line.startswith("warning: ")]
    metrics = json.loads((out / "metrics.json").read_text())
    assert [f"warning: {w}" for w in metrics["warnings"]] == err and len(err) == 3
    assert err[0].startswith("warning: no GNSS course over ground before the last frame (0 m driven)")
    assert err[1].startswith("warning: the particle filter has not converged by the last frame (heading sigma")
    assert err[2].startswith("warning: the measurements disagree with the map at the last frame (averaged quality")
    final = metrics["filter_final"]
    assert final["converged"] is False and final["initialised"] is True and final["sigma_theta_deg"] > 10.0
    assert final["map_trusted"] is False and final["map_quality"] < ParticleFilterConfig().trust_quality


def _moving_drive(n: int = 8, step_m: float = 5.0):
    from rslpf.data.drive import Drive

    poses = np.column_stack([step_m * np.arange(n), np.zeros(n), np.zeros(n)])
    odometry = np.vstack([np.zeros(3), np.tile([step_m, 0.0, 0.0], (n - 1, 1))])
    sat = landmark_drive().satellite
    return Drive("east", np.arange(n) * 250_000, poses, poses[:, :2], np.ones(n), odometry, sat)


def _filter_run(n: int, sigma_xy: float, sigma_theta_deg: float, ratio: float, injected: int = 0, quality: float = 0.8):
    from types import SimpleNamespace

    from rslpf.estimators.filter import FrameLog

    cov = np.diag([sigma_xy**2, (0.5 * sigma_xy) ** 2, np.radians(sigma_theta_deg) ** 2])
    trusted = quality >= ParticleFilterConfig().trust_quality
    log = [FrameLog(i, "ok", "ok", "fused", 100.0, False, 0, 1.0, 0.8, True) for i in range(n - 1)]
    log.append(FrameLog(n - 1, "ok", "ok", "fused", 100.0, False, injected, ratio, quality, trusted))
    return SimpleNamespace(
        estimates=np.zeros((n, 3)), covariances=np.tile(cov, (n, 1, 1)), log=log, config=ParticleFilterConfig()
    )


def test_run_warnings_of_converged_spread_and_lost_filters() -> None:
    from types import SimpleNamespace

    from rslpf.run import run_warnings

    drive = _moving_drive()
    none = SimpleNamespace(skipped=[])
    warnings, final = run_warnings(drive, _filter_run(8, 1.0, 2.0, 0.9), none)
    assert warnings == [] and final["converged"] and not final["lost"]
    assert final["sigma_xy_m"] == pytest.approx(1.0) and final["sigma_theta_deg"] == pytest.approx(2.0)
    warnings, final = run_warnings(drive, _filter_run(8, 7.5, 2.0, 0.9), none)
    assert warnings == [
        "the particle filter has not converged by the last frame (posterior xy sigma 7.5 m > 5 m): its "
        "estimates and the smoother's are unreliable"
    ]
    warnings, final = run_warnings(drive, _filter_run(8, 1.0, 2.0, 0.2), none)
    assert "lost: recovery ratio 0.20 < 0.5" in warnings[0] and final["lost"] and not final["converged"]
    assert run_warnings(drive, _filter_run(8, 1.0, 2.0, 0.9, injected=50), none)[1]["lost"]
    skipped = SimpleNamespace(skipped=[(2, "crop off the map: x"), (2, "crop off the map: y"), (3, "no prior")])
    assert run_warnings(drive, _filter_run(8, 1.0, 2.0, 0.9), skipped)[0] == [
        "1 of 8 frames lost a measurement: the crop left the map (landmarks)"
    ]
    standing = _moving_drive(step_m=0.5)  # 3.5 m in all: no course over ground
    assert run_warnings(standing, _filter_run(8, 1.0, 2.0, 0.9), none)[0][0].startswith(
        "no GNSS course over ground before the last frame (4 m driven)"
    )
    warnings, final = run_warnings(drive, _filter_run(8, 1.0, 2.0, 0.9, quality=0.05), none)
    assert warnings == [
        "the measurements disagree with the map at the last frame (averaged quality 0.05 < trust_quality "
        f"{ParticleFilterConfig().trust_quality:g}; untrusted on 12% of the frames): a map of the wrong place, or a "
        "radar the map does not explain; the fused estimates are unreliable"
    ]
    assert final["converged"] and not final["map_trusted"] and final["map_untrusted_share"] == pytest.approx(1 / 8)
    unmeasured = _filter_run(8, 1.0, 2.0, 0.9, quality=float("nan"))
    warnings, final = run_warnings(drive, unmeasured, none)
    assert warnings == [
        "the particle filter has had no measurement since it initialised: its estimates are GNSS and odometry "
        "alone, and whether the map fits is unknown"
    ]
    assert final["map_quality"] is None and not final["map_trusted"]
    never = _filter_run(8, 1.0, 2.0, 0.9)
    never.estimates[:] = np.nan
    warnings, final = run_warnings(drive, never, none)
    assert final == {"initialised": False} and "never initialised" in warnings[0]


@pytest.fixture(scope="module")
def real_drive(tmp_path_factory) -> dict:
    """A 40-frame synthetic Oxford drive (blank scans, 8 m/s), an OSM map that covers its first
    frames with the tiny net's crop (its second half lies off the map), and tiny OSM weights."""
    from bad_input_cases import TINY_OSM, write_osm_square
    from oxford_folder import make_drive

    root = tmp_path_factory.mktemp("real")
    folder, truth = make_drive(root / "oxford", frames=40)
    osm = root / "partial.osm"
    write_osm_square(osm, tuple(truth[0, :2] + [8.0, 0.0]), 45.0)
    torch.manual_seed(0)
    weights = root / "tiny_osm.pt"
    export_weights(RSLNet(TINY_OSM), weights, {"name": "tiny-osm"})
    return {"folder": folder, "truth": truth, "map": osm, "weights": weights}


def _real_args(real_drive: dict, *extra: str) -> list[str]:
    return ["--drive", str(real_drive["folder"]), "--map", str(real_drive["map"]), "--weights",
            str(real_drive["weights"]), "--particles", "200", *extra]  # fmt: skip


def test_a_partial_map_is_refused_unless_allowed_and_its_skipped_frames_counted(real_drive, tmp_path, capsys) -> None:
    out = tmp_path / "runs" / "partial"
    assert main([*_real_args(real_drive), "--out", str(out)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("error: partial.osm covers [") and "(--allow-partial skips" in err[0]
    assert not out.parent.exists()
    assert main([*_real_args(real_drive, "--allow-partial"), "--out", str(out)]) == 0
    warnings = [line for line in capsys.readouterr().err.splitlines() if line.startswith("warning: ")]
    metrics = json.loads((out / "metrics.json").read_text())
    assert 0 < metrics["frames_off_map"] < 40 and metrics["frames"] == 40
    off = f"warning: {metrics['frames_off_map']} of 40 frames lost a measurement: the crop left the map (partial.osm)"
    assert off in warnings and f"warning: {metrics['warnings'][0]}" == off
    assert json.loads((out / "config.json").read_text())["allow_partial"] is True


@pytest.mark.parametrize("failure, status", [(rslpf.errors.ConfigError("bad scan"), 2), (KeyboardInterrupt(), 130)])
def test_a_failed_run_removes_the_folder_it_made(real_drive, tmp_path, monkeypatch, failure, status) -> None:
    """The run folder (and the parents the run made) go when the run fails or is interrupted
    after making it; a folder that was there before stays, with what it held."""
    import rslpf.run as run_module

    made = []

    def fail(drive, sensor, cfg):
        made.append(sorted(p.name for p in Path(cfg.out).iterdir()))
        raise failure

    monkeypatch.setattr(run_module, "run_pipeline", fail)
    out = tmp_path / "runs" / "new" / "run"
    assert main([*_real_args(real_drive, "--allow-partial"), "--out", str(out)]) == status
    assert made == [["config.json"]]  # the folder was made, its config written, then the run failed
    assert not (tmp_path / "runs").exists() and tmp_path.is_dir()
    kept = tmp_path / "kept"
    kept.mkdir()
    (kept / "notes.txt").write_text("mine\n")
    assert main([*_real_args(real_drive, "--allow-partial"), "--out", str(kept)]) == status
    assert (kept / "notes.txt").read_text() == "mine\n"
