"""The real street through the simulator: simulated against real scans at the same poses.

    python -m rslpf.evaluation.real_street --drive ../shared/data/oxford_radar_tiny \\
        --map ../shared/data/osm/oxford.osm --extrinsics ../shared/data/oxford_sdk_extrinsics

builds the simulator's world from the OpenStreetMap map around the drive
(``rslpf.sim.osm_world``), renders a scan at each real scan's pose (its sweep from the radar
odometry's velocity, with a snapshot of moving traffic at the simulated drives' density, none
within the drives' ego clearance) and compares the two, each pairwise statistic beside its chance level,
the same statistic against scans rendered at ``--shifts`` random places 20-60 m away:

- ``cartesian_correlation``: Pearson correlation of the two Cartesian images (forward up,
  0.65 m/px, smoothed by 1 px);
- ``first_return_agreement``: share of azimuths whose first strong return (uint8 > 60, beyond
  3 m) lies within 2 m in both, among azimuths where both have one;
- ``near_mapped_structure`` (real scans only, and per range band): share of the real scan's
  strong returns within 2 m of a mapped building outline or barrier, at the truth and with the
  map shifted (the chance level).

and, scan against scan, structure statistics: the share of strong returns more than 5 m
behind their azimuth's first, strong peaks per azimuth, the median range of strong returns,
the number of bright azimuth streaks (azimuths with over 30% of their bins above 40), and the
realism statistics of ``rslpf.sim.compare_real``. Writes ``DIR/real_street.json`` and prints
the table.
"""

from __future__ import annotations

import argparse
import time
from collections.abc import Callable
from dataclasses import asdict, dataclass, replace
from functools import partial
from itertools import pairwise
from pathlib import Path

import cv2
import numpy as np

from ..cache import write_report
from ..cli import (
    ArgumentParser,
    cli_main,
    existing_file,
    existing_folder,
    non_negative_int,
    output_folder,
    positive_int,
)
from ..data.drive import Drive, frame_velocity
from ..errors import RslpfError
from ..radar.scan import RadarScan, polar_to_cartesian
from ..sim.cars import clear_of
from ..sim.compare_real import scan_statistics, sweep_poses
from ..sim.osm_world import OsmWorldConfig, to_local, traffic_lanes, traffic_snapshot, world_from_osm
from ..sim.radar import RadarConfig, RadarSimulator, add_radar_option, radar_from_settings
from ..sim.structure import (
    RANGE_BANDS_M,
    STRONG,
    finite_mean,
    first_strong,
    strong_returns,
    structure_statistics,
    uint8_power,
)
from ..sim.traffic import TrafficConfig

__all__ = [
    "STRONG",
    "StreetScans",
    "structure_statistics",
    "pair_statistics",
    "near_structure",
    "street_scans",
    "simulated_street",
    "compare",
    "main",
]

CART_SIZE, CART_RES = 256, 0.65


def _cartesian(scan: RadarScan, velocity: np.ndarray | None) -> np.ndarray:
    img = polar_to_cartesian(scan, CART_SIZE, CART_RES, velocity=velocity).image
    return cv2.GaussianBlur(img, (0, 0), 1.0)


def pair_statistics(real: RadarScan, sim: RadarScan, velocity: np.ndarray | None) -> dict[str, float]:
    """Cartesian correlation and first-strong-return agreement of two scans."""
    a, b = _cartesian(real, velocity).ravel(), _cartesian(sim, None).ravel()
    corr = float(np.corrcoef(a, b)[0, 1]) if a.std() > 0 and b.std() > 0 else float("nan")
    (_, r_real, strong_real), (_, r_sim, strong_sim) = strong_returns(real), strong_returns(sim)
    fr, fs = first_strong(strong_real, r_real), first_strong(strong_sim, r_sim)
    both = np.isfinite(fr) & np.isfinite(fs)
    agree = float(np.mean(np.abs(fr[both] - fs[both]) <= 2.0)) if both.any() else float("nan")
    return {"cartesian_correlation": corr, "first_return_agreement": agree}


def _structure_distance(map_) -> tuple[np.ndarray, Callable[[np.ndarray], np.ndarray]]:
    """Distance (m) to the nearest mapped building outline or barrier, as a lookup of world points."""
    names = map_.channel_names
    layers = [map_.image[..., names.index(n)] for n in ("building_edge", "barrier") if n in names]
    mask = (np.max(layers, axis=0) > 0.25).astype(np.uint8)
    dist = cv2.distanceTransform(1 - mask, cv2.DIST_L2, 5) * map_.resolution

    def lookup(xy: np.ndarray) -> np.ndarray:
        rc = np.round(map_.georef.pixel_from_world(xy)).astype(int)
        ok = (rc[:, 0] >= 0) & (rc[:, 0] < dist.shape[0]) & (rc[:, 1] >= 0) & (rc[:, 1] < dist.shape[1])
        out = np.full(len(xy), np.inf)
        out[ok] = dist[rc[ok, 0], rc[ok, 1]]
        return out

    return dist, lookup


