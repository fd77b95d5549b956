"""Oxford Radar RobotCar loader: real scans and CSVs, synthetic drives, bad input."""

from __future__ import annotations

import math
import sys
from pathlib import Path

import cv2
import numpy as np
import pytest
from oxford_folder import GPS_HEADER, ODO_HEADER, T0, make_drive, write_scan

from rslpf.data.oxford import (
    OXFORD_BINS,
    load_oxford_drive,
    load_scan,
    read_csv,
    read_gps,
    read_radar_odometry,
    read_radar_timestamps,
    true_north_grid_angle,
    utm_crs_from_zone,
)
from rslpf.errors import DataFormatError
from rslpf.geometry import (
    compose,
    radar_pixel_from_vehicle,
    relative,
    transform_points,
    vehicle_from_radar_pixel,
    wrap_angle,
)
from rslpf.radar.scan import polar_to_cartesian


@pytest.fixture(scope="module")
def tiny(shared_data) -> Path:
    return shared_data / "oxford_radar_tiny"


# ---------------------------------------------------------------- real files


def test_real_scans_decode(tiny):
    pngs = sorted((tiny / "radar").glob("*.png"))
    assert len(pngs) == 11
    power = []
    for p in pngs:
        s = load_scan(p)
        assert s.power.shape == (400, OXFORD_BINS) and s.power.dtype == np.float32
        assert s.range_resolution == 0.0432 and s.first_bin_range == pytest.approx(0.0216)
        assert s.timestamps.dtype == np.int64 and s.timestamps[0] == int(p.stem)  # name = sweep start
        assert np.all(np.diff(s.timestamps) > 0)
        assert 0.24e6 < s.timestamps[-1] - s.timestamps[0] < 0.26e6  # 4 Hz
        ticks = np.round(s.azimuths / (2 * np.pi) * 5600)
        assert np.all(np.diff(ticks) == 14) and s.valid.all()
        power.append(np.round(s.power * 255))
    p = np.stack(power)
    # The README's statistics of these 11 scans.
    assert p.mean() == pytest.approx(11.6, abs=0.1)
    assert np.median(p) == 6 and np.percentile(p, 99) == 74 and p.max() == 136


def test_real_csvs(tiny):
    gps = read_gps(tiny / "gps" / "gps.csv")
    assert gps.crs == "EPSG:32630" and gps.xy.shape == (2833, 2)
    assert 0.4 < np.median(gps.sigma) < 1.0
    odo = read_radar_odometry(tiny / "gt" / "radar_odometry.csv")
    raw = read_radar_odometry(tiny / "gt" / "radar_odometry.csv", mirrored=True)
    assert odo.motion.shape == (2249, 3)
    np.testing.assert_array_equal(odo.motion[:, 1], -raw.motion[:, 1])
    np.testing.assert_allclose(odo.motion[:, 2], -raw.motion[:, 2])
    assert np.all(odo.source_radar[:-1] == odo.destination_radar[1:])  # one unbroken chain
    stamps = read_radar_timestamps(tiny / "radar.timestamps")
    assert stamps.tolist() == sorted(int(p.stem) for p in (tiny / "radar").glob("*.png"))


def test_real_drive(tiny):
    d = load_oxford_drive(tiny)
    assert len(d) == 11 and d.meta["pose_source"] == "odometry" and d.meta["crs"] == "EPSG:32630"
    names = np.array([int(p.stem) for p in sorted((tiny / "radar").glob("*.png"))])
    mid = np.array([load_scan(p).timestamps[200] for p in sorted((tiny / "radar").glob("*.png"))])
    np.testing.assert_array_equal(d.timestamps, mid)  # the middle azimuth, ~121 ms after the name
    assert np.all((d.timestamps - names > 115_000) & (d.timestamps - names < 130_000))
    assert np.hypot(*(d.poses[:, :2] - d.gnss).T).max() < 1.5
    cog = d.gnss_course()
    assert np.degrees(np.abs(wrap_angle(d.poses[:, 2] - cog))).max() < 4.0
    assert np.all((d.odometry[1:, 0] > 1.5) & (d.odometry[1:, 0] < 2.6)) and d.meta["odometry_missing"] == 0
    # The heading's change follows the converted odometry (left turn: heading grows).
    turn = wrap_angle(d.poses[-1, 2] - d.poses[0, 2])
    assert turn == pytest.approx(d.odometry[1:, 2].sum(), abs=0.01) and turn > 0
    assert d.scan(4).source.endswith(f"{names[4]}.png")
    gps_only = load_oxford_drive(tiny, pose_source="gps", mid_sweep="odometry")
    np.testing.assert_allclose(gps_only.poses[:, :2], gps_only.gnss)
    assert np.abs(gps_only.timestamps - d.timestamps).max() < 5000


