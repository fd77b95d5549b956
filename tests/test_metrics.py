"""rslpf.evaluation.metrics: the table's figures on hand-checked examples."""

from __future__ import annotations

import numpy as np
import pytest

from rslpf.evaluation.metrics import METRIC_KEYS, ratio_under_threshold, summarise


def test_summary_of_a_north_facing_track() -> None:
    truth = np.array([[0.0, 0.0, np.pi / 2]] * 4)
    est = truth.copy()
    est[:, 0] += [1.0, -3.0, 0.0, 6.0]  # east = the vehicle's right: lateral errors
    est[:, 2] += np.radians([1.0, -2.0, 3.0, 0.0])
    s = summarise(est, truth)
    assert set(METRIC_KEYS) <= set(s)
    assert s["e_x_mean"] == pytest.approx(0.0, abs=1e-9)
    assert s["e_y_mean"] == pytest.approx(2.5)
    assert s["e_y_median"] == pytest.approx(2.0)
    assert s["e_theta_mean_deg"] == pytest.approx(1.5)
    assert s["e_xy_max"] == pytest.approx(6.0)
    assert s["within_2m"] == pytest.approx(0.5) and s["within_5m"] == pytest.approx(0.75)


def test_missing_estimates_and_heading() -> None:
    truth = np.zeros((3, 3))
    est = np.array([[1.0, 0.0, np.nan], [np.nan, np.nan, np.nan], [0.0, 2.0, np.nan]])
    s = summarise(est, truth)
    assert s["frames"] == 2 and s["frames_missing"] == 1
    assert s["e_theta_mean_deg"] is None
    assert s["e_xy_mean"] == pytest.approx(1.5)


def test_ratio_curve() -> None:
    truth = np.zeros((4, 3))
    est = np.array([[0.5, 0.5, 0.0], [1.5, 0.0, 0.0], [3.0, 0.0, 0.0], [0.1, 0.1, np.radians(10.0)]])
    r = ratio_under_threshold(est, truth, np.array([1.0, 2.0, 4.0]))
    np.testing.assert_allclose(r, [0.25, 0.5, 0.75])
