"""rslpf.data.osm: OpenStreetMap XML / PBF into metric vector features."""

from __future__ import annotations

import bz2
import gzip
import math
import re
import sys
from pathlib import Path

import numpy as np
import pytest

from rslpf.data.osm import (
    HIGHWAY_WIDTH_M,
    OsmMapData,
    highway_width,
    load_osm,
    metric_crs,
    parse_length_m,
    project_lonlat,
)
from rslpf.errors import ConfigError, DataFormatError, RslpfError

osmium = pytest.importorskip("osmium")
pyproj = pytest.importorskip("pyproj")
shapely = pytest.importorskip("shapely")

LON0, LAT0 = -1.2619, 51.7609  # node 1; the hand-computed UTM 30N value is checked below
M_PER_DEG_LAT = 111_250.0  # rough local scales: only to lay out the test map
M_PER_DEG_LON = M_PER_DEG_LAT * math.cos(math.radians(LAT0))


def lonlat(x: float, y: float) -> tuple[float, float]:
    """(lon, lat) of a point x metres east and y metres north of node 1 (roughly)."""
    return LON0 + x / M_PER_DEG_LON, LAT0 + y / M_PER_DEG_LAT


def square(first: int, x0: float, y0: float, x1: float, y1: float) -> dict[int, tuple[float, float]]:
    """Four node ids first..first+3 at the corners of a box (metres from node 1)."""
    return {first: (x0, y0), first + 1: (x1, y0), first + 2: (x1, y1), first + 3: (x0, y1)}


def chain(first: int, *points: tuple[float, float]) -> dict[int, tuple[float, float]]:
    """Node ids first, first+1, ... at ``points`` (metres from node 1)."""
    return {first + i: p for i, p in enumerate(points)}


def ring(first: int) -> list[int]:
    return [first, first + 1, first + 2, first + 3, first]


# Nodes (metres east, north of node 1), ways (node refs, tags) and relations of the test map.
NODES: dict[int, tuple[float, float]] = {
    **square(1, 0, 0, 10, 10),  # w1 building, height "12 m"
    **square(5, 20, 0, 30, 10),  # w2 building, 3 levels, height 40 ft
    **square(10, 0, 30, 30, 60),  # w10 outer of relation r1
    **square(14, 10, 40, 20, 50),  # w11 inner of relation r1
    **square(20, 50, 0, 80, 30),  # w12 old-style water outer
    **square(24, 60, 10, 70, 20),  # w13 its inner
    **chain(30, (100, 0), (110, 0), (110, 10)),  # w20 wall
    **square(33, 100, 30, 120, 50),  # w21 closed hedge around a garden
    **chain(40, (0, 100), (50, 100)),  # w30 residential, lanes=2
    **chain(42, (0, 120), (25, 120), (50, 120)),  # w31 primary, width 7.5, oneway=-1
    **chain(45, (0, 140), (50, 140)),  # w32 service bridge
    **chain(50, (200, 0), (205, 5)),  # trees
    **chain(52, (200, 20), (210, 20), (220, 20)),  # w40 tree row
    **square(55, 200, 40, 240, 80),  # w50 park
    **square(59, 300, 0, 330, 20),  # w51 parking
    **chain(63, (300, 100), (310, 100), (330, 100), (340, 100)),  # w60 footway, gap at node 9999
    **chain(67, (400, 0), (410, 0)),  # w61 building with a missing node
    **chain(70, (400, 100), (450, 100)),  # w70 tram
    **chain(72, (400, 120), (450, 120)),  # w71 abandoned railway
    **square(74, 500, 0, 520, 20),  # w80 pedestrian square (area=yes)
    **chain(78, (500, 100), (560, 100)),  # w90 river
    **chain(80, (600, 0), (610, 0), (610, 10)),  # w91 open way tagged building
}
WAYS: dict[int, tuple[list[int], dict[str, str]]] = {
    1: (ring(1), {"building": "house", "height": "12 m"}),
    2: (ring(5), {"building": "yes", "building:levels": "3", "height": "40'"}),
    10: (ring(10), {}),
    11: (ring(14), {}),
    12: (ring(20), {"natural": "water", "water": "pond"}),
    13: (ring(24), {}),
    20: ([30, 31, 32], {"barrier": "wall", "height": "2"}),
    21: (ring(33), {"barrier": "hedge", "leisure": "garden"}),
    30: ([40, 41], {"highway": "residential", "lanes": "2"}),
    31: ([42, 43, 44], {"highway": "primary", "width": "7.5", "oneway": "-1"}),
    32: ([45, 46], {"highway": "service", "bridge": "yes", "layer": "1"}),
    40: ([52, 53, 54], {"natural": "tree_row"}),
    50: (ring(55), {"leisure": "park"}),
    51: (ring(59), {"amenity": "parking", "parking": "surface"}),
    60: ([63, 64, 9999, 65, 66], {"highway": "footway"}),
    61: ([67, 68, 9998, 67], {"building": "yes"}),
    70: ([70, 71], {"railway": "tram"}),
    71: ([72, 73], {"railway": "abandoned"}),
    80: (ring(74), {"highway": "pedestrian", "area": "yes"}),
    90: ([78, 79], {"waterway": "river"}),
    91: ([80, 81, 82], {"building": "yes"}),
}
RELATIONS: dict[int, tuple[list[tuple[int, str]], dict[str, str]]] = {
    1: ([(10, "outer"), (11, "inner")], {"type": "multipolygon", "building": "university"}),
    2: ([(12, "outer"), (13, "inner")], {"type": "multipolygon"}),  # old style: tags on w12
    3: ([(9997, "outer")], {"type": "multipolygon", "building": "yes"}),  # member not in the file
}
TREE_NODES = {50, 51}