def _warp_score(src: np.ndarray, dst: np.ndarray, T_dst_src: np.ndarray, res: float) -> float:
    """Normalised correlation of ``dst`` with ``src`` warped onto it (see the test below)."""
    n = dst.shape[0]
    rc = np.stack(np.meshgrid(np.arange(n), np.arange(n), indexing="ij"), -1).astype(float)
    p_src = vehicle_from_radar_pixel(rc, n, res)
    p_dst = transform_points(T_dst_src, p_src)
    rc_dst = radar_pixel_from_vehicle(p_dst, n, res).astype(np.float32)
    warped = cv2.remap(dst, rc_dst[..., 1], rc_dst[..., 0], cv2.INTER_LINEAR, borderValue=0.0)
    r_src, r_dst = np.hypot(*p_src.transpose(2, 0, 1)), np.hypot(*p_dst.transpose(2, 0, 1))
    m = (r_src > 5) & (r_dst > 5) & (r_src < n * res / 2) & (r_dst < n * res / 2)
    a, b = warped[m] - warped[m].mean(), src[m] - src[m].mean()
    return float((a * b).sum() / np.sqrt((a * a).sum() * (b * b).sum()))


def test_handedness_on_real_scans(tiny):
    """Warp: with A = frame i-1 (the odometry's destination) and B = frame i (its source),
    T_AB = Drive.odometry[i] is B's pose in A's vehicle frame. The warped image is drawn on
    B's pixel grid: each B pixel's vehicle-frame point p_B is mapped to p_A = T_AB p_B
    (= R(theta) p_B + t) and takes A's Cartesian image there (bilinear). Right odometry lines
    A's static scenery up with B's image; the score is the normalised correlation of the warped
    A with B over pixels 5 m .. 76.8 m from both radars. The mirrored conversion (y and yaw
    not negated) must score lower."""
    d = load_oxford_drive(tiny)
    raw = read_radar_odometry(tiny / "gt" / "radar_odometry.csv", mirrored=True)
    pairs = zip(raw.source_radar, raw.destination_radar, strict=True)
    row = {(int(s), int(t)): k for k, (s, t) in enumerate(pairs)}
    stamps = [int(Path(d.scan_source.paths[i]).stem) for i in range(len(d))]
    res, n = 0.3, 512
    images = [polar_to_cartesian(d.scan(i), n, res).image for i in range(len(d))]
    conv, mirr = [], []
    for i in range(1, len(d)):
        mirrored = raw.motion[row[(stamps[i], stamps[i - 1])]]
        conv.append(_warp_score(images[i], images[i - 1], d.odometry[i], res))
        mirr.append(_warp_score(images[i], images[i - 1], mirrored, res))
        if abs(d.odometry[i, 2]) > 0.003:  # where the frames turn, every pair must prefer it
            assert conv[-1] > mirr[-1] + 0.005, (i, conv[-1], mirr[-1])
    assert np.mean(conv) > np.mean(mirr) + 0.02
    # Over 10 frames (1.9 deg of turn, 0.7 m of drift to the left) the gap is large.
    T_conv, T_mirr = np.zeros(3), np.zeros(3)
    for i in range(1, len(d)):
        T_conv = compose(T_conv, d.odometry[i])
        T_mirr = compose(T_mirr, raw.motion[row[(stamps[i], stamps[i - 1])]])
    far_conv = _warp_score(images[-1], images[0], T_conv, res)
    far_mirr = _warp_score(images[-1], images[0], T_mirr, res)
    print(
        f"\nhandedness NCC per pair: converted {np.round(conv, 4).tolist()}, "
        f"mirrored {np.round(mirr, 4).tolist()}; frame 0->10: {far_conv:.4f} vs {far_mirr:.4f}"
    )
    assert far_conv > far_mirr + 0.08


