"""Overhead imagery readers: GeoTIFF, world-file images, XYZ tiles, reprojection."""

from __future__ import annotations

import math
import sys

import cv2
import numpy as np
import pytest

rasterio = pytest.importorskip("rasterio")
pyproj = pytest.importorskip("pyproj")
from rasterio.transform import Affine  # noqa: E402

from rslpf.data.imagery import (  # noqa: E402
    WEB_MERCATOR_HALF_EXTENT,
    load_geotiff,
    load_imagery,
    load_world_file_image,
    load_xyz_tiles,
    normalise_bands,
    reproject_map,
    utm_crs,
)
from rslpf.errors import DataFormatError, RslpfError  # noqa: E402
from rslpf.maps.satellite import SatelliteMap  # noqa: E402


def _write_tif(path, data, transform, crs="EPSG:32631", point=False, nodata=None, raw_tiepoint=False, colorinterp=None):
    data = np.asarray(data)
    if data.ndim == 2:
        data = data[None]
    with rasterio.Env(GTIFF_POINT_GEO_IGNORE=raw_tiepoint):
        with rasterio.open(
            path,
            "w",
            driver="GTiff",
            width=data.shape[2],
            height=data.shape[1],
            count=data.shape[0],
            dtype=data.dtype,
            crs=crs,
            transform=transform,
            nodata=nodata,
        ) as dst:
            if point:
                dst.update_tags(AREA_OR_POINT="Point")
            if colorinterp is not None:
                dst.colorinterp = colorinterp
            dst.write(data)
    return path


# ---------------------------------------------------------------- the real Rotterdam tile


@pytest.fixture(scope="module")
def rotterdam(shared_data):
    path = shared_data / "aerial" / "rotterdam_pan1.tif"
    with rasterio.open(path) as src:
        raw = src.read(1)
    return path, load_geotiff(path), raw


def test_rotterdam_georeference(rotterdam):
    _, m, _ = rotterdam
    assert m.crs == "EPSG:32631"
    assert m.image.shape == (600, 600, 3) and m.image.dtype == np.float32
    assert m.resolution == pytest.approx(0.5, abs=1e-4)
    x0, y0, x1, y1 = m.bounds
    assert (x0, y1) == pytest.approx((593270.2919, 5747657.4159), abs=1e-3)
    assert (x1 - x0, y1 - y0) == pytest.approx((300.0, 300.0), abs=0.01)


def test_rotterdam_percentile_stretch(rotterdam):
    _, m, raw = rotterdam
    assert raw.dtype == np.uint16 and raw.max() > 255  # not 0-255 data
    lo, hi = np.percentile(raw.astype(np.float64), (2, 98))
    expected = np.clip((raw - lo) / (hi - lo), 0, 1)
    np.testing.assert_allclose(m.image[..., 0], expected, atol=1e-5)
    assert np.array_equal(m.image[..., 0], m.image[..., 2])  # grey replicated into R = G = B
    assert m.image.min() == 0.0 and m.image.max() == 1.0
    assert 0.015 < (m.image[..., 0] == 1.0).mean() < 0.03  # ~2% saturate at each end
    assert 0.015 < (m.image[..., 0] == 0.0).mean() < 0.03


def test_rotterdam_crop_at_world_point(rotterdam):
    _, m, _ = rotterdam
    row, col = 123, 456
    centre = m.georef.world_from_pixel(np.array([row, col], float))
    crop = m.crop(centre, 9)
    np.testing.assert_allclose(crop.image[:, 4, 4], m.image[row, col], atol=1e-6)
    window = m.image[row - 4 : row + 5, col - 4 : col + 5, 0]
    np.testing.assert_allclose(crop.image[0], window, atol=1e-6)
    # An even crop centred on a pixel corner: its 4 central pixels are the 4 around the corner.
    corner = centre + np.array([0.5, -0.5]) * m.resolution
    crop2 = m.crop(corner, 4)
    np.testing.assert_allclose(crop2.image[0], m.image[row - 1 : row + 3, col - 1 : col + 3, 0], atol=1e-5)


def test_rotterdam_reprojected_to_the_neighbouring_zone(rotterdam):
    path, m, _ = rotterdam
    r = load_imagery(path, crs="EPSG:32630")
    assert r.crs == "EPSG:32630"
    to30 = pyproj.Transformer.from_crs("EPSG:32631", "EPSG:32630", always_xy=True)
    # The map's centre pixel value is found at the centre's coordinates in the other zone.
    c = m.georef.world_from_pixel(np.array([300.0, 300.0]))
    c30 = np.array(to30.transform(*c))
    rc = r.georef.pixel_from_world(c30)
    np.testing.assert_allclose(
        cv2.getRectSubPix(r.image, (1, 1), (float(rc[1]), float(rc[0])))[0, 0], m.image[300, 300], atol=0.08
    )


