"""rslpf.data.maps and the maps of drives: OSM or imagery by file, a simulated drive's OSM map,
coverage refused at the door, and weights that fit the map's kind."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
import torch
from tiny_net import TINY

from rslpf.data.drives import load_drive
from rslpf.data.maps import is_osm_path, load_map, map_in_crs
from rslpf.errors import ConfigError, DataFormatError, OutsideMapError
from rslpf.maps.osm import OSM_CHANNELS, OsmMap
from rslpf.net.rslnet import RSLNet
from rslpf.sensor.model import SensorModel

pytest.importorskip("osmium")

OSM_XML = """<?xml version='1.0' encoding='UTF-8'?>
<osm version="0.6">
  <bounds minlat="51.7700" minlon="-1.2630" maxlat="51.7720" maxlon="-1.2600"/>
  <node id="1" lat="51.7705" lon="-1.2620"/><node id="2" lat="51.7705" lon="-1.2615"/>
  <node id="3" lat="51.7708" lon="-1.2615"/><node id="4" lat="51.7708" lon="-1.2620"/>
  <node id="5" lat="51.7710" lon="-1.2628"/><node id="6" lat="51.7710" lon="-1.2602"/>
  <way id="10"><nd ref="1"/><nd ref="2"/><nd ref="3"/><nd ref="4"/><nd ref="1"/><tag k="building" v="yes"/></way>
  <way id="11"><nd ref="5"/><nd ref="6"/><tag k="highway" v="residential"/></way>
</osm>
"""


@pytest.fixture()
def osm_file(tmp_path: Path) -> Path:
    path = tmp_path / "small.osm"
    path.write_text(OSM_XML)
    return path


def test_load_map_by_suffix(osm_file: Path) -> None:
    assert is_osm_path("a.osm") and is_osm_path("b.osm.pbf") and not is_osm_path("c.tif")
    m = load_map(osm_file)
    assert isinstance(m, OsmMap) and m.crs == "EPSG:32630" and m.channel_names == OSM_CHANNELS
    assert m.image[..., OSM_CHANNELS.index("building")].sum() > 100  # a ~35 m x 33 m footprint at 1.3 m/px
    assert map_in_crs(m, "EPSG:32630") is m
    with pytest.raises(ConfigError, match="OSM map in EPSG:32630"):
        map_in_crs(m, "EPSG:32631")
    with pytest.raises(DataFormatError, match="no such map file"):
        load_map(osm_file.with_name("absent.osm"))


def test_a_simulated_drive_with_its_osm_map(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setenv("RSLPF_CACHE", str(tmp_path / "cache"))
    d = load_drive("urban:3:300", map="osm")
    assert isinstance(d.satellite, OsmMap) and d.meta["map_kind"] == "osm"
    assert d.satellite.meta["georef_error"] and d.satellite.features is not None
    again = load_drive("urban:3:300", map="osm")  # arrays from the cache, the map from the world
    np.testing.assert_array_equal(again.satellite.image, d.satellite.image)
    with pytest.raises(ConfigError, match="not both"):
        load_drive("urban:3:300", map="osm", satellite="imagery")


def test_weights_must_fit_the_map(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setenv("RSLPF_CACHE", str(tmp_path / "cache"))
    d = load_drive("urban:3:300", map="osm")
    sensor = SensorModel(RSLNet(TINY))  # imagery weights
    with pytest.raises(ConfigError, match="a map of kind 'osm', but the weights .* take imagery maps"):
        sensor.measure(d.scan(0), d.satellite, d.poses[0])
    osm_net = TINY.replace(satellite_channels=6, map_kind="osm", map_channels=OSM_CHANNELS)
    torch.manual_seed(0)
    m = SensorModel(RSLNet(osm_net)).measure(d.scan(0), d.satellite, d.poses[0])
    assert np.isfinite(m.pose).all()
    wrong = TINY.replace(satellite_channels=6, map_kind="osm", map_channels=tuple(reversed(OSM_CHANNELS)))
    with pytest.raises(ConfigError, match="channels"):
        SensorModel(RSLNet(wrong)).measure(d.scan(0), d.satellite, d.poses[0])


def test_real_drive_in_the_real_osm_map(shared_data: Path) -> None:
    osm = shared_data / "osm" / "oxford.osm"
    d = load_drive(shared_data / "oxford_radar_tiny", map=osm, extrinsics_dir=shared_data / "oxford_sdk_extrinsics")
    assert isinstance(d.satellite, OsmMap) and d.satellite.crs == d.meta["crs"] == "EPSG:32630"
    assert d.satellite.contains(d.poses[:, :2], margin=300.0).all()  # 380-620 m from every edge
    with pytest.raises(OutsideMapError, match=r"oxford.osm shifted by \(0, 5000\) m covers .* drive oxford_radar_tiny"):
        d.satellite.shifted(0.0, 5000.0).check_covers(d.poses[:, :2], "drive oxford_radar_tiny")


def test_a_map_that_does_not_cover_the_drive_is_refused(shared_data: Path, osm_file: Path) -> None:
    with pytest.raises(OutsideMapError, match=r"small.osm covers .* but drive oxford_radar_tiny spans"):
        load_drive(shared_data / "oxford_radar_tiny", map=osm_file)