def test_odometry_handedness_against_gps(tiny):
    """The whole drive's odometry (2,249 rows, ~3 km), integrated and aligned to GPS in 30 s
    windows, fits the GPS track to ~1 m; the mirrored conversion curls away from it."""
    from rslpf.data.oxford import _align_chain, _integrate

    gps = read_gps(tiny / "gps" / "gps.csv")
    fits = {}
    for mirrored in (False, True):
        chain = _integrate(read_radar_odometry(tiny / "gt" / "radar_odometry.csv", mirrored=mirrored))
        _, rms = _align_chain(chain, np.arange(chain.radar.size), gps, np.zeros(3), 30e6)
        fits[mirrored] = float(np.nanmedian(rms))
    print(
        f"\nodometry vs GPS, median RMS fit in 30 s windows: converted {fits[False]:.2f} m, mirrored {fits[True]:.2f} m"
    )
    assert fits[False] < 1.5 and fits[True] > 5.0


def test_meridian_convergence():
    ll = np.array([-1.26, 51.76])
    alpha = true_north_grid_angle(ll, "EPSG:32630")
    assert math.degrees(alpha) - 90 == pytest.approx(1.37, abs=0.03)  # east of 3 W: > 0
    saved = sys.modules.get("pyproj")
    sys.modules["pyproj"] = None  # the formula without pyproj
    try:
        formula = true_north_grid_angle(ll, "EPSG:32630")
    finally:
        sys.modules["pyproj"] = saved
    assert math.degrees(formula - alpha) == pytest.approx(0.0, abs=0.01)
    assert utm_crs_from_zone("30U") == "EPSG:32630" and utm_crs_from_zone("17T") == "EPSG:32617"
    assert utm_crs_from_zone("56H") == "EPSG:32756"


# ---------------------------------------------------------------- synthetic drives


def test_synthetic_odometry_alignment_with_lever_arm(tmp_path):
    (tmp_path / "d" / "extrinsics").mkdir(parents=True)
    # SDK frame (x forward, y right, z down, yaw clockwise): radar 1.5 m ahead, 0.4 m right of the INS.
    (tmp_path / "d" / "extrinsics" / "radar.txt").write_text("1.5 0.4 -0.5 0 0.05 0.02\n")
    (tmp_path / "d" / "extrinsics" / "ins.txt").write_text("0 0 0 0 0 0\n")
    T_ins_radar = np.array([1.5, -0.4, -0.02])
    root, truth = make_drive(tmp_path / "d", T_ins_radar=T_ins_radar, gps_noise=0.3)
    d = load_oxford_drive(root)
    assert d.meta["pose_source"] == "odometry"
    np.testing.assert_allclose(d.meta["T_ins_radar"], T_ins_radar, atol=1e-12)
    e = d.poses - truth
    assert np.hypot(e[:, 0], e[:, 1]).max() < 0.3
    assert np.degrees(np.abs(wrap_angle(e[:, 2]))).max() < 0.5
    np.testing.assert_allclose(d.odometry[1:], relative(truth[:-1], truth[1:]), atol=1e-5)
    g = load_oxford_drive(root, pose_source="gps")  # noiseless course would be exact; noisy: close
    assert np.hypot(*(g.poses[:, :2] - truth[:, :2]).T).max() < 1.0


def test_synthetic_ins_heading_is_grid_heading(tmp_path):
    root, truth = make_drive(tmp_path / "d", ins=True)
    d = load_oxford_drive(root)
    assert d.meta["pose_source"] == "ins" and d.meta["convergence_deg"] == pytest.approx(1.37, abs=0.05)
    assert np.hypot(*(d.poses[:, :2] - truth[:, :2]).T).max() < 0.01
    assert np.degrees(np.abs(wrap_angle(d.poses[:, 2] - truth[:, 2]))).max() < 0.01


def test_satellite_argument(tmp_path, shared_data):
    from rslpf.data.maps import map_in_crs
    from rslpf.errors import OutsideMapError

    root, _ = make_drive(tmp_path / "d", frames=8)
    tif = shared_data / "aerial" / "rotterdam_pan1.tif"
    assert map_in_crs(tif, "EPSG:32630").crs == "EPSG:32630"  # Rotterdam is in zone 31: reprojected into 30
    with pytest.raises(OutsideMapError, match=r"rotterdam_pan1.tif covers .*EPSG:32630\) but drive d spans"):
        load_oxford_drive(root, satellite=tif)  # imagery that does not cover the drive is refused