# ---------------------------------------------------------------- GeoTIFF rules


def test_pixel_is_point_shifts_half_a_pixel(tmp_path):
    data = np.arange(16, dtype=np.uint8).reshape(4, 4)
    t = Affine(2.0, 0, 1000.0, 0, -2.0, 2000.0)
    area = load_geotiff(_write_tif(tmp_path / "area.tif", data, t))
    point = load_geotiff(_write_tif(tmp_path / "point.tif", data, t, point=True, raw_tiepoint=True))
    assert (area.georef.x_left, area.georef.y_top) == (1000.0, 2000.0)
    # PixelIsPoint: the tie point (1000, 2000) is the centre of pixel (0, 0).
    np.testing.assert_allclose(point.georef.world_from_pixel(np.zeros(2)), [1000.0, 2000.0])
    assert (point.georef.x_left, point.georef.y_top) == (999.0, 2001.0)
    # The caller's GDAL setting does not change it.
    with rasterio.Env(GTIFF_POINT_GEO_IGNORE=True):
        again = load_geotiff(tmp_path / "point.tif")
    assert (again.georef.x_left, again.georef.y_top) == (999.0, 2001.0)


def test_integer_rules_and_nodata(tmp_path):
    t = Affine(1.0, 0, 0.0, 0, -1.0, 100.0)
    small = np.array([[0, 100], [200, 250]], np.uint16)
    m = load_geotiff(_write_tif(tmp_path / "small.tif", small, t))
    np.testing.assert_allclose(m.image[..., 0], small / 255.0, atol=1e-6)  # uses the 8-bit range
    big = np.linspace(0, 4000, 100 * 100).reshape(100, 100).astype(np.uint16)
    m2 = load_geotiff(_write_tif(tmp_path / "big.tif", big, t), normalisation="dtype_max")
    np.testing.assert_allclose(m2.image[..., 0], big / 65535.0, atol=1e-6)
    big[:10] = 9
    m3 = load_geotiff(_write_tif(tmp_path / "nodata.tif", big, t, nodata=9))
    assert np.all(m3.image[:10] == 0.0)
    lo, hi = np.percentile(big[10:].astype(float), (2, 98))  # nodata takes no part in the stretch
    np.testing.assert_allclose(m3.image[50, :, 1], np.clip((big[50] - lo) / (hi - lo), 0, 1), atol=1e-5)


def test_rgb_bands_follow_colour_interpretation(tmp_path):
    from rasterio.enums import ColorInterp

    data = np.zeros((3, 4, 4), np.uint8)
    data[0], data[1], data[2] = 10, 20, 30  # stored as B, G, R
    interp = [ColorInterp.blue, ColorInterp.green, ColorInterp.red]
    path = _write_tif(tmp_path / "bgr.tif", data, Affine(1, 0, 0, 0, -1, 4), colorinterp=interp)
    np.testing.assert_allclose(load_geotiff(path).image[0, 0], np.array([30, 20, 10]) / 255.0, atol=1e-6)


def test_rotated_geotransform_is_rejected(tmp_path):
    path = _write_tif(tmp_path / "rot.tif", np.ones((4, 4), np.uint8), Affine(1, 0.2, 0, 0.2, -1, 4))
    with pytest.raises(DataFormatError, match="rotated or sheared"):
        load_geotiff(path)


def test_geographic_tiff_goes_to_its_utm_zone(tmp_path):
    res = 1e-5  # degrees, ~0.7 m east, ~1.1 m north at 51.76 N
    data = np.zeros((200, 200), np.uint8)
    data[100, 50] = 255
    t = Affine(res, 0, -1.27, 0, -res, 51.77)
    m = load_geotiff(_write_tif(tmp_path / "geo.tif", data, t, crs="EPSG:4326"))
    assert m.crs == "EPSG:32630"
    lon, lat = -1.27 + 50.5 * res, 51.77 - 100.5 * res  # the bright pixel's centre
    x, y = pyproj.Transformer.from_crs("EPSG:4326", "EPSG:32630", always_xy=True).transform(lon, lat)
    img = m.image[..., 0]
    rc = np.unravel_index(np.argmax(img), img.shape)
    err = np.hypot(*(m.georef.world_from_pixel(np.array(rc, float)) - (x, y)))
    assert err < 1.0


