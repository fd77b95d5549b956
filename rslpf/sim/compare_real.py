"""Realism check: statistics of simulated Navtech scans beside the real Oxford ones.

    python -m rslpf.sim.compare_real [--data ../shared/data/oxford_radar_tiny]
                                     [--world urban:SEED | highway:SEED | street:SEED]
                                     [--scans N] [--image radar_compare.png]

prints, for both, the uint8 power quantiles, the share of bins above 20/40/60/80, the mean
power per tenth of the range and the lag-1 correlations along range and azimuth (mean
removed along that axis, pooled over scans), the structure statistics of
``rslpf.sim.structure`` (strong returns, returns behind the first, peaks, streaks; means over
scans), and saves a side-by-side Cartesian image. ``--radar NAME=VALUE`` (repeatable) renders
with other physics settings, for calibration.
``street:SEED`` is a small hand-made street scene (terraces, front hedges and walls, trees,
parked cars, lamps) for use without the world generator.
"""

from __future__ import annotations

import argparse
import dataclasses
import logging
import sys
import time
from collections.abc import Callable
from pathlib import Path

import cv2
import numpy as np

from ..cache import write_report
from ..cli import (
    ArgumentParser,
    cli_main,
    int_at_least,
    non_negative_float,
    non_negative_int,
    output_file,
    positive_float,
)
from ..errors import DataFormatError
from ..radar.navtech import decode_navtech_png
from ..radar.scan import RadarScan, polar_to_cartesian
from .radar import RadarConfig, RadarSimulator, add_radar_option, radar_from_settings
from .structure import finite_mean, structure_statistics, uint8_power
from .types import Area, Building, CarSet, LineFeature, PointSet, Road, RoadGraph, World

__all__ = [
    "scan_statistics",
    "mean_structure",
    "street_world",
    "road_poses",
    "sweep_poses",
    "world_spec",
    "load_world",
    "scan_count",
    "MAX_SCANS",
    "main",
]

log = logging.getLogger(__name__)


# ---------------------------------------------------------------------------- statistics
def _lag1(x: np.ndarray, axis: int) -> float:
    d = x - x.mean(axis=axis, keepdims=True)
    n = d.shape[axis]
    a, b = np.take(d, np.arange(n - 1), axis=axis), np.take(d, np.arange(1, n), axis=axis)
    return float((a * b).sum() / (d * d).sum())


def scan_statistics(powers: list[np.ndarray]) -> dict[str, float | list[float]]:
    """Figures of a list of (A, B) uint8-valued power arrays (0-255), pooled over scans."""
    p = np.stack([np.asarray(x, dtype=np.float64) for x in powers])
    d_r = p - p.mean(axis=2, keepdims=True)
    d_a = p - p.mean(axis=1, keepdims=True)
    return {
        "mean": float(p.mean()),
        "median": float(np.median(p)),
        "p99": float(np.percentile(p, 99)),
        "max": float(p.max()),
        **{f">{t}": float((p > t).mean()) for t in (20, 40, 60, 80)},
        "tenths": [float(t.mean()) for t in np.array_split(p, 10, axis=2)],
        "lag1_range": float((d_r[..., :-1] * d_r[..., 1:]).sum() / (d_r * d_r).sum()),
        "lag1_azimuth": float((d_a[:, :-1] * d_a[:, 1:]).sum() / (d_a * d_a).sum()),
    }


# ---------------------------------------------------------------------------- a street scene
def _rect(cx: float, cy: float, along: float, across: float, yaw: float) -> np.ndarray:
    c, s = np.cos(yaw), np.sin(yaw)
    local = np.array([[along, across], [-along, across], [-along, -across], [along, -across]]) / 2.0
    return np.stack([cx + c * local[:, 0] - s * local[:, 1], cy + s * local[:, 0] + c * local[:, 1]], 1)


