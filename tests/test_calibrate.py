"""rslpf.calibrate: temperatures recover a known over-confidence; HPD coverage is honest."""

from __future__ import annotations

import numpy as np
import pytest

from rslpf.sensor.calibration import coverage, fit_temperature


def test_recovers_overconfidence() -> None:
    rng = np.random.default_rng(0)
    grid = np.arange(-30, 31, 1.0)
    gx, gy = np.meshgrid(grid, grid)
    sigma, m = 4.0, 600
    centres = rng.uniform(-5, 5, (m, 2))
    truth = centres + rng.normal(0, sigma, (m, 2))  # the truth scatters with sigma about the peak
    d2 = (gx[None] - centres[:, 0, None, None]) ** 2 + (gy[None] - centres[:, 1, None, None]) ** 2
    scores = -3.0 * d2 / (2 * sigma**2)  # a network three times too confident (T = 3)
    j = np.clip(np.round(truth[:, 0] - grid[0]).astype(int), 0, grid.size - 1)
    i = np.clip(np.round(truth[:, 1] - grid[0]).astype(int), 0, grid.size - 1)
    t = fit_temperature(scores, (i, j), (1, 2))
    assert t == pytest.approx(3.0, rel=0.15)
    before, after = coverage(scores, (i, j), (1, 2), 1.0), coverage(scores, (i, j), (1, 2), t)
    assert before["in_95"] < 0.8
    assert after["in_68"] == pytest.approx(0.68, abs=0.06) and after["in_95"] == pytest.approx(0.95, abs=0.04)


def test_argmax_errors_read_the_collected_grids() -> None:
    from rslpf.sensor.calibration import argmax_errors

    grid = np.arange(-3, 4, 1.0)  # metres; rows of ``surface`` run north like grid_y
    surface = np.full((2, 7, 7), -10.0)
    surface[0, 5, 1] = 0.0  # sample 0: peak at (x, y) = (-2, 2)
    surface[1, 3, 3] = 0.0  # sample 1: peak at the prior
    deltas = np.tile(np.radians([-2.0, 0.0, 2.0]), (2, 1))
    log_alpha = np.log(np.array([[0.1, 0.2, 0.7], [0.8, 0.1, 0.1]]))
    data = dict(
        surface=surface,
        grid_x=grid,
        grid_y=grid,
        deltas=deltas,
        log_alpha=log_alpha,
        offset=np.array([[-2.0, 2.0], [3.0, 4.0]]),
        delta=np.radians([2.0, 1.0]),
    )
    out = argmax_errors(data)
    assert out["e_xy_mean"] == pytest.approx(2.5)  # 0 and 5 m
    assert out["e_theta_mean_deg"] == pytest.approx(1.5)  # 0 and 3 deg


def test_a_stored_calibration_joins_the_weights(tmp_path) -> None:
    """``rslpf.calibrate --store``: the weights again, with one more heading mode calibrated
    (and made the default), their provenance digest and model card beside them."""
    import json

    import torch
    from tiny_net import TINY

    from rslpf.calibrate import store_calibration
    from rslpf.net.checkpoint import export_weights, file_sha256, load_model, verify_sha256
    from rslpf.net.rslnet import RSLNet
    from rslpf.sensor.calibration import stored_calibration
    from rslpf.sensor.model import DEFAULT_WEIGHTS

    shipped = json.loads(DEFAULT_WEIGHTS.with_suffix(".json").read_text())
    meta = {k: v for k, v in shipped.items() if k != "sha256"}
    source, out = tmp_path / "w.pt", tmp_path / "w2.pt"
    torch.manual_seed(0)
    export_weights(RSLNet(TINY), source, meta)
    report = shipped["calibration_reports"]["top3+volume"]
    card = store_calibration(
        source, out, "orient+volume", {"temperature_xy": 2.0, "temperature_theta": 0.5}, report, True, ["a card note"]
    )
    stored = json.loads(out.with_suffix(".json").read_text())
    assert stored["sha256"] == file_sha256(out) and verify_sha256(out)
    assert stored["heading_mode"] == "orient+volume"
    assert set(stored["calibrations"]) == set(meta["calibrations"]) | {"orient+volume"}
    model, data = load_model(out)
    assert stored_calibration(data["meta"], "orient+volume").temperature_theta == 0.5
    assert stored_calibration(data["meta"], "top3+volume") == stored_calibration(meta, "top3+volume")
    source_model, original = load_model(source)
    stored_state = model.state_dict()
    for k, v in source_model.state_dict().items():
        assert torch.equal(v, stored_state[k])  # the tensors are those of the source
    assert card == out.with_suffix(".md") and "`orient+volume`" in card.read_text()
    assert "- a card note" in card.read_text() and stored["notes"][-1] == "a card note"
    assert original["meta"]["heading_mode"] == meta["heading_mode"]  # the source is unchanged