def test_missing_rasterio_says_how_to_install(tmp_path, monkeypatch):
    monkeypatch.setitem(sys.modules, "rasterio", None)
    path = tmp_path / "x.tif"
    path.touch()
    with pytest.raises(RslpfError, match=r"pip install rslpf\[geo\]"):
        load_geotiff(path)


def test_corrupt_tiff_names_the_file(tmp_path):
    path = tmp_path / "broken.tif"
    path.write_bytes(b"II*\x00garbage")
    with pytest.raises(DataFormatError, match="broken.tif"):
        load_geotiff(path)


def test_normalise_float_and_constant_bands():
    valid = np.ones((2, 2), bool)
    f = np.array([[[0.0, 0.5], [1.0, 0.25]]], np.float32)
    np.testing.assert_array_equal(normalise_bands(f, valid), f)
    const = np.full((1, 2, 2), 700, np.uint16)
    assert np.all(normalise_bands(const, valid) == 0.0)


# ---------------------------------------------------------------- world files


def _world_png(tmp_path, lines, name="map.png", size=(6, 8)):
    img = np.zeros(size + (3,), np.uint8)
    img[0, 0] = (0, 0, 255)  # BGR: red upper-left pixel
    cv2.imwrite(str(tmp_path / name), img)
    (tmp_path / name).with_suffix(".pgw").write_text("\n".join(str(v) for v in lines) + "\n")
    return tmp_path / name


def test_world_file_origin_is_the_centre_of_the_upper_left_pixel(tmp_path):
    path = _world_png(tmp_path, [0.5, 0.0, 0.0, -0.5, 620000.25, 5736000.75])
    m = load_world_file_image(path, crs="EPSG:32630")
    assert m.crs == "EPSG:32630"
    np.testing.assert_allclose(m.georef.world_from_pixel(np.zeros(2)), [620000.25, 5736000.75])
    assert (m.georef.x_left, m.georef.y_top) == (620000.0, 5736001.0)
    np.testing.assert_allclose(m.image[0, 0], [1.0, 0.0, 0.0])  # RGB order
    assert load_world_file_image(path).crs == "local"


def test_world_file_errors(tmp_path):
    rot = _world_png(tmp_path, [0.5, 0.1, 0.0, -0.5, 0.0, 0.0], name="rot.png")
    with pytest.raises(DataFormatError, match="rotated"):
        load_world_file_image(rot)
    bad = _world_png(tmp_path, [0.5, 0.0, "x", -0.5, 0.0, 0.0], name="bad.png")
    with pytest.raises(DataFormatError, match=r"bad\.pgw: line 3"):
        load_world_file_image(bad)
    short = _world_png(tmp_path, [0.5, 0.0, 0.0], name="short.png")
    with pytest.raises(DataFormatError, match="6 numbers"):
        load_world_file_image(short)
    lonely = tmp_path / "lonely.png"
    cv2.imwrite(str(lonely), np.zeros((4, 4), np.uint8))
    with pytest.raises(DataFormatError, match="no world file"):
        load_imagery(lonely)
    trunc = _world_png(tmp_path, [1, 0, 0, -1, 0, 0], name="trunc.png", size=(64, 64))
    trunc.write_bytes(trunc.read_bytes()[:40])
    with pytest.raises(DataFormatError, match="trunc.png"):
        load_world_file_image(trunc)


def test_world_file_prj_and_reprojection(tmp_path):
    path = _world_png(tmp_path, [1.0, 0.0, 0.0, -1.0, 593300.5, 5747600.5])
    path.with_suffix(".prj").write_text(pyproj.CRS("EPSG:32631").to_wkt())
    assert load_world_file_image(path).crs == "EPSG:32631"
    m = load_imagery(path, crs="EPSG:32630")
    assert m.crs == "EPSG:32630"


# ---------------------------------------------------------------- XYZ tiles


def _merc_pixel_lonlat(gx, gy, zoom, tile=256):
    """lon/lat of the centre of global Web-Mercator pixel (gx, gy) at ``zoom``."""
    res = 2 * WEB_MERCATOR_HALF_EXTENT / (2**zoom * tile)
    mx, my = -WEB_MERCATOR_HALF_EXTENT + (gx + 0.5) * res, WEB_MERCATOR_HALF_EXTENT - (gy + 0.5) * res
    return pyproj.Transformer.from_crs("EPSG:3857", "EPSG:4326", always_xy=True).transform(mx, my)