def street_world(seed: int, blocks: int = 5, block: float = 110.0) -> World:
    """A dense residential grid: streets lined with houses behind front hedges, walls and
    fences, street trees, lamp posts and parked cars on both kerbs (world m, origin at the
    centre). Deterministic in ``seed``."""
    rng = np.random.default_rng(seed)
    half = blocks * block / 2.0
    coords = np.arange(blocks + 1) * block - half
    road_w, pave = 14.0, 3.0
    buildings, lines, roads, areas = [], [], [], []
    trees, poles, cars = [], [], []
    nodes = np.array([(x, y) for y in coords for x in coords])
    edges, polylines = [], []
    n = blocks + 1
    for i in range(n):
        for j in range(n):
            if j + 1 < n:
                edges.append((i * n + j, i * n + j + 1))
            if i + 1 < n:
                edges.append((i * n + j, (i + 1) * n + j))
    for e0, e1 in edges:
        polylines.append(np.stack([nodes[e0], nodes[e1]]))
    for pl in polylines:
        roads.append(Road(pl, road_w))
    # each street side: a row of plots (front garden, house, back garden) along the kerb
    for pl in polylines:
        p0, p1 = pl
        length = float(np.hypot(*(p1 - p0)))
        u = (p1 - p0) / length
        yaw = float(np.arctan2(u[1], u[0]))
        for side in (1.0, -1.0):
            nrm = side * np.array([-u[1], u[0]])

            def at(along: float, out: float, u=u, nrm=nrm, p0=p0) -> np.ndarray:
                return p0 + u * along + nrm * out

            kerb, front = road_w / 2.0, road_w / 2.0 + pave
            back = block / 2.0 - 1.0
            areas.append(Area(np.stack([at(0, kerb), at(length, kerb), at(length, front), at(0, front)]), "pavement"))
            areas.append(Area(np.stack([at(0, front), at(length, front), at(length, back), at(0, back)]), "garden"))
            s = front + 2.0
            while s < length - front - 8.0:
                plot = rng.uniform(14.0, 32.0)
                if rng.uniform() < 0.85:
                    width = min(plot - 3.0, rng.uniform(7.0, 16.0))
                    depth = rng.uniform(8.0, 15.0)
                    setback = rng.uniform(4.0, 18.0)
                    x0 = s + rng.uniform(1.0, plot - width - 1.0)
                    centre = at(x0 + width / 2, front + setback + depth / 2)
                    buildings.append(
                        Building(
                            _rect(*centre, width, depth, yaw),
                            rng.uniform(6, 12),
                            (0.5, 0.4, 0.4),
                            material=str(rng.choice(["brick", "brick", "brick", "concrete", "glass"])),
                        )
                    )
                if rng.uniform() < 0.4:  # a shed or garage in the back garden
                    c = at(s + rng.uniform(2, plot - 2), rng.uniform(front + 25.0, back - 3.0))
                    buildings.append(
                        Building(
                            _rect(*c, rng.uniform(2.5, 5), rng.uniform(2, 4), yaw),
                            rng.uniform(2.2, 3.0),
                            (0.4, 0.4, 0.4),
                            material="metal",
                        )
                    )
                kind = str(rng.choice(["hedge", "wall", "fence", "none"], p=[0.4, 0.3, 0.15, 0.15]))
                gate = rng.uniform(2.5, 4.0)
                if kind != "none":
                    height = {
                        "hedge": rng.uniform(1.0, 2.5),
                        "wall": rng.uniform(0.5, 1.5),
                        "fence": rng.uniform(0.9, 1.8),
                    }[kind]
                    lines.append(
                        LineFeature(
                            np.stack([at(s + gate, front + 0.5), at(s + plot, front + 0.5)]),
                            kind,
                            height,
                            0.9 if kind == "hedge" else 0.25,
                        )
                    )
                if rng.uniform() < 0.4:
                    lines.append(
                        LineFeature(
                            np.stack([at(s + plot, front + 1.0), at(s + plot, back)]),
                            "fence",
                            rng.uniform(1.2, 2.0),
                            0.1,
                        )
                    )
                for _ in range(rng.integers(0, 5)):
                    t = at(s + rng.uniform(1, plot - 1), rng.uniform(front + 1.5, back - 2))
                    trees.append((*t, rng.uniform(1.5, 4.5), rng.uniform(5, 15), rng.uniform(0.1, 0.35)))
                s += plot
            for s in np.arange(rng.uniform(5, 15), length - 5, rng.uniform(10, 20)):
                if rng.uniform() < 0.7:
                    t = at(s, kerb + 1.2)
                    trees.append((*t, rng.uniform(2.0, 4.5), rng.uniform(6, 16), rng.uniform(0.15, 0.35)))
            for s in np.arange(rng.uniform(5, 25), length - 5, 30.0):
                poles.append((*at(s, kerb + 0.4), 0.1, 7.0, 0.0, "lamp"))
                if rng.uniform() < 0.3:
                    poles.append((*at(s + 4.0, kerb + 0.3), 0.05, 2.5, 0.0, "sign"))
            s = front + 2.0
            while s < length - front - 5.0:
                if rng.uniform() < 0.65:
                    clen = rng.uniform(3.8, 5.0)
                    c = at(s + clen / 2, kerb - 1.1)
                    cars.append((*c, yaw + rng.normal(0, 0.03), clen, rng.uniform(1.7, 1.95), rng.uniform(1.4, 1.8)))
                    s += clen + rng.uniform(0.6, 2.5)
                else:
                    s += rng.uniform(3.0, 12.0)
    t = np.array(trees, dtype=float).reshape(-1, 5)
    tree_set = PointSet(t[:, :2], t[:, 2], t[:, 3], t[:, 4], np.full(len(t), "tree"))
    pxy = np.array([p[:2] for p in poles], dtype=float).reshape(-1, 2)
    pole_set = PointSet(
        pxy,
        np.array([p[2] for p in poles]),
        np.array([p[3] for p in poles]),
        np.zeros(len(poles)),
        np.array([p[5] for p in poles]),
    )
    cv = np.array(cars, dtype=float).reshape(-1, 6)
    car_set = CarSet(cv[:, :2], cv[:, 2], cv[:, 3], cv[:, 4], cv[:, 5], np.full((len(cv), 3), 0.5))
    graph = RoadGraph(nodes, np.array(edges), tuple(polylines), np.full(len(edges), road_w), np.full(len(edges), 13.4))
    return World(
        "urban",
        seed,
        (-half - 40, -half - 40, half + 40, half + 40),
        tuple(buildings),
        tuple(roads),
        tuple(lines),
        tuple(areas),
        tree_set,
        pole_set,
        car_set,
        CarSet.empty(),
        graph,
    )


