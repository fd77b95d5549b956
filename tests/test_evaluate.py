"""rslpf.evaluate: seeded priors, the scores of known predictions, and the CLI end to end."""

from __future__ import annotations

import json

import numpy as np
import pytest
import torch
from tiny_net import TINY

from rslpf.errors import ConfigError
from rslpf.evaluate import draw_priors, main, score
from rslpf.maps.alignment import MapAlignment
from rslpf.net.checkpoint import export_weights
from rslpf.net.rslnet import RSLNet


def test_priors_are_seeded_and_bounded() -> None:
    truth = np.column_stack([np.arange(50.0), np.zeros(50), np.full(50, 0.3)])
    a = draw_priors(truth, np.random.default_rng(4), 21.66, np.pi / 8)
    b = draw_priors(truth, np.random.default_rng(4), 21.66, np.pi / 8)
    np.testing.assert_array_equal(a, b)
    assert np.all(np.abs(a[:, :2] - truth[:, :2]) <= 21.66)
    assert np.all(np.abs(a[:, 2] - truth[:, 2]) <= np.pi / 8)
    assert np.abs(a[:, :2] - truth[:, :2]).max() > 15.0  # the whole range is used


def test_score_of_known_errors() -> None:
    """A vehicle heading north (theta = pi/2) estimated 2 m too far east: e_x (forward) 0,
    e_y (left) -2 m, as ``docs/design.md`` defines the errors; one missing frame is counted."""
    truth = np.array([[0.0, 0.0, np.pi / 2]] * 4)
    est = truth.copy()
    est[:, 0] += 2.0
    est[3] = np.nan
    pred = dict(
        frames=np.arange(4),
        priors=truth + [10.0, 0.0, 0.0],
        estimate=est,
        soft=est,
        quality=np.ones(4),
        ms=np.full(4, 5.0),
        ms_data=np.full(4, 1.0),
    )
    out = score(pred, truth)
    assert out["e_x_mean"] == pytest.approx(0.0, abs=1e-9)
    assert out["e_y_mean"] == pytest.approx(2.0)
    assert out["e_xy_mean"] == pytest.approx(2.0) and out["frames_missing"] == 1
    assert out["ratio_xy_under_5m_theta_under_5deg"] == pytest.approx(0.75)
    assert out["prior"]["e_xy_mean"] == pytest.approx(10.0)
    assert out["ms_per_localisation"] == pytest.approx(5.0)
    assert "map_frame" not in out
    # a map shown 2 m east of the world: in its frame the estimates are exact
    shifted = score(pred, truth, MapAlignment(np.zeros(2), np.array([2.0, 0.0]), 0.0))
    assert shifted["map_frame"]["e_xy_mean"] == pytest.approx(0.0, abs=1e-9)
    assert shifted["e_xy_mean"] == pytest.approx(2.0)


def test_cli_writes_metrics_and_figures(tmp_path, monkeypatch) -> None:
    monkeypatch.setenv("RSLPF_CACHE", str(tmp_path / "cache"))
    torch.manual_seed(0)
    weights = tmp_path / "w.pt"
    export_weights(RSLNet(TINY), weights, {"name": "tiny-random"})
    out = tmp_path / "eval"
    args = ["--drive", "urban:3:300", "--frames", "6", "--every", "2", "--figures", "1", "--weights", str(weights)]
    assert main([*args, "--out", str(out)]) == 0
    metrics = json.loads((out / "metrics.json").read_text())
    for key in (
        "e_x_mean",
        "e_y_mean",
        "e_theta_mean_deg",
        "e_xy_mean",
        "e_xy_median",
        "e_xy_max",
        "within_2m",
        "within_5m",
        "ratio_theta_under_5deg",
        "ms_per_localisation",
    ):
        assert key in metrics
    assert metrics["frames"] == 6
    assert "e_xy_mean" in metrics["map_frame"]  # simulated maps record their georeferencing error
    assert len(list(out.glob("frame_*.png"))) == 1
    # the estimate under the trials' prior: offsets kept near the box (21.66 m, blurred by 2 m)
    assert metrics["within_prior"]["frames"] == 6
    pred = np.load(out / "predictions.npz")
    offsets = np.abs(pred["within_prior"][:, :2] - pred["priors"][:, :2])
    assert np.all(offsets <= 21.66 + 3 * 2.0)
    np.testing.assert_allclose(pred["within_prior"][:, 2], pred["estimate"][:, 2])


