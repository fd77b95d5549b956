"""rslpf.run: the pipeline's outputs on a short drive with a tiny model; helpers on hand-made data."""

from __future__ import annotations

import csv
import json

import numpy as np
import pytest
import torch
from landmark_scene import landmark_drive
from tiny_net import TINY

import rslpf
from rslpf.estimators.filter import ParticleFilter, ParticleFilterConfig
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
    assert pf.map_alignment is not None and sm.map_alignment == pf.map_alignment
    pf, sm = estimator_configs(RunConfig(drive="robotcar_01", out="", map_alignment=False, smoother_factor="gaussian"))
    assert pf.map_alignment is None and sm.map_alignment is None and sm.measurement_factor == "gaussian"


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
