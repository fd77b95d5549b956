"""Tests of rslpf.sim.satellite: value range, determinism, pixel convention, what it shows."""

from __future__ import annotations

import time

import numpy as np
import pytest

from rslpf.sim.satellite import SatelliteConfig, max_georef_rotation, render_satellite, world_to_image_point
from rslpf.sim.types import Area, Building, CarSet, PointSet, RoadGraph, World
from rslpf.sim.world import generate_world

HALF = 60.0


def _world(
    buildings=(), trees=None, cars_imagery=None, cars_drive=None, removed=(), new=(), growth=1.0, paved=False
) -> World:
    """A flat 120 m x 120 m test world holding only what is given."""
    graph = RoadGraph(np.zeros((0, 2)), np.zeros((0, 2), dtype=np.int64), (), np.zeros(0), np.zeros(0))
    ground = (
        (
            Area(
                np.array([[-HALF, -HALF], [HALF, -HALF], [HALF, HALF], [-HALF, HALF]]),
                "pavement",
                (0.5, 0.5, 0.5),
            ),
        )
        if paved
        else ()
    )
    return World(
        "urban",
        5,
        (-HALF, -HALF, HALF, HALF),
        tuple(buildings),
        (),
        (),
        ground,
        trees if trees is not None else PointSet.empty(),
        PointSet.empty(),
        cars_drive if cars_drive is not None else CarSet.empty(),
        cars_imagery if cars_imagery is not None else CarSet.empty(),
        graph,
        tuple(new),
        tuple(removed),
        growth,
    )


def _box(cx: float, cy: float, w: float, h: float) -> np.ndarray:
    return np.array(
        [
            [cx - w / 2, cy - h / 2],
            [cx + w / 2, cy - h / 2],
            [cx + w / 2, cy + h / 2],
            [cx - w / 2, cy + h / 2],
        ]
    )


def _red(img: np.ndarray) -> np.ndarray:
    return (img[..., 0] > img[..., 1] + 0.3) & (img[..., 0] > img[..., 2] + 0.3)


def _bright_centroid(img: np.ndarray, near: np.ndarray, window: int = 20) -> np.ndarray:
    """(row, col) centroid of a white roof within ``window`` px of ``near``, weighting each
    pixel by its brightness above the ground's (anti-aliased edge pixels count by their
    coverage; JPEG keeps luminance at full resolution, unlike colour)."""
    r0, c0 = (int(round(v)) - window for v in near)
    lum = img[r0 : r0 + 2 * window + 1, c0 : c0 + 2 * window + 1].mean(axis=2)
    w = np.clip(lum - np.median(lum), 0, None)
    w[w < 0.15] = 0.0
    rows, cols = np.indices(w.shape)
    return np.array([(w * rows).sum() + r0 * w.sum(), (w * cols).sum() + c0 * w.sum()]) / w.sum()


def _car(xy: tuple[float, float], colour: tuple[float, float, float]) -> CarSet:
    return CarSet(np.array([xy]), np.zeros(1), np.array([4.6]), np.array([1.9]), np.array([1.5]), np.array([colour]))


@pytest.fixture(scope="module")
def small_map():
    world = generate_world("urban", 2, route_length_m=800.0, extent_m=400.0)
    start = time.perf_counter()
    m = render_satellite(world, seed=9)
    print(f"\n400 m urban world rendered in {time.perf_counter() - start:.2f} s, {m.image.shape}")
    return world, m


def test_image_is_float_rgb_in_range_and_covers_the_world(small_map) -> None:
    world, m = small_map
    assert m.image.dtype == np.float32 and m.image.ndim == 3 and m.image.shape[2] == 3
    assert m.image.shape[:2] == (m.georef.height, m.georef.width)
    assert float(m.image.min()) >= 0.0 and float(m.image.max()) <= 1.0
    assert m.resolution == pytest.approx(0.8665) and m.crs == "local"
    x0, y0, x1, y1 = world.bounds
    gx0, gy0, gx1, gy1 = m.bounds
    assert gx0 == pytest.approx(x0) and gy1 == pytest.approx(y1) and gx1 >= x1 - 1e-9 and gy0 <= y0 + 1e-9
    assert gx1 - x1 < m.resolution and y0 - gy0 < m.resolution
    err = m.meta["georef_error"]
    cfg = SatelliteConfig()
    assert cfg.georef_shift_m[0] - 1e-9 <= np.hypot(err["dx_m"], err["dy_m"]) <= cfg.georef_shift_m[1] + 1e-9
    assert (
        np.radians(cfg.georef_rotation_deg[0]) - 1e-12
        <= abs(err["dtheta_rad"])
        <= np.radians(cfg.georef_rotation_deg[1])
    )
    assert m.image.std() > 0.05  # not a flat picture


def test_same_seed_same_image(small_map) -> None:
    world, m = small_map
    again = render_satellite(world, seed=9)
    other = render_satellite(world, seed=10)
    np.testing.assert_array_equal(m.image, again.image)
    assert m.meta["georef_error"] == again.meta["georef_error"]
    assert other.meta["georef_error"] != m.meta["georef_error"]
    assert np.abs(other.image - m.image).mean() > 0.01