def near_structure(scan: RadarScan, pose: np.ndarray, lookup, shift: np.ndarray, near_m: float = 60.0) -> dict:
    """Share of a scan's strong returns within 2 m of mapped structure (all, and nearer and
    farther than ``near_m``), the radar at ``pose`` (world) and the map moved by ``shift``."""
    _, r, strong = strong_returns(scan)
    ai, bi = np.nonzero(strong)
    rng_m, phi = r[bi], scan.azimuths[ai]
    fwd, right = rng_m * np.cos(phi), rng_m * np.sin(phi)  # azimuth clockwise from forward
    c, s = np.cos(pose[2]), np.sin(pose[2])
    xy = np.stack([pose[0] + c * fwd + s * right, pose[1] + s * fwd - c * right], -1) - shift
    close = lookup(xy) <= 2.0
    near = rng_m < near_m

    def share(m: np.ndarray) -> float:
        return float(close[m].mean()) if m.any() else float("nan")

    return {"all": share(np.ones_like(near)), "near": share(near), "far": share(~near)}


def _shifts(rng: np.random.Generator, k: int) -> np.ndarray:
    angle, dist = rng.uniform(0, 2 * np.pi, k), rng.uniform(20.0, 60.0, k)
    return np.stack([dist * np.cos(angle), dist * np.sin(angle)], -1)


def _velocity(drive: Drive, i: int) -> np.ndarray:
    """Frame ``i``'s odometry velocity (forward m/s, lateral m/s, yaw rate rad/s); zero where unknown."""
    v = frame_velocity(drive, i)
    return v if v is not None and np.all(np.isfinite(v)) else np.zeros(3)


