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


def test_trajectory_figure_draws_only_the_map_under_the_tracks() -> None:
    from rslpf.evaluation.plots import _map_under
    from rslpf.geometry import RasterGeoref
    from rslpf.maps.raster import MapRaster

    # 1000 x 2000 px at 0.5 m/px: x from 100 to 1100 m, y from -300 to 200 m; pixel values = column
    image = np.broadcast_to(np.arange(2000, dtype=np.float32)[None, :, None] / 2000, (1000, 2000, 1)).copy()
    sat = MapRaster(image, RasterGeoref(100.0, 200.0, 0.5, 1000, 2000))
    xy = np.array([[300.0, 0.0], [400.0, 50.0]])
    img, (x0, x1, y0, y1) = _map_under(sat, xy, pad=10.0, max_pixels=1600)
    assert img.shape[:2] == (140, 240)  # 70 m x 120 m at full resolution
    assert (x0, x1, y0, y1) == pytest.approx((290.0, 410.0, -10.0, 60.0))
    assert img[0, 0, 0] == pytest.approx(380 / 2000)  # the column of x = 290 m
    img, (x0, x1, y0, y1) = _map_under(sat, np.zeros((0, 2)), pad=10.0, max_pixels=500)
    assert max(img.shape[:2]) <= 500 and (x0, y1) == (100.0, 200.0) and x1 == pytest.approx(1100.0)
