"""Simulated drives: route, trajectory, GNSS, odometry and traffic on a simulated world.

``simulate_drive`` produces everything but the radar scans, cheaply and deterministically
from the seed; a frame's scan is cast lazily by ``SimulatedDrive.simulate_scan`` from each
azimuth's own pose, with a random stream seeded from (drive seed, frame index) so that frame
i is the same whichever frames were asked for before it.

Timing (Navtech CTS350-X): a sweep of ``azimuths`` rows every ``frame_period_us`` (4 Hz);
azimuth a of frame i is measured at epoch + i * period + round(a * period / azimuths) us,
and the frame's timestamp is the middle of its sweep (azimuth azimuths / 2).
"""

from __future__ import annotations

import logging
from dataclasses import asdict, dataclass, field
from typing import Protocol

import numpy as np

from ..errors import ConfigError
from ..radar.scan import RadarScan
from .gnss import GnssConfig, GnssTrack, canyon_index, simulate_gnss
from .odometry import OdometryConfig, simulate_odometry
from .route import Route, edge_metadata, plan_route
from .traffic import Traffic, TrafficConfig
from .trajectory import LanePath, PathConfig, SpeedConfig, Trajectory, lane_path, plan_speed
from .types import CarSet, World

__all__ = [
    "DRIVE_MODEL_VERSION",
    "DEFAULT_LENGTH_M",
    "DriveSimConfig",
    "SimulatedDrive",
    "default_config",
    "simulate_drive",
]

log = logging.getLogger(__name__)

#: Version of the drive model (route, trajectory, GNSS, odometry, traffic); caches key on it
#: together with rslpf.sim.SIM_VERSION.
DRIVE_MODEL_VERSION = "2"  # 2: urban traffic at 20 vehicles per km (6 before)
DEFAULT_LENGTH_M = {"urban": 2800.0, "highway": 6000.0}
_TAG = 0x5D217E  # keeps the drive's random streams apart from the world's
_STREAMS = {"route": 1, "speed": 2, "gnss": 3, "odometry": 4, "traffic": 5, "epoch": 6, "scan": 7}
_EPOCH_FROM_S, _EPOCH_SPAN_S = 1_546_300_800, 5 * 365 * 86_400  # 2019-01-01, five years


class RadarLike(Protocol):
    def simulate(
        self, poses: np.ndarray, timestamps: np.ndarray, rng: np.random.Generator, traffic: CarSet | None = None
    ) -> RadarScan: ...


@dataclass(frozen=True)
class DriveSimConfig:
    """Everything that shapes a simulated drive besides its world and seed."""

    path: PathConfig = PathConfig()
    speed: SpeedConfig = SpeedConfig()
    gnss: GnssConfig = GnssConfig()
    odometry: OdometryConfig = OdometryConfig()
    traffic: TrafficConfig = TrafficConfig()
    frame_period_us: int = 250_000
    azimuths: int = 400
    start_margin_m: float = 300.0  # keep a one-way route's start and end off the world's ends


def default_config(kind: str) -> DriveSimConfig:
    """The default configuration of an "urban" or "highway" drive."""
    if kind == "urban":
        return DriveSimConfig()
    if kind == "highway":
        return DriveSimConfig(
            speed=SpeedConfig(stop_probability=0.0, accel=1.2, limit_fraction=(0.9, 1.0), from_rest=False),
            traffic=TrafficConfig(density_per_km=8.0, speed_fraction=(0.75, 1.0), heavy_share_scale=2.5),
        )
    raise ConfigError(f"unknown drive kind {kind!r}: expected 'urban' or 'highway'")


def _rng(seed: int, stream: str, *extra: int) -> np.random.Generator:
    return np.random.default_rng([_TAG, int(seed), _STREAMS[stream], *extra])


