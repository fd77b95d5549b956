"""rslpf.maps.osm and rslpf.maps.raster: OSM vectors rasterised where they are, the one map
interface (crops, coverage, shifted copies), snapping to roads."""

from __future__ import annotations

import numpy as np
import pytest

from rslpf.errors import OutsideMapError, ShapeError
from rslpf.maps.osm import OSM_CHANNELS, TREE_RADIUS_M, OsmMap, render_osm_map, road_direction, snap_to_roads
from rslpf.maps.vector import OsmLine, OsmMapData, OsmPolygon

pytest.importorskip("shapely")


def square(cx: float, cy: float, half: float) -> np.ndarray:
    return np.array([[cx - half, cy - half], [cx + half, cy - half], [cx + half, cy + half], [cx - half, cy + half]])


def features(**kw) -> OsmMapData:
    base = dict(
        crs="local", source="test", bounds=(0.0, 0.0, 100.0, 100.0), bounds_lonlat=(np.nan,) * 4, timestamp=None
    )
    return OsmMapData(**{**base, **kw})


class TestRender:
    def test_a_building_lands_where_it_is(self) -> None:
        hole = square(50.0, 50.0, 3.0)[::-1]
        data = features(buildings=(OsmPolygon(square(50.0, 50.0, 10.0), (hole,), "yes", "w1"),))
        m = render_osm_map(data, 1.0)
        b = m.image[..., OSM_CHANNELS.index("building")]
        assert m.channel_names == OSM_CHANNELS and m.kind == "osm" and m.image.shape == (100, 100, 6)
        rc = m.georef.pixel_from_world(np.array([[45.0, 55.0], [50.0, 50.0], [70.0, 50.0]])).round().astype(int)
        assert b[rc[0, 0], rc[0, 1]] == pytest.approx(1.0)  # inside the footprint
        assert b[rc[1, 0], rc[1, 1]] == pytest.approx(0.0)  # in the courtyard (a hole)
        assert b[rc[2, 0], rc[2, 1]] == pytest.approx(0.0)  # outside
        assert b.sum() == pytest.approx(20 * 20 - 6 * 6, rel=0.03)  # area in m^2 at 1 m/px
        edge = m.image[..., OSM_CHANNELS.index("building_edge")]
        assert edge.sum() == pytest.approx(80 + 24, rel=0.2)  # outline lengths, ~1 px wide

    def test_sub_pixel_placement_moves_the_mass(self) -> None:
        """Half a pixel east moves the footprint's centroid by half a pixel: vertices are placed
        to 1/16 px, not rounded to whole pixels."""
        cols = []
        for dx in (0.0, 0.5):
            m = render_osm_map(features(buildings=(OsmPolygon(square(50.0 + dx, 50.0, 8.0), (), "yes", "w"),)), 1.0)
            b = m.image[..., 0]
            cols.append(float((b.sum(0) * np.arange(b.shape[1])).sum() / b.sum()))
        assert cols[1] - cols[0] == pytest.approx(0.5, abs=0.05)

    def test_roads_are_buffered_by_their_width_and_trees_are_discs(self) -> None:
        road = OsmLine(np.array([[10.0, 30.0], [90.0, 30.0]]), "residential", "w2", width_m=8.0)
        data = features(highways=(road,), trees=np.array([[50.0, 70.0]]))
        m = render_osm_map(data, 0.5)
        r = m.image[..., OSM_CHANNELS.index("road")]
        assert r.sum() * 0.25 == pytest.approx(80.0 * 8.0, rel=0.03)
        veg = m.image[..., OSM_CHANNELS.index("vegetation")]
        assert veg.sum() * 0.25 == pytest.approx(np.pi * TREE_RADIUS_M**2, rel=0.05)
        assert m.features is data and m.meta["osm_counts"]["highways"] == 1

    def test_bad_resolution_and_empty_bounds(self) -> None:
        with pytest.raises(ShapeError, match="resolution"):
            render_osm_map(features(), 0.0)
        with pytest.raises(ShapeError, match="hold no raster"):
            render_osm_map(features(), 1.0, bounds=(0.0, 0.0, 1.0, 1.0))


class TestMapInterface:
    def test_crops_coverage_and_a_shifted_copy(self) -> None:
        m = render_osm_map(features(buildings=(OsmPolygon(square(50.0, 50.0, 5.0), (), "yes", "w"),)), 1.0)
        crop = m.crop((50.0, 50.0), 20, 1.0)
        assert crop.image.shape == (6, 20, 20) and crop.image[0, 10, 10] == pytest.approx(1.0)
        assert m.check_covers(np.array([[40.0, 40.0], [60.0, 60.0]]), "drive").all()
        with pytest.raises(OutsideMapError, match=r"test covers \[0.0, 100.0\] x \[0.0, 100.0\] m .* drive spans"):
            m.check_covers(np.array([[50.0, 50.0], [500.0, 50.0]]), "drive")
        inside = m.check_covers(np.array([[50.0, 50.0], [500.0, 50.0]]), "drive", allow_partial=True)
        assert inside.tolist() == [True, False]
        with pytest.raises(OutsideMapError):
            m.check_covers(np.array([[500.0, 50.0]]), "drive", allow_partial=True)  # none at all
        moved = m.shifted(0.0, 30.0)
        assert isinstance(moved, OsmMap) and moved.crop((50.0, 80.0), 20, 1.0).image[0, 10, 10] == pytest.approx(1.0)
        assert moved.features.buildings[0].exterior[:, 1].min() == pytest.approx(75.0)
        assert m.crop((50.0, 50.0), 20, 1.0).image[0, 10, 10] == pytest.approx(1.0)  # the original is untouched

    def test_preview_is_rgb(self) -> None:
        m = render_osm_map(features(buildings=(OsmPolygon(square(50.0, 50.0, 5.0), (), "yes", "w"),)), 1.0)
        pic = m.preview()
        assert pic.shape == (100, 100, 3) and pic.min() >= 0 and pic.max() <= 1
        assert m.preview(m.crop((50.0, 50.0), 16, 1.0).image).shape == (16, 16, 3)


def test_snap_to_roads_and_road_direction() -> None:
    road = OsmLine(np.array([[0.0, 0.0], [100.0, 0.0]]), "primary", "w", width_m=8.0)
    path = OsmLine(np.array([[0.0, 10.0], [100.0, 10.0]]), "footway", "w2", width_m=2.0)  # not drivable
    data = features(highways=(road, path))
    poses = np.array([[30.3, 12.0, np.pi - 0.1], [70.0, -5.0, 0.2]])
    snapped = snap_to_roads(poses, data)
    np.testing.assert_allclose(snapped[:, :2], [[30.0, 0.0], [70.0, 0.0]], atol=1.0)
    np.testing.assert_allclose(np.cos(snapped[:, 2]), [-1.0, 1.0], atol=1e-9)  # the road's way nearer its own
    np.testing.assert_allclose(road_direction(poses[:, :2], data), 0.0, atol=1e-12)
    assert np.isnan(road_direction(poses[:, :2], features())).all()
    np.testing.assert_array_equal(snap_to_roads(poses, features()), poses)
