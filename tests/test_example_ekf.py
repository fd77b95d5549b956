"""examples/ekf_filterpy.py: the sensor model inside a filterpy EKF runs and localises."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
from estimation_helpers import FAULTS, faulted, measurement_xy_errors, scenario, xy_errors
from example_helpers import example_help, load_example


@pytest.fixture(scope="module")
def example():
    return load_example("ekf_filterpy")


def test_help_runs_as_a_script() -> None:
    assert "--frames" in example_help("ekf_filterpy")


def test_main_writes_json(example, tmp_path: Path, capsys) -> None:
    assert example.main(["--frames", "60", "--seed", "2", "--out", str(tmp_path / "ekf.json")]) == 0
    report = json.loads((tmp_path / "ekf.json").read_text())
    assert report["args"]["seed"] == "2" and "likelihood_exponent" in report["config"]
    assert report["results"]["ekf"]["e_xy_mean"] < report["results"]["measurements"]["e_xy_mean"]
    assert "ekf" in capsys.readouterr().out


def test_run_ekf_beats_single_frames(example) -> None:
    drive, meas = scenario(seed=0)
    run = example.run_ekf(drive, meas)
    err, per_frame = xy_errors(run.estimates, drive.poses), measurement_xy_errors(meas, drive.poses)
    print(f"\nEKF mean |e_xy| {err.mean():.2f} m vs measurements {per_frame.mean():.2f} m; {run.counts}")
    assert err.mean() < 1.5 and err.mean() < 0.25 * per_frame.mean()
    outliers = sum(m.extras["synthetic_kind"] == "outlier" for m in meas)
    assert outliers - 2 <= run.counts["measurement_rejected"] <= outliers + 5


def test_run_ekf_survives_faults(example) -> None:
    drive, meas, where = faulted(*scenario(seed=0))
    run = example.run_ekf(drive, meas)
    assert np.all(np.isfinite(run.estimates))
    assert run.counts["odometry_missing"] == len(where["nan_odometry"])
    assert run.counts["odometry_spike"] == 1 and run.counts["measurement_none"] == len(FAULTS.no_measurement)
    assert xy_errors(run.estimates, drive.poses).mean() < 2.0


def test_real_sensor_path(example, tmp_path, monkeypatch) -> None:
    """--drive mode: RSL-Net (a tiny random model here) measured at GNSS priors feeds the EKF."""
    import torch
    from tiny_net import TINY

    from rslpf.net.checkpoint import export_weights
    from rslpf.net.rslnet import RSLNet

    monkeypatch.setenv("RSLPF_CACHE", str(tmp_path / "cache"))
    torch.manual_seed(0)
    export_weights(RSLNet(TINY), tmp_path / "w.pt", {})
    drive, meas = example.sensor_inputs("urban:3:300", 4, str(tmp_path / "w.pt"))
    assert len(drive) == 4 and len(meas) == 4
    assert any(m is not None for m in meas)
    run = example.run_ekf(drive, meas)
    assert np.isfinite(run.estimates).all()