# ---------------------------------------------------------------------------- poses
def road_poses(world: World, n: int, rng: np.random.Generator, inset: float = 120.0) -> np.ndarray:
    """(n, 3) poses on the road graph's edges (lane centre, left-hand traffic), away from the
    ends of an edge, heading along it, at least ``inset`` m inside the world's bounds (where
    the world is large enough)."""
    g = world.road_graph
    out = []
    lengths = np.array([np.hypot(*np.diff(p, axis=0).T).sum() for p in g.polylines])
    while len(out) < n:
        e = int(rng.choice(len(lengths), p=lengths / lengths.sum()))
        pl = g.polylines[e]
        seg = np.hypot(*np.diff(pl, axis=0).T)
        if seg.sum() < 30.0:
            continue
        s = rng.uniform(12.0, seg.sum() - 12.0)
        i = int(np.searchsorted(np.cumsum(seg), s))
        i = min(i, len(seg) - 1)
        f = (s - np.concatenate([[0.0], np.cumsum(seg)])[i]) / seg[i]
        p = pl[i] + f * (pl[i + 1] - pl[i])
        d = (pl[i + 1] - pl[i]) / seg[i]
        if rng.uniform() < 0.5:
            d = -d
        offsets = world.meta.get("lane_offset_m")
        lane = float(offsets[e]) if offsets is not None else min(g.widths[e] / 4.0, 1.75)
        p = p + lane * np.array([-d[1], d[0]])
        x0, y0, x1, y1 = world.bounds
        margin = min(inset, 0.3 * (x1 - x0), 0.3 * (y1 - y0))
        if not (x0 + margin <= p[0] <= x1 - margin and y0 + margin <= p[1] <= y1 - margin):
            continue
        out.append((p[0], p[1], float(np.arctan2(d[1], d[0]))))
    return np.array(out)


