"""Motion compensation: SE(2) exp/log, odometry -> velocity, identity at rest, simulated
fast and turning sweeps against a static one, and the sweep seam of real Oxford scans."""

from __future__ import annotations

import csv
from pathlib import Path

import cv2
import numpy as np
import pytest

from rslpf.errors import ShapeError
from rslpf.geometry import compose, se2_exp, se2_log
from rslpf.radar.motion import motion_compensate, velocity_from_odometry
from rslpf.radar.scan import polar_to_cartesian
from rslpf.sim.compare_real import street_world, sweep_poses
from rslpf.sim.radar import RadarConfig, RadarSimulator

DATA = Path(__file__).resolve().parents[1] / ".." / "shared" / "data" / "oxford_radar_tiny"


def test_se2_exp_log_roundtrip_and_integration():
    rng = np.random.default_rng(0)
    twists = rng.normal(0, [3.0, 1.0, 0.8], size=(50, 3))
    twists[0] = [2.0, 0.5, 0.0]  # straight
    np.testing.assert_allclose(se2_log(se2_exp(twists)), twists, atol=1e-9)
    # the exponential equals many small steps composed
    step = np.array([2.0, 0.3, 0.9]) / 1000
    pose = np.zeros(3)
    for _ in range(1000):
        pose = compose(pose, se2_exp(step))
    np.testing.assert_allclose(se2_exp(step * 1000), pose, atol=1e-6)


def test_velocity_from_odometry():
    np.testing.assert_allclose(velocity_from_odometry(np.array([2.5, 0.0, 0.0]), 0.25), [10.0, 0.0, 0.0])
    v = np.array([12.0, 0.4, 0.7])
    np.testing.assert_allclose(velocity_from_odometry(se2_exp(v * 0.25), 0.25), v, atol=1e-9)
    with pytest.raises(ShapeError):
        velocity_from_odometry(np.zeros(2), 0.25)
    with pytest.raises(ShapeError):
        velocity_from_odometry(np.zeros(3), 0.0)


@pytest.fixture(scope="module")
def scene():
    world = street_world(2, blocks=2, block=100.0)
    return RadarSimulator(world, RadarConfig()), np.array([0.0, -1.75, 0.0])


def test_zero_velocity_is_identity(scene):
    sim, mid = scene
    poses, ts = sweep_poses(mid, 0.0, 0.0, sim.config)
    scan = sim.simulate(poses, ts, np.random.default_rng(0))
    out = motion_compensate(scan, np.zeros(3))
    np.testing.assert_allclose(out.power, scan.power, atol=2e-4)  # float32 maps, 1/32 px remap steps
    assert (out.timestamps == scan.mid_time_us).all() and out.power.shape == scan.power.shape


def _blurred(scan, size=320, res=0.5) -> np.ndarray:
    return cv2.GaussianBlur(polar_to_cartesian(scan, size, res).image, (0, 0), 1.0)


def _corr(a: np.ndarray, b: np.ndarray) -> float:
    a, b = a - a.mean(), b - b.mean()
    return float((a * b).sum() / np.sqrt((a * a).sum() * (b * b).sum()))


@pytest.mark.parametrize("speed, yaw_rate", [(30.0, 0.0), (15.0, 0.8)])
def test_compensated_sweep_matches_static_sweep(scene, speed, yaw_rate):
    """Simulate a sweep driven at ``speed`` (and turning), and one with every azimuth at the
    middle pose: compensation to the middle time makes them agree much better."""
    sim, mid = scene
    poses, ts = sweep_poses(mid, speed, yaw_rate, sim.config)
    moving = sim.simulate(poses, ts, np.random.default_rng(5))
    static = sim.simulate(np.repeat(mid[None], sim.config.azimuths, 0), ts, np.random.default_rng(5))
    velocity = np.array([speed, 0.0, yaw_rate])
    ref = _blurred(static)
    raw = _corr(_blurred(moving), ref)
    comp = _corr(_blurred(motion_compensate(moving, velocity, int(ts[200]))), ref)
    wrong = _corr(_blurred(motion_compensate(moving, -velocity, int(ts[200]))), ref)
    print(f"\n{speed} m/s, {yaw_rate} rad/s: raw {raw:.3f}, compensated {comp:.3f}, wrong sign {wrong:.3f}")
    assert comp > raw + 0.05 and comp > 0.85
    assert wrong < raw


def _oxford_odometry() -> dict[int, tuple[np.ndarray, float]]:
    """Source radar timestamp -> (motion from the previous scan in our frame, dt s)."""
    out = {}
    with open(DATA / "gt" / "radar_odometry.csv") as f:
        for r in csv.DictReader(f):  # x forward, y right, yaw clockwise: negate y and yaw
            pose = np.array([float(r["x"]), -float(r["y"]), -float(r["yaw"])])
            dt = (int(r["source_radar_timestamp"]) - int(r["destination_radar_timestamp"])) * 1e-6
            out[int(r["source_radar_timestamp"])] = (pose, dt)
    return out


@pytest.mark.skipif(not DATA.is_dir(), reason=f"real Oxford scans not found at {DATA}")
def test_real_scans_seam_closes():
    """Azimuths 0 and 399 look the same way but 250 ms apart: at ~9 m/s the returns ahead
    disagree by ~2 m. Compensated with the odometry's velocity they agree."""
    from rslpf.radar.navtech import decode_navtech_png

    odometry = _oxford_odometry()

    def seam(scan) -> float:
        first = cv2.GaussianBlur(scan.power[:3, 200:2500].mean(0)[None], (0, 0), 3)[0]
        last = cv2.GaussianBlur(scan.power[-3:, 200:2500].mean(0)[None], (0, 0), 3)[0]
        return _corr(first, last)

    results = []
    for path in sorted((DATA / "radar").glob("*.png")):
        if int(path.stem) not in odometry:
            continue
        scan, _ = decode_navtech_png(path, 0.0432, 0.0216)
        pose, dt = odometry[int(path.stem)]
        v = velocity_from_odometry(pose, dt)
        results.append((seam(scan), seam(motion_compensate(scan, v)), seam(motion_compensate(scan, -v))))
    raw, comp, wrong = np.mean(results, axis=0)
    print(
        f"\nseam correlation over {len(results)} real scans: raw {raw:.3f}, compensated {comp:.3f}, "
        f"wrong sign {wrong:.3f}"
    )
    assert len(results) >= 8
    assert comp > raw + 0.15 and wrong < raw
    assert sum(c > r for r, c, _ in results) >= len(results) - 1