def osm_xml(bounds: bool = True, meta: bool = True, node_timestamp: str | None = None) -> str:
    """The test map as OSM XML (an Overpass-like extract when ``bounds`` and ``meta``)."""
    out = ['<?xml version="1.0" encoding="UTF-8"?>', '<osm version="0.6" generator="rslpf test">']
    if meta:
        out.append('  <meta osm_base="2015-02-25T10:15:02Z"/>')
    if bounds:
        (lo0, la0), (lo1, la1) = lonlat(-50, -50), lonlat(650, 200)
        out.append(f'  <bounds minlat="{la0:.7f}" minlon="{lo0:.7f}" maxlat="{la1:.7f}" maxlon="{lo1:.7f}"/>')
    for nid, (x, y) in NODES.items():
        lon, lat = (LON0, LAT0) if nid == 1 else lonlat(x, y)
        stamp = f' version="1" timestamp="{node_timestamp}"' if node_timestamp else ""
        attrs = f'id="{nid}" lat="{lat:.7f}" lon="{lon:.7f}"{stamp}'
        if nid in TREE_NODES:
            out.append(f'  <node {attrs}><tag k="natural" v="tree"/></node>')
        else:
            out.append(f"  <node {attrs}/>")
    for wid, (refs, tags) in WAYS.items():
        out.append(f'  <way id="{wid}">')
        out += [f'    <nd ref="{r}"/>' for r in refs]
        out += [f'    <tag k="{k}" v="{v}"/>' for k, v in tags.items()]
        out.append("  </way>")
    for rid, (members, tags) in RELATIONS.items():
        out.append(f'  <relation id="{rid}">')
        out += [f'    <member type="way" ref="{ref}" role="{role}"/>' for ref, role in members]
        out += [f'    <tag k="{k}" v="{v}"/>' for k, v in tags.items()]
        out.append("  </relation>")
    out.append("</osm>")
    return "\n".join(out) + "\n"


@pytest.fixture(scope="module")
def small_osm(tmp_path_factory: pytest.TempPathFactory) -> Path:
    path = tmp_path_factory.mktemp("osm") / "small.osm"
    path.write_text(osm_xml())
    return path


@pytest.fixture(scope="module")
def small(small_osm: Path) -> OsmMapData:
    return load_osm(small_osm)


def by_id(features: tuple, osm_id: str) -> list:
    return [f for f in features if f.osm_id == osm_id]


def expected_xy(x: float, y: float) -> np.ndarray:
    """pyproj's UTM 30N coordinates of a layout point (as written to the file, 1e-7 deg)."""
    lon, lat = lonlat(x, y)
    t = pyproj.Transformer.from_crs("EPSG:4326", "EPSG:32630", always_xy=True)
    return np.array(t.transform(round(lon, 7), round(lat, 7)))