def sweep_poses(
    mid_pose: np.ndarray, speed: float, yaw_rate: float, config: RadarConfig, t0_us: int = 0
) -> tuple[np.ndarray, np.ndarray]:
    """Per-azimuth poses (A, 3) and timestamps (A,) us of a sweep at constant speed (m/s,
    forward) and yaw rate (rad/s), the middle azimuth at ``mid_pose``."""
    a = config.azimuths
    dt = np.arange(a) * (config.sweep_us / a)
    ts = (t0_us + np.round(dt)).astype(np.int64)
    t = (dt - dt[a // 2]) * 1e-6
    th = mid_pose[2] + yaw_rate * t
    if abs(yaw_rate) < 1e-9:
        x = mid_pose[0] + speed * t * np.cos(mid_pose[2])
        y = mid_pose[1] + speed * t * np.sin(mid_pose[2])
    else:
        rad = speed / yaw_rate
        x = mid_pose[0] + rad * (np.sin(th) - np.sin(mid_pose[2]))
        y = mid_pose[1] - rad * (np.cos(th) - np.cos(mid_pose[2]))
    return np.stack([x, y, th], 1), ts


# ---------------------------------------------------------------------------- CLI
WORLD_SPEC_KINDS = ("urban", "highway", "street")
#: Every simulated scan is kept for the figures (400 x 3768 float32, about 6 MB each).
MAX_SCANS = 200
#: The side-by-side image holds four Cartesian images of this many pixels a side.
MAX_IMAGE_SIZE = 4096
DEFAULT_DATA = Path("../shared/data/oxford_radar_tiny")


def world_spec(text: str) -> str:
    """``KIND:SEED`` (or ``KIND``, seed 0) with KIND urban, highway or street and SEED an
    integer >= 0; ArgumentTypeError otherwise (an ``argparse`` type)."""
    kind, _, seed = text.partition(":")
    if kind not in WORLD_SPEC_KINDS:
        raise argparse.ArgumentTypeError(f"{text!r}: world kind {kind!r} is not one of {', '.join(WORLD_SPEC_KINDS)}")
    if seed and not (seed.isdigit() and seed.isascii()):
        raise argparse.ArgumentTypeError(f"{text!r}: SEED {seed!r} must be an integer >= 0 (KIND:SEED)")
    return text


def load_world(spec: str) -> World:
    """The world of a ``world_spec`` (``urban:SEED``, ``highway:SEED`` or ``street:SEED``)."""
    kind, _, seed = world_spec(spec).partition(":")
    seed_i = int(seed or 0)
    if kind == "street":
        return street_world(seed_i)
    from .world import generate_world

    return generate_world(kind, seed_i)


def _real_scans(data: Path | None) -> list[RadarScan]:
    """The real scans of ``data/radar/*.png``. An explicit folder must hold some; without
    ``--data`` the default folder is used where it exists (else the simulated column only)."""
    folder = data if data is not None else DEFAULT_DATA
    if data is None and not folder.is_dir():
        print(f"no real data at {folder}: simulated column only", file=sys.stderr)
        return []
    if not folder.is_dir():
        raise DataFormatError(f"--data {folder}: no such folder (expected FOLDER/radar/*.png Navtech scans)")
    files = sorted((folder / "radar").glob("*.png"))
    if not files:
        raise DataFormatError(f"--data {folder}: no radar scans (expected {folder / 'radar'}/*.png)")
    return [decode_navtech_png(f, 0.0432, 0.0216)[0] for f in files]


def png_file(text: str) -> Path:
    """An ``output_file`` whose name ends in .png (the side-by-side image)."""
    path = output_file(text)
    if path.suffix.lower() != ".png":
        raise argparse.ArgumentTypeError(f"{text!r}: the image is written as PNG; name it *.png")
    return path


def _table(real: dict, sim: dict) -> str:
    rows = []
    for key in ("mean", "median", "p99", "max", ">20", ">40", ">60", ">80"):
        fmt = "{:8.1%}" if key.startswith(">") else "{:8.1f}"
        rows.append(f"{key:<14}{fmt.format(real[key]) if real else '       -'}{fmt.format(sim[key])}")
    for i in range(10):
        r = f"{real['tenths'][i]:8.1f}" if real else "       -"
        rows.append(f"{'tenth ' + str(i + 1):<14}{r}{sim['tenths'][i]:8.1f}")
    for key in ("lag1_range", "lag1_azimuth"):
        r = f"{real[key]:8.3f}" if real else "       -"
        rows.append(f"{key:<14}{r}{sim[key]:8.3f}")
    return "\n".join([f"{'':<14}{'real':>8}{'sim':>8}"] + rows)


def mean_structure(scans: list[RadarScan]) -> dict[str, float]:
    """``rslpf.sim.structure.structure_statistics`` averaged over the scans where it is finite
    (NaN where it is in none: a range band beyond every scan's reach)."""
    rows = [structure_statistics(s) for s in scans]
    return {key: finite_mean([r[key] for r in rows]) for key in (rows[0] if rows else ())}


def _structure_table(real: dict, sim: dict) -> str:
    keys = ("strong_share", "behind_first_share", "peaks_per_azimuth", "median_strong_range_m", "streaks")
    rows = [f"{'structure':<22}{'real':>8}{'sim':>8}"]
    for key in keys:
        r = f"{real[key]:8.3f}" if real else "       -"
        rows.append(f"{key:<22}{r}{sim[key]:8.3f}")
    return "\n".join(rows)


def _side_by_side(real: list[RadarScan], sim: list[RadarScan], path: Path, size: int, res: float) -> None:
    """Rows of (real | simulated) Cartesian images, forward up, power x 3 for display."""

    def img(scan: RadarScan | None) -> np.ndarray:
        if scan is None:
            return np.zeros((size, size), np.uint8)
        return (np.clip(polar_to_cartesian(scan, size, res).image * 3.0, 0, 1) * 255).astype(np.uint8)

    gap = np.full((size, 8), 128, np.uint8)
    rows = []
    for i in range(max(1, min(2, len(sim)))):
        r = real[i * (len(real) // 2)] if real else None
        rows.append(np.concatenate([img(r), gap, img(sim[i])], axis=1))
    out = np.concatenate([np.concatenate([row, np.full((8, row.shape[1]), 128, np.uint8)]) for row in rows])
    path.parent.mkdir(parents=True, exist_ok=True)
    if not cv2.imwrite(str(path), out[:-8]):
        raise DataFormatError(f"--image {path}: could not write the PNG")


def _parser() -> ArgumentParser:
    ap = ArgumentParser(
        prog="python -m rslpf.sim.compare_real",
        description=__doc__.split("\n\n")[0],
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    ap.add_argument(
        "--data",
        type=Path,
        default=None,
        help=f"folder with radar/*.png Navtech scans (default: {DEFAULT_DATA}, skipped where absent)",
    )
    ap.add_argument(
        "--world",
        type=world_spec,
        default="urban:0",
        help="KIND:SEED (urban, highway: generate_world; street: the small hand-made scene)",
    )
    ap.add_argument("--scans", type=scan_count, default=6, help=f"simulated scans (1 to {MAX_SCANS})")
    ap.add_argument("--seed", type=non_negative_int, default=0, help="seed of the poses and the sensor noise")
    ap.add_argument("--speed", type=non_negative_float, default=9.0, help="m/s during the simulated sweeps")
    ap.add_argument(
        "--image",
        type=png_file,
        default=None,
        help="side-by-side PNG (real | sim), with the statistics and config as JSON beside it",
    )
    ap.add_argument("--image-size", type=_image_size, default=512, help=f"px (1 to {MAX_IMAGE_SIZE})")
    ap.add_argument("--image-res", type=positive_float, default=0.3, help="m/px of the image")
    ap.add_argument("--json", type=output_file, default=None, help="write both tables as JSON here")
    add_radar_option(ap)
    return ap


def _bounded_int(low: int, high: int, what: str) -> Callable[[str], int]:
    """An argparse type: an integer in [low, high] (``what`` says why the bound)."""

    def check(text: str) -> int:
        value = int_at_least(low)(text)
        if value > high:
            raise argparse.ArgumentTypeError(f"must be at most {high} ({what}), got {text!r}")
        return value

    return check


scan_count = _bounded_int(1, MAX_SCANS, "every simulated scan is kept in memory, about 6 MB each")
_image_size = _bounded_int(1, MAX_IMAGE_SIZE, "pixels a side of each of the four images")


@cli_main
def main(argv: list[str] | None = None) -> int:
    args = _parser().parse_args(argv)
    if args.image is not None:
        output_file(str(args.image.with_suffix(".json")))  # the record beside the image
    config = radar_from_settings(args.radar)
    real_scans = _real_scans(args.data)
    world = load_world(args.world)
    sim = RadarSimulator(world, config)
    rng = np.random.default_rng(args.seed)
    mids = road_poses(world, args.scans, rng)
    sim_scans, times = [], []
    for mid in mids:
        poses, ts = sweep_poses(mid, args.speed, 0.0, config)
        t = time.perf_counter()
        sim_scans.append(sim.simulate(poses, ts, rng))
        times.append(time.perf_counter() - t)
    real = scan_statistics([uint8_power(s) for s in real_scans]) if real_scans else {}
    simulated = scan_statistics([uint8_power(s) for s in sim_scans])
    print(
        f"real: {len(real_scans)} scans from {args.data or DEFAULT_DATA}; sim: {len(sim_scans)} scans of "
        f"{args.world}, seed {args.seed}, {args.speed} m/s"
    )
    print(_table(real, simulated))
    structure = {"real": mean_structure(real_scans), "sim": mean_structure(sim_scans)}
    print(_structure_table(structure["real"], structure["sim"]))
    print(
        f"simulation: {1e3 * np.median(times):.0f} ms per scan (median; first {1e3 * times[0]:.0f} ms "
        f"with rasterisation)"
    )
    record = {
        "real": real,
        "sim": simulated,
        "structure": structure,
        "world": args.world,
        "seed": args.seed,
        "scans": args.scans,
        "speed": args.speed,
        "ms_per_scan_median": 1e3 * float(np.median(times)),
        "radar_config": dataclasses.asdict(config),
        "sim_poses": mids.tolist(),
    }
    if args.image is not None:
        _side_by_side(real_scans, sim_scans, args.image, args.image_size, args.image_res)
        write_report(args.image.with_suffix(".json"), record)
        print(f"image: {args.image} (top: real scan 0 | sim; bottom: real scan {len(real_scans) // 2} | sim)")
    if args.json is not None:
        write_report(args.json, record)
    return 0


if __name__ == "__main__":
    sys.exit(main())