@dataclass
class SimulatedDrive:
    """A simulated drive of F frames (arrays as rslpf.data.Drive holds them) and the models
    that produce its scans: the world, the trajectory at any time, the traffic."""

    kind: str
    seed: int
    requested_length_m: float
    world: World
    route: Route
    trajectory: Trajectory
    traffic: Traffic
    epoch_us: int
    timestamps: np.ndarray
    poses: np.ndarray
    gnss: GnssTrack
    odometry: np.ndarray
    config: DriveSimConfig = field(repr=False)

    def __len__(self) -> int:
        return int(self.timestamps.shape[0])

    def seconds(self, timestamps_us: np.ndarray) -> np.ndarray:
        """Times (s) since the start of the drive of UNIX microsecond timestamps."""
        return (np.asarray(timestamps_us, dtype=np.int64) - self.epoch_us) * 1e-6

    def azimuth_times(self, i: int) -> np.ndarray:
        """(A,) int64 UNIX us at which frame i's azimuths are measured."""
        c = self.config
        start = self.epoch_us + i * c.frame_period_us
        offsets = np.round(np.arange(c.azimuths) * c.frame_period_us / c.azimuths)
        return start + offsets.astype(np.int64)

    def azimuth_poses(self, i: int) -> np.ndarray:
        """(A, 3) true radar poses at frame i's azimuth times."""
        return self.trajectory.pose_at(self.seconds(self.azimuth_times(i)))

    def cars_at_frame(self, i: int) -> CarSet:
        """The moving vehicles at frame i's timestamp."""
        return self.traffic.cars_at(float(self.seconds(self.timestamps[i])))

    def scan_rng(self, i: int) -> np.random.Generator:
        """The random stream of frame i's scan: a function of (seed, i) only."""
        return _rng(self.seed, "scan", int(i))

    def simulate_scan(self, i: int, radar: RadarLike) -> RadarScan:
        """Frame i's polar scan, cast by ``radar`` from each azimuth's own pose."""
        if not 0 <= i < len(self):
            raise IndexError(f"sim:{self.kind}:{self.seed}: frame {i} out of range (0..{len(self) - 1})")
        return radar.simulate(self.azimuth_poses(i), self.azimuth_times(i), self.scan_rng(i), self.cars_at_frame(i))

    @property
    def length_m(self) -> float:
        return float(self.trajectory.path.length)

    def meta(self) -> dict:
        """Provenance and summary figures (JSON-serialisable)."""
        from . import SIM_VERSION

        g = self.gnss
        return {
            "kind": self.kind,
            "seed": int(self.seed),
            "world_seed": int(self.world.seed),
            "requested_length_m": float(self.requested_length_m),
            "path_length_m": self.length_m,
            "duration_s": float(self.trajectory.duration),
            "frames": len(self),
            "epoch_us": int(self.epoch_us),
            "closed_loop": bool(self.trajectory.path.closed),
            "route_edges": [int(e) for e in self.route.edges],
            "sim_version": SIM_VERSION,
            "drive_model_version": DRIVE_MODEL_VERSION,
            "gnss_outage_share": float(np.mean(~np.isfinite(g.xy[:, 0]))),
            "gnss_multipath_share": float(np.mean(g.multipath)),
            "mean_canyon_index": float(np.mean(g.canyon)),
            "traffic_vehicles": len(self.traffic),
            "config": asdict(self.config),
        }


def _drive_path(
    world: World, route: Route, length: float, config: DriveSimConfig, rng: np.random.Generator
) -> LanePath:
    """The stretch of the route's lane centre to drive: a whole loop, or ``length`` metres of
    a one-way route starting at a random point away from its ends."""
    _, offsets = edge_metadata(world)
    full = lane_path(world.road_graph, route, config.path, offsets)
    if route.closed:
        first = float(np.hypot(*np.diff(world.road_graph.polylines[int(route.edges[0])], axis=0).T).sum())
        start = rng.uniform(0.2, 0.6) * first
        return full.section(start, start + full.length)
    # a little extra, so that the frames (mid-sweep, whole sweeps only) still span ``length``
    # although the vehicle is at speed when the first and last sweeps begin and end.
    if full.length - length - 2 * full.ds > 40.0:
        length += 25.0
    spare = full.length - length - 2 * full.ds
    if spare < 0:
        raise ConfigError(f"world {world.seed}: route of {full.length:.0f} m is shorter than the {length:.0f} m asked")
    margin = min(config.start_margin_m, spare / 2)
    start = rng.uniform(margin, spare - margin) if spare > 2 * margin else spare / 2
    return full.section(start, start + length)