def utm_kruger(lon: float, lat: float, zone: int) -> tuple[float, float]:
    """WGS 84 / UTM north (easting, northing) by Krueger's series to 6th order (Karney 2011),
    written out independently of pyproj."""
    a, f, k0 = 6378137.0, 1 / 298.257223563, 0.9996
    n = f / (2 - f)
    e = 2 * math.sqrt(n) / (1 + n)
    big_a = a / (1 + n) * (1 + n**2 / 4 + n**4 / 64 + n**6 / 256)
    alpha = [
        n / 2 - 2 * n**2 / 3 + 5 * n**3 / 16 + 41 * n**4 / 180 - 127 * n**5 / 288 + 7891 * n**6 / 37800,
        13 * n**2 / 48 - 3 * n**3 / 5 + 557 * n**4 / 1440 + 281 * n**5 / 630 - 1983433 * n**6 / 1935360,
        61 * n**3 / 240 - 103 * n**4 / 140 + 15061 * n**5 / 26880 + 167603 * n**6 / 181440,
        49561 * n**4 / 161280 - 179 * n**5 / 168 + 6601661 * n**6 / 7257600,
        34729 * n**5 / 80640 - 3418889 * n**6 / 1995840,
        212378941 * n**6 / 319334400,
    ]
    phi, lam = math.radians(lat), math.radians(lon - (6 * zone - 183))
    t = math.sinh(math.atanh(math.sin(phi)) - e * math.atanh(e * math.sin(phi)))
    xi_p, eta_p = math.atan2(t, math.cos(lam)), math.atanh(math.sin(lam) / math.sqrt(1 + t * t))
    xi = xi_p + sum(al * math.sin(2 * j * xi_p) * math.cosh(2 * j * eta_p) for j, al in enumerate(alpha, 1))
    eta = eta_p + sum(al * math.cos(2 * j * xi_p) * math.sinh(2 * j * eta_p) for j, al in enumerate(alpha, 1))
    return 500000.0 + k0 * big_a * eta, k0 * big_a * xi


# --------------------------------------------------------------------------- projection


def test_projection_matches_pyproj_and_a_hand_computed_utm_value() -> None:
    xy = project_lonlat(np.array([LON0, LAT0]), "EPSG:32630")
    t = pyproj.Transformer.from_crs("EPSG:4326", "EPSG:32630", always_xy=True)
    assert np.array_equal(xy, np.array(t.transform(LON0, LAT0)))
    assert np.allclose(xy, utm_kruger(LON0, LAT0, 30), rtol=0, atol=1e-6)
    assert 619_000 < xy[0] < 621_000 and 5_735_000 < xy[1] < 5_737_000
    grid = project_lonlat(np.array([[[LON0, LAT0], [-1.25, 51.76]]]), "EPSG:32630")
    assert grid.shape == (1, 2, 2) and np.allclose(grid[0, 0], xy)


def test_metric_crs_accepts_projected_metres_only() -> None:
    assert metric_crs("epsg:32630") == "EPSG:32630"
    with pytest.raises(ConfigError, match="not a projected CRS in metres"):
        metric_crs("EPSG:4326")
    with pytest.raises(ConfigError, match="not a CRS pyproj knows"):
        metric_crs("EPSG:999999")


def test_node_one_lands_where_pyproj_and_kruger_put_it(small: OsmMapData) -> None:
    (house,) = by_id(small.buildings, "w1")
    corner = house.exterior[np.argmin(np.hypot(*(house.exterior - house.exterior.min(0)).T))]
    assert np.allclose(corner, utm_kruger(LON0, LAT0, 30), rtol=0, atol=1e-6)
    assert small.crs == "EPSG:32630"


# --------------------------------------------------------------------------- the small map


def test_small_map_collections_and_metadata(small: OsmMapData, small_osm: Path) -> None:
    assert small.summary() == {
        "buildings": 3,
        "vegetation": 2,
        "parking": 1,
        "water": 1,
        "highway_areas": 1,
        "barriers": 2,
        "highways": 5,
        "railways": 1,
        "waterways": 1,
        "tree_rows": 1,
        "trees": 2,
    }
    assert small.source == small_osm.name
    assert small.timestamp == "2015-02-25T10:15:02Z"
    assert dict(small.skipped) == {
        "polygon_missing_nodes": 1,
        "polygon_not_closed": 1,
        "polygon_degenerate": 0,
        "relation_unassembled": 1,
        "line_split_at_gaps": 1,
        "line_dropped": 0,
    }
    (lo0, la0), (lo1, la1) = lonlat(-50, -50), lonlat(650, 200)
    assert np.allclose(small.bounds_lonlat, (lo0, la0, lo1, la1), atol=1e-7)
    x0, y0, x1, y1 = small.bounds
    corners = project_lonlat(np.array([(lo0, la0), (lo1, la0), (lo1, la1), (lo0, la1)]), "EPSG:32630")
    assert np.allclose((x0, y0, x1, y1), (*corners.min(0), *corners.max(0)), rtol=0, atol=0.05)
    everything = np.concatenate([p.exterior for p in small.buildings] + [ln.points for ln in small.highways])
    assert (everything >= (x0, y0)).all() and (everything <= (x1, y1)).all()