def test_cli_measures_against_several_crops(tmp_path, monkeypatch) -> None:
    monkeypatch.setenv("RSLPF_CACHE", str(tmp_path / "cache"))
    torch.manual_seed(0)
    weights = tmp_path / "w.pt"
    export_weights(RSLNet(TINY), weights, {"name": "tiny-random"})
    args = ["--drive", "urban:3:300", "--frames", "2", "--every", "3", "--figures", "0", "--weights", str(weights)]
    for crops, out in (("1", tmp_path / "one"), ("3", tmp_path / "three")):
        argv = [*args, "--no-classical", "--crops", crops, "--crop-spacing", "4", "--crop-rule", "product"]
        assert main([*argv, "--out", str(out)]) == 0
    one, three = (json.loads((tmp_path / d / "metrics.json").read_text()) for d in ("one", "three"))
    assert one["crops"] is None and three["crops"] == {"count": 3, "spacing_m": 4.0, "rule": "product"}
    assert three["frames"] == 2 and np.isfinite(three["e_xy_mean"])
    assert three["prior"] == one["prior"]  # the same trials


def test_trials_share_their_offsets_across_scans() -> None:
    from rslpf.evaluation.perframe import draw_trials

    frames = np.array([0, 5, 9])
    truth = np.column_stack([np.arange(3.0) * 10, np.zeros(3), np.full(3, 0.3)])
    rep, priors = draw_trials(frames, truth, np.random.default_rng(2), 21.66, np.pi / 8, per_frame=4)
    assert rep.tolist() == [0] * 4 + [5] * 4 + [9] * 4 and priors.shape == (12, 3)
    offsets = priors.reshape(3, 4, 3) - truth[:, None, :]
    np.testing.assert_allclose(offsets[0], offsets[1]) and np.testing.assert_allclose(offsets[0], offsets[2])
    assert np.all(np.abs(offsets[..., :2]) <= 21.66) and np.all(np.abs(offsets[..., 2]) <= np.pi / 8)
    rep1, priors1 = draw_trials(frames, truth, np.random.default_rng(2), 21.66, np.pi / 8)
    np.testing.assert_array_equal(priors1, draw_priors(truth, np.random.default_rng(2), 21.66, np.pi / 8))


def test_cli_on_an_osm_map_with_trials_and_a_wrong_map(tmp_path, monkeypatch) -> None:
    from rslpf.maps.osm import OSM_CHANNELS

    monkeypatch.setenv("RSLPF_CACHE", str(tmp_path / "cache"))
    torch.manual_seed(0)
    weights = tmp_path / "osm.pt"
    net = TINY.replace(satellite_channels=6, map_kind="osm", map_channels=OSM_CHANNELS)
    export_weights(RSLNet(net), weights, {"name": "tiny-osm"})
    args = ["--drive", "urban:3:300", "--map", "osm", "--frames", "2", "--every", "5", "--priors-per-frame", "3"]
    args += ["--figures", "1", "--weights", str(weights)]
    assert main([*args, "--out", str(tmp_path / "right")]) == 0
    m = json.loads((tmp_path / "right" / "metrics.json").read_text())
    assert m["frames"] == 6 and m["priors_per_frame"] == 3 and m["map"]["kind"] == "osm"
    for name in ("prior", "prior_on_road", "canny_cv"):
        assert {"e_theta_mean_deg", "e_x_mean", "e_y_mean", "e_xy_mean", "e_xy_median", "within_5m"} <= set(m[name])
        assert "ms_per_localisation" in m[name] and m[name]["frames"] == 6
    assert [r["frame"] for r in m["per_scan"]] == [0, 5] and m["per_scan"][0]["trials"] == 3
    assert "odometry_step_m" in m["per_scan"][1] and "e_along_mean" in m["per_scan"][0]
    assert list((tmp_path / "right").glob("trial_*.png"))
    assert main([*args, "--map-shift", "0", "40", "--no-classical", "--out", str(tmp_path / "wrong")]) == 0
    w = json.loads((tmp_path / "wrong" / "metrics.json").read_text())
    assert w["map"]["shift_m"] == [0.0, 40.0] and "canny_cv" not in w
    assert w["prior"]["e_xy_mean"] == pytest.approx(m["prior"]["e_xy_mean"])  # the same trials


def test_imagery_weights_on_an_osm_map_are_refused(tmp_path, monkeypatch, capsys) -> None:
    monkeypatch.setenv("RSLPF_CACHE", str(tmp_path / "cache"))
    weights = tmp_path / "w.pt"
    export_weights(RSLNet(TINY), weights, {"name": "tiny"})
    args = ["--drive", "urban:3:300", "--map", "osm", "--frames", "1", "--weights", str(weights)]
    assert main([*args, "--out", str(tmp_path / "e")]) == 2
    assert "take imagery maps" in capsys.readouterr().err


