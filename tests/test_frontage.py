"""rslpf.sim.frontage: front walls and hedges along a street built from a map."""

from __future__ import annotations

import numpy as np
import pytest

from rslpf.maps.vector import OsmLine, OsmMapData, OsmPolygon
from rslpf.sim.frontage import FrontageConfig, front_boundaries
from rslpf.sim.occupancy import Occupancy
from rslpf.sim.osm_world import OsmWorldConfig, world_from_osm

BOUNDS = (-200.0, -100.0, 200.0, 100.0)
ROAD = (np.array([[-200.0, 0.0], [200.0, 0.0]]), 7.0)
CROSS = (np.array([[0.0, -100.0], [0.0, 100.0]]), 6.0)


def _lateral(lines) -> np.ndarray:
    return np.concatenate([np.abs(ln.points[:, 1]) for ln in lines])


class TestFrontBoundaries:
    def test_behind_both_footways_as_the_generator_draws_them(self) -> None:
        lines = front_boundaries([ROAD], BOUNDS, np.random.default_rng(0), FrontageConfig())
        lat = _lateral(lines)
        # half the carriageway + a 1.9-2.8 m footway + 0.6 m: between 6.0 and 6.9 m of the centreline
        assert lat.min() > 3.5 + 1.9 + 0.5 and lat.max() < 3.5 + 2.8 + 0.7
        assert {ln.kind for ln in lines} <= {"wall", "hedge"}
        assert any(ln.points[0, 1] > 0 for ln in lines) and any(ln.points[0, 1] < 0 for ln in lines)
        covered = sum(np.ptp(ln.points[:, 0]) for ln in lines)
        assert 0.6 * 2 * 400 < covered < 0.9 * 2 * 400  # 85% of plots have one (15% "none")
        walls = [ln for ln in lines if ln.kind == "wall"]
        assert all(0.8 <= ln.height <= 2.0 and ln.thickness == 0.3 for ln in walls)

    def test_cut_at_a_crossing_street_and_clear_of_facades(self) -> None:
        occ = Occupancy(BOUNDS)
        house = np.array([[50.0, 7.5], [70.0, 7.5], [70.0, 20.0], [50.0, 20.0]])  # a facade at the footway
        occ.stamp_polygon(house, Occupancy.BUILDING)
        lines = front_boundaries([ROAD, CROSS], BOUNDS, np.random.default_rng(1), FrontageConfig(), occ)
        pts = np.concatenate([ln.points for ln in lines])
        along_road = pts[np.abs(pts[:, 1]) < 8]
        assert not np.any(np.abs(along_road[:, 0]) < 3.0 + 1.9)  # none across the side street's mouth
        near_house = (pts[:, 0] > 50 - 3.0) & (pts[:, 0] < 70 + 3.0) & (pts[:, 1] > 0) & (pts[:, 1] < 20)
        assert not near_house.any()
        again = front_boundaries([ROAD, CROSS], BOUNDS, np.random.default_rng(1), FrontageConfig(), occ)
        assert len(again) == len(lines)
        assert all(np.array_equal(a.points, b.points) for a, b in zip(again, lines, strict=True))


def test_the_street_world_gets_them_and_keeps_everything_else() -> None:
    pytest.importorskip("shapely")
    house = OsmPolygon(np.array([[1050.0, 1000.0], [1070.0, 1000.0], [1070.0, 1015.0], [1050.0, 1015.0]]), (),
                       "house", "w1")  # fmt: skip
    road = OsmLine(np.array([[900.0, 990.0], [1200.0, 990.0]]), "primary", "w2", width_m=7.0)
    data = OsmMapData("EPSG:32630", "t", (850.0, 900.0, 1250.0, 1100.0), (np.nan,) * 4, None,
                      buildings=(house,), highways=(road,))  # fmt: skip
    with_them, _ = world_from_osm(data, data.bounds, seed=3)
    without, _ = world_from_osm(data, data.bounds, seed=3, config=OsmWorldConfig(frontage=None))
    assert len(without.lines) == 0 and len(with_them.lines) > 10
    np.testing.assert_array_equal(with_them.poles.xy, without.poles.xy)
    np.testing.assert_array_equal(with_them.trees.xy, without.trees.xy)
    np.testing.assert_array_equal(with_them.cars_drive.xy, without.cars_drive.xy)