def test_buildings_heights_levels_and_relation_hole(small: OsmMapData) -> None:
    (house,) = by_id(small.buildings, "w1")
    assert house.kind == "house" and house.height_m == 12.0 and math.isnan(house.levels)
    assert house.exterior.shape == (4, 2) and house.holes == ()
    assert np.allclose(np.sort(house.exterior, 0), np.sort([expected_xy(*NODES[i]) for i in range(1, 5)], 0))
    assert house.area_m2 == pytest.approx(100, rel=0.02)  # 10 m x 10 m, laid out roughly
    (block,) = by_id(small.buildings, "w2")
    assert block.kind == "yes" and block.levels == 3.0 and block.height_m == pytest.approx(40 * 0.3048)
    (uni,) = by_id(small.buildings, "r1")
    assert uni.kind == "university" and len(uni.holes) == 1 and uni.holes[0].shape == (4, 2)
    assert uni.area_m2 == pytest.approx(900 - 100, rel=0.02)
    assert not by_id(small.buildings, "w10")  # the untagged outer way is not a building itself
    for polygon in small.buildings + small.water + small.vegetation:  # ccw exteriors, cw holes
        assert shapely.Polygon(polygon.exterior).exterior.is_ccw
        assert all(not shapely.LinearRing(h).is_ccw for h in polygon.holes)
    assert not by_id(small.buildings, "w61") and not by_id(small.buildings, "w91")


def test_old_style_multipolygon_gives_the_tagged_way_its_hole(small: OsmMapData) -> None:
    (pond,) = small.water
    assert (pond.osm_id, pond.kind, len(pond.holes)) == ("w12", "pond", 1)


def test_barriers_closed_hedge_is_also_a_garden(small: OsmMapData) -> None:
    (wall,) = by_id(small.barriers, "w20")
    assert wall.kind == "wall" and not wall.closed and wall.points.shape == (3, 2) and wall.height_m == 2.0
    (hedge,) = by_id(small.barriers, "w21")
    assert hedge.kind == "hedge" and hedge.closed and np.array_equal(hedge.points[0], hedge.points[-1])
    assert {(v.osm_id, v.kind) for v in small.vegetation} == {("w21", "garden"), ("w50", "park")}


def test_highways_widths_flags_and_gaps(small: OsmMapData) -> None:
    (residential,) = by_id(small.highways, "w30")
    assert (residential.kind, residential.width_m, residential.width_source) == ("residential", 6.5, "lanes")
    assert residential.lanes == 2 and not residential.oneway and residential.layer == 0
    (primary,) = by_id(small.highways, "w31")
    assert (primary.width_m, primary.width_source, primary.oneway) == (7.5, "tag", True)
    assert np.allclose(primary.points[0], expected_xy(*NODES[44]))  # oneway=-1: reversed to travel direction
    (service,) = by_id(small.highways, "w32")
    assert service.width_m == HIGHWAY_WIDTH_M["service"] and service.width_source == "default"
    assert service.bridge and not service.tunnel and service.layer == 1
    parts = by_id(small.highways, "w60")
    assert [p.points.shape for p in parts] == [(2, 2), (2, 2)] and not any(p.closed for p in parts)
    (square_,) = small.highway_areas
    assert (square_.osm_id, square_.kind) == ("w80", "pedestrian")
    assert not by_id(small.highways, "w80")


def test_trees_railways_water_and_parking(small: OsmMapData) -> None:
    assert small.trees.shape == (2, 2)
    assert np.allclose(small.trees, [expected_xy(*NODES[50]), expected_xy(*NODES[51])])
    (row,) = small.tree_rows
    assert row.osm_id == "w40" and row.points.shape == (3, 2)
    assert [(r.osm_id, r.kind) for r in small.railways] == [("w70", "tram")]  # abandoned w71 left out
    (river,) = small.waterways
    assert (river.kind, river.width_m, river.width_source) == ("river", 10.0, "default")
    (parking,) = small.parking
    assert (parking.osm_id, parking.kind) == ("w51", "surface")