# ---------------------------------------------------------------- bad input


def test_bad_scans(tmp_path):
    good = tmp_path / "good.png"
    write_scan(good, T0)
    corrupt = tmp_path / "corrupt.png"
    corrupt.write_bytes(b"\x89PNG\r\n\x1a\n" + bytes(range(256)) * 4)
    with pytest.raises(DataFormatError, match="corrupt.png"):
        load_scan(corrupt)
    truncated = tmp_path / "truncated.png"
    truncated.write_bytes(good.read_bytes()[: len(good.read_bytes()) // 2])
    with pytest.raises(DataFormatError, match="truncated.png.*corrupt or truncated"):
        load_scan(truncated)
    narrow = tmp_path / "narrow.png"
    write_scan(narrow, T0, bins=3000)
    with pytest.raises(DataFormatError, match="narrow.png: 3000 range bins.*expected 3768"):
        load_scan(narrow)
    assert load_scan(narrow, expected_bins=None).num_bins == 3000


def test_bad_drive_folders(tmp_path):
    (tmp_path / "empty" / "radar").mkdir(parents=True)
    with pytest.raises(DataFormatError, match="no radar scans"):
        load_oxford_drive(tmp_path / "empty")
    root, _ = make_drive(tmp_path / "d", frames=8)
    bad = sorted((root / "radar").glob("*.png"))[2]
    bad.write_bytes(bad.read_bytes()[:1000])
    with pytest.raises(DataFormatError, match=rf"frame 2: .*{bad.name}"):
        load_oxford_drive(root)
    d = load_oxford_drive(root, mid_sweep="odometry")  # decoding is lazy now...
    with pytest.raises(DataFormatError, match=rf"frame 2: .*{bad.name}"):
        d.scan(2)  # ...and the frame names itself when read
    (root / "gps" / "gps.csv").unlink()
    with pytest.raises(DataFormatError, match="no ground truth"):
        load_oxford_drive(root)


def test_bad_csvs(tmp_path):
    p = tmp_path / "gps.csv"
    p.write_text(GPS_HEADER.replace(",easting", "") + "\n")
    with pytest.raises(DataFormatError, match=r"gps.csv: line 1: missing column 'easting'"):
        read_gps(p)
    row = "{t:019d},7,51.7,-1.2,65.0,0.5,0.5,0.9,{n},620000.0,-65.0,30U"
    p.write_text("\n".join([GPS_HEADER, row.format(t=10, n=5736000.0), row.format(t=20, n="nan")]) + "\n")
    with pytest.raises(DataFormatError, match=r"gps.csv: line 3: column 'northing' is 'nan'"):
        read_gps(p)
    p.write_text(
        "\n".join([GPS_HEADER, row.format(t=20, n=1.0), row.format(t=30, n=2.0), row.format(t=25, n=3.0)]) + "\n"
    )
    with pytest.raises(DataFormatError, match=r"gps.csv: line 4: timestamps out of order"):
        read_gps(p)
    p.write_text("\n".join([GPS_HEADER, row.format(t=20, n="x1")]) + "\n")
    with pytest.raises(DataFormatError, match=r"line 2: column 'northing': not a number"):
        read_gps(p)
    p.write_text("\n".join([GPS_HEADER, "1,2,3"]) + "\n")
    with pytest.raises(DataFormatError, match=r"line 2: 3 fields, the header has 12"):
        read_gps(p)
    p.write_text("")
    with pytest.raises(DataFormatError, match="empty file"):
        read_csv(p, ("x",))
    p.write_text(GPS_HEADER + "\n\n")
    with pytest.raises(DataFormatError, match="no data rows"):
        read_gps(p)
    odo = tmp_path / "radar_odometry.csv"
    odo.write_text(ODO_HEADER.replace("yaw,", "") + "\n")
    with pytest.raises(DataFormatError, match="missing column 'yaw'"):
        read_radar_odometry(odo)
    ts = tmp_path / "radar.timestamps"
    ts.write_text("5 1\n4 1\n")
    with pytest.raises(DataFormatError, match="radar.timestamps: line 2: timestamps out of order"):
        read_radar_timestamps(ts)