def test_roof_lands_where_the_georeference_says() -> None:
    centroid, height = np.array([7.3, -4.1]), 10.0
    b = Building(_box(*centroid, 20.0, 12.0), height, (0.95, 0.95, 0.95), "flat", "concrete")
    world = _world([b])
    exact = render_satellite(world, config=SatelliteConfig.ideal())
    expected = exact.georef.pixel_from_world(centroid)
    np.testing.assert_allclose(_bright_centroid(exact.image, expected), expected, atol=0.1)
    # A real image: off-nadir parallax of the roof and a georeferencing error of the whole image.
    real = render_satellite(world, seed=3)
    truth = world_to_image_point(real, centroid, height)
    np.testing.assert_allclose(_bright_centroid(real.image, truth), truth, atol=0.3)
    displaced = np.hypot(*(truth - real.georef.pixel_from_world(centroid)))
    parallax = height * np.hypot(*real.meta["parallax_m_per_m"]) / real.resolution
    assert displaced > 0.3  # parallax and error are real ...
    shift = np.hypot(real.meta["georef_error"]["dx_m"], real.meta["georef_error"]["dy_m"]) / real.resolution
    assert displaced <= parallax + shift + 0.1  # ... and as large as recorded


def test_georef_rotation_moves_no_point_further_than_its_cap() -> None:
    bounds = (-3000.0, -400.0, 3000.0, 400.0)
    cap = max_georef_rotation(bounds, 8.0)
    corner = np.array([3000.0, 400.0])
    turned = np.array([[np.cos(cap), -np.sin(cap)], [np.sin(cap), np.cos(cap)]]) @ corner
    assert np.hypot(*(turned - corner)) == pytest.approx(8.0, abs=1e-9)
    assert max_georef_rotation(bounds, 1e9) == pytest.approx(np.pi)  # no cap at all
    world = _world()
    free = render_satellite(world, seed=3)
    capped = render_satellite(world, seed=3, config=SatelliteConfig(georef_rotation_max_m=0.02))
    limit = max_georef_rotation(world.bounds, 0.02)
    assert abs(free.meta["georef_error"]["dtheta_rad"]) > limit  # the draw is capped ...
    assert abs(capped.meta["georef_error"]["dtheta_rad"]) == pytest.approx(limit)
    assert np.sign(capped.meta["georef_error"]["dtheta_rad"]) == np.sign(free.meta["georef_error"]["dtheta_rad"])
    others = {k: v for k, v in free.meta["view"].items() if k != "georef_dtheta"}
    assert others == {k: v for k, v in capped.meta["view"].items() if k != "georef_dtheta"}  # ... nothing else


def test_imagery_shows_its_own_parked_cars_not_the_drives() -> None:
    world = _world(cars_imagery=_car((20.0, 0.0), (1.0, 0.0, 1.0)), cars_drive=_car((-20.0, 0.0), (0.0, 1.0, 1.0)))
    m = render_satellite(world, config=SatelliteConfig.ideal())
    img = m.image
    r_, g_, b_ = img[..., 0], img[..., 1], img[..., 2]
    magenta = (r_ - g_ > 0.2) & (b_ - g_ > 0.2)
    cyan = (g_ - r_ > 0.2) & (b_ - r_ > 0.2)
    rows, cols = np.nonzero(magenta)
    r, c = m.georef.pixel_from_world(np.array([20.0, 0.0]))
    assert len(rows) >= 3 and abs(rows.mean() - r) < 1.5 and abs(cols.mean() - c) < 1.5
    assert not cyan.any()


def test_imagery_predates_the_changes() -> None:
    old = Building(_box(-20.0, 10.0, 14.0, 10.0), 8.0, (0.9, 0.1, 0.1), "flat")
    new = Building(_box(20.0, 10.0, 14.0, 10.0), 8.0, (0.1, 0.1, 0.95), "flat")
    m = render_satellite(_world([old], removed=(0,), new=(new,)), config=SatelliteConfig.ideal())
    blue = m.image[..., 2] > m.image[..., 0] + 0.4
    assert _red(m.image).sum() > 100 and not blue.any()


def test_tree_canopies_are_shown_at_their_imagery_size() -> None:
    def canopy(growth: float) -> int:
        trees = PointSet(
            np.array([[0.0, 0.0]]), np.array([6.0]), np.array([14.0]), np.array([0.3]), np.array(["broad"])
        )
        m = render_satellite(_world(trees=trees, growth=growth, paved=True), seed=1, config=SatelliteConfig.ideal())
        img = m.image
        return int(((img[..., 1] > img[..., 2] + 0.08) & (img[..., 1] > img[..., 0] + 0.04)).sum())

    full, shrunk = canopy(1.0), canopy(1.5)
    assert full > 60
    assert shrunk / full == pytest.approx(1 / 1.5**2, abs=0.15)