def test_disused_railways_on_request(small_osm: Path) -> None:
    data = load_osm(small_osm, include_disused_railways=True)
    assert sorted(r.kind for r in data.railways) == ["abandoned", "tram"]


def test_explicit_crs(small_osm: Path, small: OsmMapData) -> None:
    same = load_osm(small_osm, crs="EPSG:32630")
    assert same.crs == "EPSG:32630" and np.array_equal(same.trees, small.trees)
    other = load_osm(small_osm, crs="EPSG:32631")
    assert other.crs == "EPSG:32631" and not np.allclose(other.trees, small.trees)
    with pytest.raises(ConfigError, match=r"small\.osm.*degrees"):
        load_osm(small_osm, crs=None)
    with pytest.raises(ConfigError, match=r"small\.osm.*not a projected CRS"):
        load_osm(small_osm, crs="EPSG:4326")


def test_within_keeps_what_intersects_the_box(small: OsmMapData) -> None:
    (house,) = by_id(small.buildings, "w1")
    near = small.within(house.bbox)
    assert [b.osm_id for b in near.buildings] == ["w1"] and near.summary()["highways"] == 0
    assert near.bounds == small.bounds and near.trees.shape == (0, 2)
    wider = small.within(house.bbox, margin=25.0)
    assert {b.osm_id for b in wider.buildings} == {"w1", "w2", "r1"}
    (tree,) = small.within(tuple(small.trees[0]) * 2, margin=0.5).trees
    assert np.array_equal(tree, small.trees[0])


def test_no_bounds_no_meta_falls_back_to_nodes(tmp_path: Path) -> None:
    path = tmp_path / "plain.osm"
    path.write_text(osm_xml(bounds=False, meta=False, node_timestamp="2014-01-02T03:04:05Z"))
    data = load_osm(path)
    assert data.timestamp == "2014-01-02T03:04:05Z"
    lons = [lonlat(*xy)[0] for nid, xy in NODES.items() if nid != 1] + [LON0]
    assert data.bounds_lonlat[0] == pytest.approx(min(lons), abs=1e-7)
    path.write_text(osm_xml(bounds=False, meta=False))
    assert load_osm(path).timestamp is None


def test_pbf_gives_the_same_features(tmp_path: Path, small_osm: Path, small: OsmMapData) -> None:
    pbf = tmp_path / "small.osm.pbf"
    header = osmium.io.Header()
    (lo0, la0), (lo1, la1) = lonlat(-50, -50), lonlat(650, 200)
    header.add_box(osmium.osm.Box(osmium.osm.Location(lo0, la0), osmium.osm.Location(lo1, la1)))
    header.set("osmosis_replication_timestamp", "2015-02-25T10:15:02Z")
    try:
        with osmium.SimpleWriter(str(pbf), header=header) as writer:
            for obj in osmium.FileProcessor(str(small_osm)):
                writer.add(obj)
    except (RuntimeError, AttributeError, TypeError) as exc:
        pytest.skip(f"this pyosmium cannot write .osm.pbf ({exc})")
    data = load_osm(pbf)
    assert data.summary() == small.summary() and dict(data.skipped) == dict(small.skipped)
    assert data.timestamp == small.timestamp
    assert np.allclose(data.bounds, small.bounds, atol=1e-3)
    for name in ("buildings", "water", "vegetation"):
        for a, b in zip(getattr(data, name), getattr(small, name), strict=True):
            assert a.osm_id == b.osm_id and np.array_equal(a.exterior, b.exterior) and len(a.holes) == len(b.holes)
    for a, b in zip(data.highways, small.highways, strict=True):
        assert (a.osm_id, a.width_m) == (b.osm_id, b.width_m) and np.array_equal(a.points, b.points)


@pytest.mark.parametrize("suffix", [".osm.gz", ".osm.bz2"])
def test_compressed_xml(tmp_path: Path, small: OsmMapData, suffix: str) -> None:
    path = tmp_path / f"small{suffix}"
    path.write_bytes((gzip.compress if suffix.endswith("gz") else bz2.compress)(osm_xml().encode()))
    data = load_osm(path)
    assert data.summary() == small.summary() and data.timestamp == small.timestamp
    assert np.array_equal(data.trees, small.trees)