def test_xyz_tiles_have_ground_scale_in_utm(tmp_path):
    zoom, tile = 16, 256
    n = 2**zoom
    tx = int((-1.26 + 180) / 360 * n)
    ty = int((1 - math.asinh(math.tan(math.radians(51.76))) / math.pi) / 2 * n)
    dots = [(tx * tile + 60, ty * tile + 70), (tx * tile + 400, ty * tile + 300)]  # global pixels
    for dx in (0, 1):
        for dy in (0, 1):
            img = np.full((tile, tile, 3), 40, np.uint8)
            for gx, gy in dots:
                lx, ly = gx - (tx + dx) * tile, gy - (ty + dy) * tile
                if 2 <= lx < tile - 2 and 2 <= ly < tile - 2:
                    img[ly - 2 : ly + 3, lx - 2 : lx + 3] = 255
            (tmp_path / str(zoom) / str(tx + dx)).mkdir(parents=True, exist_ok=True)
            cv2.imwrite(str(tmp_path / str(zoom) / str(tx + dx) / f"{ty + dy}.png"), img)
    m = load_xyz_tiles(tmp_path, crs="EPSG:32630")
    assert m.crs == "EPSG:32630"
    merc_res = 2 * WEB_MERCATOR_HALF_EXTENT / (n * tile)
    lat_c = _merc_pixel_lonlat(tx * tile + 256, ty * tile + 256, zoom)[1]
    assert m.resolution == pytest.approx(merc_res * math.cos(math.radians(lat_c)), rel=2e-3)
    assert merc_res / m.resolution > 1.55  # a naive mosaic would be ~1.6x too coarse
    to_utm = pyproj.Transformer.from_crs("EPSG:4326", "EPSG:32630", always_xy=True)
    truth = np.array([to_utm.transform(*_merc_pixel_lonlat(gx, gy, zoom)) for gx, gy in dots])
    found = []
    for xy in truth:
        rc = m.georef.pixel_from_world(xy)
        r0, c0 = int(round(rc[0])), int(round(rc[1]))
        win = m.image[r0 - 8 : r0 + 9, c0 - 8 : c0 + 9, 0] - 40 / 255.0
        rr, cc = np.mgrid[r0 - 8 : r0 + 9, c0 - 8 : c0 + 9]
        w = np.clip(win, 0, None)
        centroid = np.array([(w * rr).sum(), (w * cc).sum()]) / w.sum()
        found.append(m.georef.world_from_pixel(centroid))
    found = np.array(found)
    assert np.hypot(*(found - truth).T).max() < 0.5 * m.resolution
    d_true, d_found = np.hypot(*(truth[1] - truth[0])), np.hypot(*(found[1] - found[0]))
    assert d_found == pytest.approx(d_true, rel=3e-3)
    # Dispatch, bounds and the missing-zoom error.
    assert load_imagery(tmp_path, crs="EPSG:32630").georef == m.georef
    lon, lat = _merc_pixel_lonlat(tx * tile + 10, ty * tile + 10, zoom)
    part = load_xyz_tiles(tmp_path, bounds_lonlat=(lon, lat - 1e-4, lon + 1e-4, lat))
    assert part.crs == utm_crs(lon, lat) == "EPSG:32630"
    assert part.image.shape[0] < 20
    with pytest.raises(DataFormatError, match="no tiles at zoom 3"):
        load_xyz_tiles(tmp_path, zoom=3)


def test_xyz_errors(tmp_path):
    with pytest.raises(DataFormatError, match="no zoom-level folders"):
        load_xyz_tiles(tmp_path)
    (tmp_path / "5" / "3").mkdir(parents=True)
    (tmp_path / "5" / "3" / "4.png").write_bytes(b"\x89PNG\r\n\x1a\nnope")
    with pytest.raises(DataFormatError, match="4.png"):
        load_xyz_tiles(tmp_path)


def test_reproject_map_round_trip_keeps_a_point():
    img = np.zeros((101, 101, 3), np.float32)
    img[40, 70] = 1.0
    from rslpf.geometry import RasterGeoref

    m = SatelliteMap(img, RasterGeoref(620000.0, 5736100.0, 1.0, 101, 101), crs="EPSG:32630")
    r = reproject_map(m, "EPSG:32631", resolution=1.0)
    xy30 = m.georef.world_from_pixel(np.array([40.0, 70.0]))
    xy31 = pyproj.Transformer.from_crs("EPSG:32630", "EPSG:32631", always_xy=True).transform(*xy30)
    rc = np.unravel_index(np.argmax(r.image[..., 0]), r.image.shape[:2])
    assert np.hypot(*(r.georef.world_from_pixel(np.array(rc, float)) - xy31)) < 1.0
    with pytest.raises(RslpfError, match="local"):
        reproject_map(SatelliteMap(img, m.georef), "EPSG:32631")
