"""examples/gtsam_own_graph.py: the sensor model inside a hand-built GTSAM graph runs and localises."""

from __future__ import annotations

import json
from pathlib import Path

import gtsam
import numpy as np
import pytest
from estimation_helpers import FAULTS, faulted, measurement_xy_errors, xy_errors
from example_helpers import example_help, load_example


@pytest.fixture(scope="module")
def example():
    return load_example("gtsam_own_graph")


@pytest.fixture(scope="module")
def biased_scenario(example):
    """300 frames whose GNSS error is a wandering bias (2.5 m, 30 s), 10% outlier measurements."""
    return example.synthetic_inputs(300, 1, 0.1)


def test_help_runs_as_a_script() -> None:
    assert "--independent-fixes" in example_help("gtsam_own_graph")


def test_main_writes_json(example, tmp_path: Path, capsys) -> None:
    assert example.main(["--frames", "120", "--seed", "2", "--out", str(tmp_path / "graph.json")]) == 0
    report = json.loads((tmp_path / "graph.json").read_text())
    assert report["args"]["seed"] == "2" and report["config"]["gnss_bias"] is not None
    results = report["results"]
    assert results["graph"]["e_xy_mean"] < min(results["gnss"]["e_xy_mean"], results["measurements"]["e_xy_mean"])
    assert report["counts"]["measurement"] + report["counts"]["measurement_none"] == 120
    assert "graph" in capsys.readouterr().out


def test_graph_has_the_factors_it_says(example, biased_scenario) -> None:
    drive, meas, bias = biased_scenario
    graph, values, counts = example.build_graph(drive, meas, example.GraphConfig(gnss_bias=bias))
    n = len(drive)
    # first-pose prior + odometry + measurements + (bias prior, Gauss-Markov links, fixes)
    assert graph.size() == 1 + (n - 1) + counts["measurement"] + 1 + (counts["gnss"] - 1) + counts["gnss"]
    assert values.size() == n + counts["gnss"]
    assert values.exists(example.B(0)) and isinstance(values.atPose2(example.X(n - 1)), gtsam.Pose2)


def test_bias_model_beats_independent_fixes_and_every_single_source(example, biased_scenario) -> None:
    drive, meas, bias = biased_scenario
    runs = {
        name: example.run_graph(drive, meas, example.GraphConfig(gnss_bias=b))
        for name, b in (("bias", bias), ("independent", None))
    }
    err = {name: xy_errors(r.estimates, drive.poses).mean() for name, r in runs.items()}
    gnss = np.hypot(*(drive.gnss - drive.poses[:, :2]).T).mean()
    per_frame = np.nanmean(measurement_xy_errors(meas, drive.poses))
    print(f"\ngraph mean |e_xy| {err}; GNSS {gnss:.2f} m; measurements {per_frame:.2f} m")
    assert err["bias"] < 0.6 * err["independent"] and err["bias"] < 1.0  # measured 0.50 against 1.14 m
    assert err["independent"] < gnss and err["bias"] < 0.25 * per_frame
    # the estimated bias follows the receiver's error (bias plus 0.5 m of white noise)
    gnss_error = drive.gnss - drive.poses[:, :2]
    assert np.sqrt(np.mean((runs["bias"].biases - gnss_error) ** 2)) < 1.0
    assert np.all(np.isnan(runs["independent"].biases))


def test_run_graph_survives_faults(example, biased_scenario) -> None:
    drive, meas, bias = biased_scenario
    drive, meas, where = faulted(drive, meas)
    run = example.run_graph(drive, meas, example.GraphConfig(gnss_bias=bias))
    assert np.all(np.isfinite(run.estimates))
    assert run.counts["odometry_missing"] == len(where["nan_odometry"]) and run.counts["odometry_spike"] == 1
    assert run.counts["gnss_outage"] == len(where["gnss_outage"])
    assert run.counts["measurement_none"] == len(FAULTS.no_measurement)
    assert np.all(np.isnan(run.biases[where["gnss_outage"]]))
    assert xy_errors(run.estimates, drive.poses).mean() < 1.5


def test_real_sensor_path(example, tmp_path, monkeypatch) -> None:
    """--drive mode: RSL-Net (a tiny random model here) measured at GNSS priors feeds the graph."""
    import torch
    from tiny_net import TINY

    from rslpf.net.checkpoint import export_weights
    from rslpf.net.rslnet import RSLNet

    monkeypatch.setenv("RSLPF_CACHE", str(tmp_path / "cache"))
    torch.manual_seed(0)
    export_weights(RSLNet(TINY), tmp_path / "w.pt", {})
    out = tmp_path / "graph.json"
    assert (
        example.main(
            ["--drive", "urban:3:300", "--frames", "4", "--weights", str(tmp_path / "w.pt"), "--out", str(out)]
        )
        == 0
    )
    report = json.loads(out.read_text())
    assert report["counts"]["gnss"] + report["counts"]["gnss_outage"] == 4
    assert np.isfinite(report["results"]["graph"]["e_xy_mean"])