# --------------------------------------------------------------------------- tags


@pytest.mark.parametrize(
    ("text", "metres"),
    [
        ("12", 12.0),
        ("12 m", 12.0),
        ("12.5m", 12.5),
        ("7,5", 7.5),
        ("40'", 12.192),
        ("5'6\"", 1.6764),
        ("10 ft", 3.048),
        ("", math.nan),
        (None, math.nan),
        ("~12", math.nan),
        ("10;12", math.nan),
    ],
)
def test_parse_length_m(text: str | None, metres: float) -> None:
    got = parse_length_m(text)
    assert (math.isnan(got) and math.isnan(metres)) or got == pytest.approx(metres)


def test_highway_width_precedence() -> None:
    assert highway_width("primary", {"width": "9 m", "lanes": "2"}) == (9.0, "tag")
    assert highway_width("primary", {"width": "wide", "lanes": "3"}) == (9.75, "lanes")
    assert highway_width("footway", {}) == (2.0, "default")
    assert highway_width("raceway", {}) == (3.0, "default")


# --------------------------------------------------------------------------- bad input


@pytest.mark.parametrize(
    ("name", "content", "what"),
    [
        ("truncated.osm", None, "not a readable OpenStreetMap file"),
        ("random.osm", bytes(range(256)) * 8, "not a readable OpenStreetMap file"),
        ("empty.osm", b"", "empty"),
        ("page.osm", b"<!DOCTYPE html><html><body><h1>504 Gateway Timeout</h1></body></html>\n", "HTML page"),
        ("nodes.osm", b'<?xml version="1.0"?>\n<osm version="0.6"></osm>\n', "no OSM nodes"),
        ("map.txt", None, "use .osm"),
        ("random.osm.pbf", bytes(range(256)) * 8, "not a readable OpenStreetMap file"),
    ],
)
def test_bad_files_raise_one_data_format_error(tmp_path: Path, name: str, content: bytes | None, what: str) -> None:
    path = tmp_path / name
    path.write_bytes(content if content is not None else osm_xml().encode()[:1500])
    with pytest.raises(DataFormatError, match=re.escape(name) + ".*" + re.escape(what)):
        load_osm(path)


def test_missing_dependency_names_the_extra(monkeypatch: pytest.MonkeyPatch, small_osm: Path) -> None:
    monkeypatch.setitem(sys.modules, "osmium", None)
    with pytest.raises(RslpfError, match=r"pip install rslpf\[geo\]"):
        load_osm(small_osm)


def test_missing_file(tmp_path: Path) -> None:
    with pytest.raises(DataFormatError, match=r"absent\.osm: no such OpenStreetMap file"):
        load_osm(tmp_path / "absent.osm")


# --------------------------------------------------------------------------- the real extract


def test_real_oxford_extract(shared_data: Path) -> None:
    path = shared_data / "osm" / "oxford.osm"
    if not path.is_file():
        pytest.skip(f"real test data: {path} not found (an older copy of the data folder)")
    data = load_osm(path)
    counts = data.summary()
    assert data.crs == "EPSG:32630" and data.timestamp == "2015-02-25T10:15:02Z"
    assert 900 <= counts["buildings"] <= 1100 and 60 <= counts["trees"] <= 80
    assert 300 <= counts["barriers"] <= 400 and 550 <= counts["highways"] <= 700
    assert counts["vegetation"] >= 50 and counts["parking"] >= 30
    assert sum(b.kind == "wall" for b in data.barriers) >= 300
    assert sum(len(b.holes) > 0 for b in data.buildings) >= 10  # courtyards from multipolygons
    x0, y0, x1, y1 = data.bounds
    scans = np.array([[619952, 5735853], [619961, 5735870]])  # the radar scans' area
    assert ((scans >= (x0, y0)) & (scans <= (x1, y1))).all()
    centre = shapely.Point(619956, 5735862)
    near = data.within((619956 - 160, 5735862 - 160, 619956 + 160, 5735862 + 160))
    buildings = sum(shapely.Polygon(b.exterior, b.holes).distance(centre) <= 160 for b in near.buildings)
    walls = sum(shapely.LineString(b.points).distance(centre) <= 160 for b in near.barriers if b.kind == "wall")
    trees = int((np.hypot(*(near.trees - (619956, 5735862)).T) <= 160).sum())
    assert 65 <= buildings <= 85 and 1 <= walls <= 4 and 3 <= trees <= 8