@dataclass(frozen=True)
class StreetScans:
    """Simulated scans of the street a real drive's OpenStreetMap map shows (``street_scans``)."""

    drive: Drive
    sim: RadarSimulator
    origin: np.ndarray
    lanes: tuple
    config: OsmWorldConfig
    seed: int

    def render(self, i: int, pose: np.ndarray, k: int = 0) -> RadarScan:
        """Frame ``i``'s scan with the radar's middle azimuth at ``pose`` (UTM x, y, heading),
        its sweep from the frame's odometry velocity, among the ``k``-th snapshot of the
        street's traffic (none within the drives' ego clearance); deterministic by (seed, i, k),
        its middle azimuth at the real scan's timestamp."""
        v = _velocity(self.drive, i)
        local = to_local(pose, self.origin)
        half = (self.sim.config.azimuths // 2) * (self.sim.config.sweep_us / self.sim.config.azimuths)
        t0 = int(self.drive.timestamps[i]) - int(round(half))
        poses, ts = sweep_poses(local, float(v[0]), float(v[2]), self.sim.config, t0)
        rng = np.random.default_rng([self.seed, i, k])
        traffic = traffic_snapshot(self.lanes, rng, self.config.traffic_per_km)
        cars = clear_of(traffic, local[:2], TrafficConfig().ego_clearance_m)
        return self.sim.simulate(poses, ts, rng, cars)


def street_scans(
    drive: Drive, seed: int = 0, config: OsmWorldConfig | None = None, radar: RadarConfig | None = None
) -> StreetScans:
    """The street within 260 m of ``drive`` (which must carry an OSM map with its features)
    built as the simulator's world (``rslpf.sim.osm_world``), ready to render at any pose."""
    features = getattr(drive.satellite, "features", None)
    if features is None or drive.satellite.kind != "osm":
        raise RslpfError(f"{drive.name}: the real street needs an OpenStreetMap map (--map FILE.osm)")
    xy = drive.poses[:, :2]
    box = (xy[:, 0].min() - 260, xy[:, 1].min() - 260, xy[:, 0].max() + 260, xy[:, 1].max() + 260)
    cfg = config or OsmWorldConfig()
    world, origin = world_from_osm(features, box, seed, cfg)
    sim = RadarSimulator(world, radar or RadarConfig())
    return StreetScans(drive, sim, origin, traffic_lanes(features, box, origin), cfg, int(seed))


def simulated_street(
    drive: Drive, seed: int = 0, config: OsmWorldConfig | None = None, radar: RadarConfig | None = None
) -> Drive:
    """``drive`` with each real scan replaced by the simulated street's scan at the same pose
    (``StreetScans.render``, the scans ``compare`` sets beside the real ones): the same poses,
    GNSS, odometry and map, so that a localisation on it measures the simulator's realism gap
    where it matters, on the real street and its real map."""
    street = street_scans(drive, seed, config, radar)
    return replace(
        drive,
        name=f"{drive.name}:simulated_street",
        scan_source=lambda i: street.render(int(i), drive.poses[int(i)], 0),
        meta=dict(drive.meta, simulated_street={"seed": int(seed), "world": street.sim.world.meta}),
    )


def compare(
    drive: Drive,
    shifts: int = 3,
    seed: int = 0,
    config: OsmWorldConfig | None = None,
    radar: RadarConfig | None = None,
) -> dict:
    """Every statistic of the module docstring for every scan of ``drive`` (which must carry an
    OSM map with its features), with the chance levels; ``radar``: the simulator's physics
    (default RadarConfig(), the current simulator version)."""
    street = street_scans(drive, seed, config, radar)
    _, lookup = _structure_distance(drive.satellite)
    rng = np.random.default_rng(seed)
    rows, real_u8, sim_u8 = [], [], []
    t0 = time.perf_counter()
    for i in range(len(drive)):
        v = _velocity(drive, i)
        real = drive.scan(i)
        render = partial(street.render, i)
        at_truth = render(drive.poses[i], 0)
        offsets = _shifts(rng, shifts)
        elsewhere = [render(drive.poses[i] + [*d, 0.0], k + 1) for k, d in enumerate(offsets)]
        chance = [pair_statistics(real, scan, v) for scan in elsewhere]
        sim_chance = [structure_statistics(scan) for scan in elsewhere]
        row = {
            "frame": i,
            **pair_statistics(real, at_truth, v),
            **{f"{k}_chance": finite_mean([c[k] for c in chance]) for k in chance[0]},
            "near_mapped_structure": near_structure(real, drive.poses[i], lookup, np.zeros(2)),
            "near_mapped_structure_chance": {
                band: finite_mean([near_structure(real, drive.poses[i], lookup, d)[band] for d in offsets])
                for band in ("all", "near", "far")
            },
            "real": structure_statistics(real),
            "sim": structure_statistics(at_truth),
            "sim_chance": {k: finite_mean([c[k] for c in sim_chance]) for k in sim_chance[0]},
        }
        rows.append(row)
        real_u8.append(uint8_power(real))
        sim_u8.append(uint8_power(at_truth))
    return {
        "drive": drive.name,
        "map": drive.satellite.source,
        "world": street.sim.world.meta,
        "radar_config": asdict(street.sim.config),
        "seconds": time.perf_counter() - t0,
        "scans": rows,
        "summary": _summary(rows),
        "realism": {"real": scan_statistics(real_u8), "sim": scan_statistics(sim_u8)},
    }


def _summary(rows: list[dict]) -> dict:
    """Means over scans; structure statistics with the simulated / real ratio, at the truth and
    at the chance renders' places."""

    def mean(key: str) -> float:
        return finite_mean([r[key] for r in rows])

    out = {k: mean(k) for k in ("cartesian_correlation", "first_return_agreement")}
    out.update({f"{k}_chance": mean(f"{k}_chance") for k in ("cartesian_correlation", "first_return_agreement")})
    for band in ("all", "near", "far"):
        out[f"near_structure_{band}"] = finite_mean([r["near_mapped_structure"][band] for r in rows])
        out[f"near_structure_{band}_chance"] = finite_mean([r["near_mapped_structure_chance"][band] for r in rows])
    for key in rows[0]["real"]:
        real = finite_mean([r["real"][key] for r in rows])
        sim = finite_mean([r["sim"][key] for r in rows])
        elsewhere = finite_mean([r["sim_chance"][key] for r in rows])
        out[f"{key}_real"], out[f"{key}_sim"], out[f"{key}_sim_chance"] = real, sim, elsewhere
        out[f"{key}_ratio"] = sim / real if real else float("nan")
        out[f"{key}_chance_ratio"] = elsewhere / real if real else float("nan")
    return out


def format_summary(s: dict) -> str:
    """The table the command prints (Markdown)."""
    lines = ["| statistic | simulated vs real, same pose | chance (sim 20-60 m away) |", "|---|---|---|"]
    lines += [
        f"| Cartesian correlation | {s['cartesian_correlation']:.3f} | {s['cartesian_correlation_chance']:.3f} |",
        f"| first strong return within 2 m | {s['first_return_agreement']:.3f} | "
        f"{s['first_return_agreement_chance']:.3f} |",
    ]
    lines += ["", "| real strong returns within 2 m of mapped structure | at the truth | map shifted (chance) |"]
    lines += ["|---|---|---|"]
    for band, name in (("all", "all ranges"), ("near", "under 60 m"), ("far", "60 m and beyond")):
        lines.append(f"| {name} | {s[f'near_structure_{band}']:.3f} | {s[f'near_structure_{band}_chance']:.3f} |")
    lines += ["", "| structure statistic | real | simulated | simulated / real | chance: sim 20-60 m away / real |"]
    lines += ["|---|---|---|---|---|"]
    names = {
        "strong_share": "share of bins strong (> 60)",
        "behind_first_share": "strong returns > 5 m behind the first",
        "peaks_per_azimuth": "strong peaks per azimuth",
        "median_strong_range_m": "median range of strong returns (m)",
        "streaks": "bright azimuth streaks per scan",
    }
    for key, name in names.items():
        lines.append(
            f"| {name} | {s[f'{key}_real']:.3f} | {s[f'{key}_sim']:.3f} | {s[f'{key}_ratio']:.2f} | "
            f"{s[f'{key}_chance_ratio']:.2f} |"
        )
    lines += ["", "| share of bins strong, by range | real | simulated | simulated / real | chance / real |"]
    lines += ["|---|---|---|---|---|"]
    for lo, hi in pairwise(RANGE_BANDS_M):
        key = f"strong_share_{lo:g}_{hi:g}m"
        lines.append(
            f"| {lo:g}-{hi:g} m | {s[f'{key}_real']:.4f} | {s[f'{key}_sim']:.4f} | {s[f'{key}_ratio']:.2f} | "
            f"{s[f'{key}_chance_ratio']:.2f} |"
        )
    return "\n".join(lines)


def osm_file(text: str) -> Path:
    """An existing OpenStreetMap file (.osm, .osm.pbf, ...): the street is built from its vectors."""
    from ..data.maps import OSM_SUFFIXES, is_osm_path

    path = existing_file(text)
    if not is_osm_path(path):
        raise argparse.ArgumentTypeError(f"{text!r}: not an OpenStreetMap file ({', '.join(OSM_SUFFIXES)})")
    return path


@cli_main
def main(argv: list[str] | None = None) -> int:
    p = ArgumentParser(prog="python -m rslpf.evaluation.real_street", description=__doc__.split("\n\n")[0])
    p.add_argument("--drive", required=True, type=existing_folder, help="a real drive folder (Oxford or Boreas)")
    p.add_argument("--map", required=True, type=osm_file, help="its OpenStreetMap file (.osm / .pbf)")
    p.add_argument(
        "--extrinsics",
        type=existing_folder,
        default=None,
        help="an Oxford drive's extrinsics folder (radar.txt, ins.txt)",
    )
    p.add_argument(
        "--shifts", type=positive_int, default=3, help="renders per scan at random places, for chance levels (>= 1)"
    )
    p.add_argument("--seed", type=non_negative_int, default=0)
    p.add_argument(
        "--no-frontage",
        action="store_true",
        help="build the street without the front walls and hedges the map lacks (the street before they came)",
    )
    add_radar_option(p)
    p.add_argument("--out", type=output_folder, default="runs/real_street", help="output folder")
    a = p.parse_args(argv)
    radar = radar_from_settings(a.radar)
    from ..data.arguments import loader_kwargs
    from ..data.drives import load_drive

    kw = loader_kwargs(str(a.drive), None if a.extrinsics is None else str(a.extrinsics), False, str(a.map))
    drive = load_drive(a.drive, map=a.map, **kw)
    config = OsmWorldConfig(frontage=None) if a.no_frontage else None
    result = compare(drive, a.shifts, a.seed, config=config, radar=radar)
    out = Path(a.out)
    out.mkdir(parents=True, exist_ok=True)
    write_report(out / "real_street.json", result)
    print(f"{drive.name}: {len(drive)} scans, the simulated street from {drive.satellite.source} ({result['world']})")
    if a.radar:
        print("radar settings: " + ", ".join(f"{k}={getattr(radar, k):g}" for k, _ in a.radar))
    print(format_summary(result["summary"]))
    print(f"wrote {out / 'real_street.json'}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
