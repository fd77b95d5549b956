"""Boreas loader: the real scan, the resolution rule, poses and bad input."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from rslpf.data.boreas import (
    BOREAS_UPGRADE_TIME_S,
    boreas_resolution,
    decode_boreas_png,
    load_boreas_drive,
    load_scan,
    radar_heading,
)
from rslpf.errors import DataFormatError
from rslpf.geometry import relative, wrap_angle
from rslpf.radar.navtech import encode_navtech_png
from rslpf.radar.scan import RadarScan

HEADER = "GPSTime,easting,northing,altitude,vel_east,vel_north,vel_up,roll,pitch,heading,angvel_z,angvel_y,angvel_x"
BEFORE = 1_606_417_230_000_000  # 2020-11-26
AFTER = 1_733_239_501_859_565  # 2024-12-03


def test_real_frame(shared_data):
    path = shared_data / "boreas_radar_frame" / "test_frame.png"
    scan, flags = decode_boreas_png(path)
    assert scan.power.shape == (400, 6848) and scan.power.dtype == np.float32
    assert scan.range_resolution == 0.04381  # the name is no timestamp: row 0's time (2024) decides
    assert scan.first_bin_range == -0.31
    assert scan.max_range == pytest.approx(-0.31 + 6847 * 0.04381)  # ~300 m
    near = scan.bin_ranges() < 2.5
    assert near.sum() == 65 and np.all(scan.power[:, near] == 0)  # bins 0..64 zeroed
    assert scan.power[:, 65].max() > 0
    assert scan.valid.all()
    assert set(np.unique(flags)) == {0, 255} and np.all(flags[::2] != flags[1::2])  # chirp flags
    assert np.all(np.diff(scan.timestamps) > 0) and 0.24e6 < np.ptp(scan.timestamps) < 0.26e6
    ticks = np.round(scan.azimuths / (2 * np.pi) * 5600)
    assert np.all(np.diff(ticks) == 14)


def test_resolution_by_date():
    assert boreas_resolution(BEFORE) == 0.0596
    assert boreas_resolution(AFTER) == 0.04381
    assert boreas_resolution(BOREAS_UPGRADE_TIME_S * 1_000_000 - 1) == 0.0596
    assert boreas_resolution(BOREAS_UPGRADE_TIME_S * 1_000_000) == 0.04381


def _write_scan(path: Path, t_mid: int, bins: int = 120) -> None:
    a = 400
    power = np.full((a, bins), 0.5, np.float32)
    scan = RadarScan(
        timestamps=t_mid + (np.arange(a, dtype=np.int64) - 199) * 625,
        azimuths=(np.arange(a) * 14 + 7) * 2 * np.pi / 5600,
        valid=np.ones(a, bool),
        power=power,
        range_resolution=0.0596,
        first_bin_range=-0.31,
    )
    encode_navtech_png(scan, path, flag=0)


def test_name_decides_resolution_and_near_bins(tmp_path):
    old, new = tmp_path / f"{BEFORE}.png", tmp_path / f"{AFTER}.png"
    _write_scan(old, BEFORE)
    _write_scan(new, BEFORE)  # row timestamps say 2020, the name says 2024: the name wins
    s_old, s_new = load_scan(old), load_scan(new)
    assert s_old.range_resolution == 0.0596 and s_new.range_resolution == 0.04381
    # range of bin i = i * res - 0.31 < 2.5 m: 48 bins at 0.0596, 65 at 0.04381
    assert np.all(s_old.power[:, :48] == 0) and np.all(s_old.power[:, 48:] > 0)
    assert np.all(s_new.power[:, :65] == 0) and np.all(s_new.power[:, 65:] > 0)
    assert s_old.valid.all()  # flag byte 0 does not mean invalid in Boreas
    forced = load_scan(old, resolution=0.1, min_range=0.0)  # only the 4 negative ranges go
    assert np.all(forced.power[:, :4] == 0) and forced.power[:, 4:].min() > 0


def _barfoot(r: float, p: float, y: float) -> np.ndarray:
    c1 = np.array([[1, 0, 0], [0, math.cos(r), math.sin(r)], [0, -math.sin(r), math.cos(r)]])
    c2 = np.array([[math.cos(p), 0, -math.sin(p)], [0, 1, 0], [math.sin(p), 0, math.cos(p)]])
    c3 = np.array([[math.cos(y), math.sin(y), 0], [-math.sin(y), math.cos(y), 0], [0, 0, 1]])
    return c1 @ c2 @ c3


def test_radar_heading_is_the_forward_axis():
    rng = np.random.default_rng(3)
    for r, p, h in rng.uniform(-np.pi, np.pi, (20, 3)) * [1, 0.2, 1]:
        c = _barfoot(r, p, h)
        assert radar_heading(r, p, h) == pytest.approx(math.atan2(c[1, 0], c[0, 0]), abs=1e-12)
    # z-down radar (roll = pi), flat: the heading column is our heading.
    assert radar_heading(np.pi, 0.0, 0.7) == pytest.approx(0.7)
    assert radar_heading(0.0, 0.0, 0.7) == pytest.approx(-0.7)  # a z-up frame would flip it


def _make_sequence(root: Path, frames: int = 5, roll: float = math.pi) -> np.ndarray:
    (root / "radar").mkdir(parents=True)
    (root / "applanix").mkdir()
    times = AFTER + np.arange(frames, dtype=np.int64) * 250_000
    theta = 0.3 + 0.02 * np.arange(frames)
    xy = np.stack([630000 + 2.0 * np.arange(frames), 4830000 + 1.0 * np.arange(frames)], 1)
    for t in times[::-1]:  # written out of order: the loader sorts by name
        _write_scan(root / "radar" / f"{t}.png", int(t))
    rows = [HEADER] + [
        f"{t},{x:.4f},{y:.4f},100.0,0,0,0,{roll},0.0,{h},0,0,0" for t, (x, y), h in zip(times, xy, theta, strict=True)
    ]
    (root / "applanix" / "radar_poses.csv").write_text("\n".join(rows) + "\n")
    return np.concatenate([xy, theta[:, None]], 1)


def test_drive(tmp_path):
    truth = _make_sequence(tmp_path / "seq")
    d = load_boreas_drive(tmp_path / "seq")
    assert len(d) == 5 and d.meta["crs"] == "EPSG:32617"
    np.testing.assert_allclose(d.poses, truth)
    np.testing.assert_array_equal(np.diff(d.timestamps), 250_000)
    np.testing.assert_allclose(d.odometry[1:], relative(truth[:-1], truth[1:]), atol=1e-12)
    assert np.isnan(d.gnss).all() and np.isnan(d.gnss_sigma).all()
    assert d.scan(2).range_resolution == 0.04381
    flipped = _make_sequence(tmp_path / "up", roll=0.0)
    e = load_boreas_drive(tmp_path / "up")
    np.testing.assert_allclose(e.poses[:, 2], wrap_angle(-flipped[:, 2]))


def test_bad_sequences(tmp_path):
    (tmp_path / "empty" / "radar").mkdir(parents=True)
    with pytest.raises(DataFormatError, match="no radar scans"):
        load_boreas_drive(tmp_path / "empty")
    _make_sequence(tmp_path / "s")
    poses = tmp_path / "s" / "applanix" / "radar_poses.csv"
    lines = poses.read_text().splitlines()
    poses.write_text("\n".join(lines[:3] + lines[4:]) + "\n")  # frame 2's row is gone
    with pytest.raises(DataFormatError, match=r"no pose row for frame 2"):
        load_boreas_drive(tmp_path / "s")
    poses.write_text("\n".join([lines[0], lines[2], lines[1]] + lines[3:]) + "\n")
    with pytest.raises(DataFormatError, match=r"radar_poses.csv: line 3: timestamps out of order"):
        load_boreas_drive(tmp_path / "s")
    poses.write_text("\n".join([lines[0].replace("heading", "yaw")] + lines[1:]) + "\n")
    with pytest.raises(DataFormatError, match="missing column 'heading'"):
        load_boreas_drive(tmp_path / "s")
    poses.write_text("\n".join(lines[:2] + [lines[2].replace("4830001.0000", "nan")] + lines[3:]) + "\n")
    with pytest.raises(DataFormatError, match=r"line 3: column 'northing' is 'nan'"):
        load_boreas_drive(tmp_path / "s")
    png = sorted((tmp_path / "s" / "radar").glob("*.png"))[1]
    png.write_bytes(png.read_bytes()[:200])
    poses.write_text("\n".join(lines) + "\n")
    d = load_boreas_drive(tmp_path / "s")
    with pytest.raises(DataFormatError, match=rf"frame 1: .*{png.name}"):
        d.scan(1)
    (tmp_path / "s" / "radar" / "notatime.png").write_bytes(b"")
    with pytest.raises(DataFormatError, match="notatime.png"):
        load_boreas_drive(tmp_path / "s")


def test_gps_time_in_seconds(tmp_path):
    truth = _make_sequence(tmp_path / "s")
    poses = tmp_path / "s" / "applanix" / "radar_poses.csv"
    lines = poses.read_text().splitlines()
    secs = [lines[0]] + [f"{int(f.split(',')[0]) / 1e6:.6f}," + f.split(",", 1)[1] for f in lines[1:]]
    poses.write_text("\n".join(secs) + "\n")
    np.testing.assert_allclose(load_boreas_drive(tmp_path / "s").poses, truth)


def test_local_positions_get_local_crs(tmp_path):
    _make_sequence(tmp_path / "s")
    poses = tmp_path / "s" / "applanix" / "radar_poses.csv"
    lines = poses.read_text().splitlines()
    local = [lines[0]] + [",".join([f.split(",")[0], "12.0", "-3.0"] + f.split(",")[3:]) for f in lines[1:]]
    poses.write_text("\n".join(local) + "\n")
    assert load_boreas_drive(tmp_path / "s").meta["crs"] == "local"
