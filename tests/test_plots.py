"""Figures: every function writes a readable PNG; curves keep distinct styles."""

from __future__ import annotations

import cv2
import numpy as np
import pytest

from rslpf.evaluation.plots import (
    curve_styles,
    error_figure,
    histogram_figure,
    ratio_figure,
    stage_figure,
    trajectory_figure,
)


def _read(path) -> np.ndarray:
    img = cv2.imread(str(path))
    assert img is not None and img.ndim == 3 and min(img.shape[:2]) > 100, path
    return img


@pytest.mark.parametrize("n", [1, 10, 14, 20])
def test_curve_styles_are_distinct(n: int) -> None:
    styles = curve_styles(n)
    assert len(styles) == n
    assert len({(s["color"], s["ls"]) for s in styles}) == n


def test_ratio_and_error_figures(tmp_path) -> None:
    t = np.linspace(0.5, 20, 40)
    ratios = {f"method {k}": np.clip(t / (5 + k), 0, 1) for k in range(14)}
    _read(ratio_figure(t, ratios, tmp_path / "ratio.png", "ratio"))
    errors = {"filter": np.abs(np.sin(t)), "smoother": np.abs(np.cos(t))}
    _read(error_figure(t, errors, tmp_path / "error.png", "errors"))


def test_histogram_figure_ignores_nan(tmp_path) -> None:
    e = np.random.default_rng(0).normal(size=(50, 3))
    e[3] = np.nan
    _read(histogram_figure(e, tmp_path / "hist.png", "histogram"))


def test_stage_and_trajectory_figures(tmp_path) -> None:
    rng = np.random.default_rng(1)
    panels = {"satellite": rng.random((3, 32, 32)), "radar": rng.random((32, 32)), "e_A": rng.normal(size=(32, 32))}
    _read(stage_figure(panels, tmp_path / "stages.png", "stages"))
    xs = np.linspace(0, 100, 30)
    truth = np.stack([xs, np.sin(xs / 10), np.zeros_like(xs)], 1)
    tracks = {"ground truth": truth, "estimate": truth + 0.5}
    _read(trajectory_figure(None, tracks, tmp_path / "track.png", "drive", points={"fixes": truth[::3, :2]}))