def test_trials_that_all_missed_score_and_print_as_dashes(capsys) -> None:
    """Every estimate missing (e.g. every crop off the map): None everywhere, '-' in the tables."""
    from types import SimpleNamespace

    from rslpf.evaluate import EvalConfig, _print_report, format_table

    truth = np.array([[0.0, 0.0, 0.3]] * 3)
    nan3, nan = np.full((3, 3), np.nan), np.full(3, np.nan)
    pred = dict(frames=np.arange(3), priors=truth + 5.0, estimate=nan3, soft=nan3, quality=nan, ms=nan, ms_data=nan)
    metrics = score(pred, truth)
    assert metrics["e_xy_mean"] is None and metrics["frames_missing"] == 3 and metrics["ms_per_localisation"] is None
    assert metrics["ratio_theta_under_5deg"] == 0.0
    row = format_table({"RSL-Net": metrics}).splitlines()[-1]
    assert row.split()[1:] == ["-"] * 11
    drive = SimpleNamespace(name="d", satellite=SimpleNamespace(kind="osm", source="m.osm"))
    sensor = SimpleNamespace(heading_mode=SimpleNamespace(describe=lambda: "argmax alpha (paper)"))
    _print_report(EvalConfig(drive="d", out="x"), drive, sensor, {**metrics, "frames": 3}, None)
    assert capsys.readouterr().out.splitlines()[-1] == "ms per localisation: -"


def test_a_simulated_drive_with_other_radar_settings(tmp_path, monkeypatch, real_drive) -> None:
    """--radar renders a simulated drive with other settings (recorded in metrics.json); a drive
    folder's scans are real, so --radar is refused there in one line."""
    monkeypatch.setenv("RSLPF_CACHE", str(tmp_path / "cache"))
    torch.manual_seed(0)
    weights = tmp_path / "w.pt"
    export_weights(RSLNet(TINY), weights, {"name": "tiny-random"})
    args = ["--drive", "urban:3:300", "--frames", "2", "--every", "5", "--figures", "0", "--no-classical"]
    out = tmp_path / "eval"
    assert main([*args, "--weights", str(weights), "--radar", "speckle_bank=2", "--out", str(out)]) == 0
    assert json.loads((out / "metrics.json").read_text())["radar_settings"] == {"speckle_bank": 2}
    assert main([*real_drive["args"], "--radar", "speckle_bank=2", "--out", str(tmp_path / "real")]) == 2


@pytest.fixture(scope="module")
def real_drive(tmp_path_factory) -> dict:
    """A 40-frame synthetic Oxford drive whose OSM map covers only its first frames, tiny OSM weights."""
    from bad_input_cases import TINY_OSM, write_osm_square
    from oxford_folder import make_drive

    root = tmp_path_factory.mktemp("real")
    folder, truth = make_drive(root / "oxford", frames=40)
    osm = root / "partial.osm"
    write_osm_square(osm, tuple(truth[0, :2] + [8.0, 0.0]), 45.0)
    torch.manual_seed(0)
    weights = root / "tiny_osm.pt"
    export_weights(RSLNet(TINY_OSM), weights, {"name": "tiny-osm"})
    args = ["--drive", str(folder), "--map", str(osm), "--weights", str(weights), "--every", "4", "--figures", "1"]
    return {"args": [*args, "--no-classical", "--max-offset", "2"]}


def test_a_partial_map_skips_and_counts_the_trials_off_it(real_drive, tmp_path, capsys) -> None:
    out = tmp_path / "eval"
    assert main([*real_drive["args"], "--out", str(out)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "(--allow-partial skips the others)" in err[0] and not out.exists()
    assert main([*real_drive["args"], "--allow-partial", "--out", str(out)]) == 0
    captured = capsys.readouterr()
    metrics = json.loads((out / "metrics.json").read_text())
    skipped = metrics["trials_off_map"]
    assert 0 < skipped < 10 and metrics["frames_missing"] == skipped and metrics["frames"] == 10 - skipped
    warning = f"warning: {skipped} of 10 trials skipped: their crop left the map (partial.osm)"
    assert warning in captured.err.splitlines() and metrics["warnings"] == [warning.removeprefix("warning: ")]
    assert "ms per localisation:" in captured.out and not list(out.glob(".figures.*"))


@pytest.mark.parametrize("failure, status", [(ConfigError("bad scan"), 2), (KeyboardInterrupt(), 130)])
def test_a_failed_evaluation_removes_the_folder_it_made(real_drive, tmp_path, monkeypatch, failure, status) -> None:
    import rslpf.evaluate as evaluate

    def fail(*args, **kwargs):
        raise failure

    monkeypatch.setattr(evaluate, "predict", fail)
    out = tmp_path / "runs" / "eval"
    assert main([*real_drive["args"], "--allow-partial", "--out", str(out)]) == status
    assert not (tmp_path / "runs").exists()
    kept = tmp_path / "kept"
    kept.mkdir()
    assert main([*real_drive["args"], "--allow-partial", "--out", str(kept)]) == status
    assert kept.is_dir() and (kept / "config.json").is_file()