def _under_bridges(world: World, xy: np.ndarray, half_deck_m: float = 6.0) -> np.ndarray:
    """(F,) whether each position is under one of the world's bridges
    (``world.meta["bridges"]``: centre ``xy`` and the crossing road's direction)."""
    under = np.zeros(len(xy), bool)
    for bridge in world.meta.get("bridges", ()) or ():
        centre = np.asarray(bridge.get("xy", (np.nan, np.nan)), dtype=np.float64)
        along = np.asarray(bridge.get("side_road_dir", (0.0, 1.0)), dtype=np.float64)
        along = along / max(np.hypot(*along), 1e-9)
        rel = xy - centre
        across = np.abs(rel[:, 0] * along[1] - rel[:, 1] * along[0])  # distance from deck axis
        under |= (across < half_deck_m) & (np.abs(rel @ along) < 40.0)
    return under


def simulate_drive(
    kind: str,
    seed: int,
    length_m: float | None = None,
    world: World | None = None,
    config: DriveSimConfig | None = None,
) -> SimulatedDrive:
    """Simulate an "urban" loop or a "highway" run of at least ``length_m`` metres (default
    2800 urban, 6000 highway) on ``world`` (default: rslpf.sim.world.generate_world(kind,
    seed, length_m)): ground truth, GNSS, odometry and traffic; scans come lazily."""
    if kind not in DEFAULT_LENGTH_M:
        raise ConfigError(f"unknown drive kind {kind!r}: expected 'urban' or 'highway'")
    length = float(length_m if length_m is not None else DEFAULT_LENGTH_M[kind])
    if not length > 0:
        raise ConfigError(f"drive length must be positive, got {length_m!r}")
    config = config or default_config(kind)
    if world is None:
        from .world import generate_world

        world = generate_world(kind, int(seed), route_length_m=length)
    if world.kind != kind:
        raise ConfigError(f"world {world.seed} is {world.kind!r}, not {kind!r}")
    route_rng, start_rng = _rng(seed, "route"), _rng(seed, "route", 1)
    target = length
    for _ in range(5):  # the lane centre of a loop is a little shorter than its centreline
        route = plan_route(world, target, route_rng)
        path = _drive_path(world, route, length, config, start_rng)
        if path.length >= length:
            break
        target += length - path.length + 25.0
    else:
        raise ConfigError(f"world {world.seed}: no {kind} route of {length:.0f} m found")
    stops = kind == "urban"
    speed, dwell = plan_speed(path, config.speed, _rng(seed, "speed"), stops=stops)
    trajectory = Trajectory.from_speed(path, speed, dwell)
    er = _rng(seed, "epoch")
    epoch_us = int(_EPOCH_FROM_S + er.integers(_EPOCH_SPAN_S)) * 1_000_000 + int(er.integers(10**6))
    period = config.frame_period_us
    frames = int(trajectory.duration * 1e6 // period)
    if frames < 2:
        raise ConfigError(f"drive of {path.length:.0f} m lasts under two frames")
    timestamps = epoch_us + np.arange(frames, dtype=np.int64) * period + period // 2
    poses = trajectory.pose_at((timestamps - epoch_us) * 1e-6)
    dt = period * 1e-6
    canyon = canyon_index(poses[:, :2], world.buildings_at_drive())
    gnss = simulate_gnss(
        poses[:, :2], dt, canyon, _rng(seed, "gnss"), config.gnss, overhead=_under_bridges(world, poses[:, :2])
    )
    odometry = simulate_odometry(poses, dt, _rng(seed, "odometry"), config.odometry)
    one_way, offsets = edge_metadata(world)
    traffic = Traffic(
        world.road_graph,
        trajectory.duration,
        _rng(seed, "traffic"),
        config.traffic,
        ego=trajectory.pose_at,
        one_way=one_way,
        lane_offsets=offsets,
    )
    log.info("simulated %s drive %d: %.0f m, %d frames, %.0f s", kind, seed, path.length, frames, trajectory.duration)
    return SimulatedDrive(
        kind, int(seed), length, world, route, trajectory, traffic, epoch_us, timestamps, poses, gnss, odometry, config
    )
