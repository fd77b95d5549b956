"""Radar calibration candidates against the real Oxford scans, on two kinds of scene at once.

``python benchmarks/radar_calibration.py --candidate "" --candidate "range_exponent=0.2,streak_db=-33"``

A candidate is a comma-separated list of ``rslpf.sim.radar.RadarConfig`` physics settings (the
empty string: the simulator as it is), and optionally ``traffic_per_km``, the urban scenes'
density of moving traffic (vehicles per km of road, both directions; default the urban drives').
Every scan is rendered among its scene's moving traffic. Each is scored on

- **the real street** (``rslpf.evaluation.real_street``): the simulated scan at each of the 11
  real poses, from the world built from the OpenStreetMap map, against the real scan: the
  structure statistics' simulated / real ratios and the streaks per scan against the real number;
- **procedural worlds** (``--worlds``, default the validation worlds urban:2050 and
  highway:2051, seeds no other choice uses, with ``--scans`` poses on
  their roads): the realism histogram of ``rslpf.sim.compare_real`` against the same real scans
  (mean power, shares above 40 / 60 / 80, the mean power per tenth of the range) and their
  structure statistics.

The street alone is not enough: its world holds only what the map holds (no vehicle within 60 m
of any of the 11 poses, the drive being on a primary road, where the world builder parks no
cars), so settings that make it as bright as the real street make the procedural worlds, which
have the clutter, too bright. ``loss`` sums the squared log ratios of both, with the streak
count's (floored at 0.1) against the real one. Never a localisation figure: calibration is on
these statistics only. Writes ``--json`` (default results/radar_calibration.json).
"""

from __future__ import annotations

import argparse
import sys
import time
from dataclasses import replace
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from rslpf.cache import write_report  # noqa: E402
from rslpf.cli import ArgumentParser, cli_main, existing_folder, name_value, output_file  # noqa: E402
from rslpf.sim.cars import clear_of  # noqa: E402
from rslpf.sim.compare_real import (  # noqa: E402
    MAX_SCANS,
    load_world,
    mean_structure,
    road_poses,
    scan_count,
    scan_statistics,
    sweep_poses,
    world_spec,
)
from rslpf.sim.drive import default_config  # noqa: E402
from rslpf.sim.osm_world import OsmWorldConfig  # noqa: E402
from rslpf.sim.radar import RadarConfig, RadarSimulator, physics_settings, with_overrides  # noqa: E402
from rslpf.sim.route import edge_metadata  # noqa: E402
from rslpf.sim.structure import uint8_power  # noqa: E402
from rslpf.sim.traffic import Traffic, TrafficConfig  # noqa: E402
from rslpf.sim.types import CarSet  # noqa: E402

RESULTS = Path(__file__).resolve().parent / "results"
DATA = Path(__file__).resolve().parents[2] / "shared" / "data"
STRUCTURE = ("strong_share", "behind_first_share", "peaks_per_azimuth", "median_strong_range_m")
HISTOGRAM = ("mean", ">40", ">60", ">80")
TRAFFIC = "traffic_per_km"  # a scene setting a candidate may give beside the radar's


def candidate(text: str) -> dict[str, float]:
    """``NAME=VALUE,NAME=VALUE`` (or empty) as settings; ArgumentTypeError otherwise."""
    parse = name_value(lambda: {**physics_settings(), TRAFFIC: float})
    pairs = [parse(part) for part in text.split(",") if part.strip()]
    settings = dict(pairs)
    if len(settings) < len(pairs):
        raise argparse.ArgumentTypeError(f"{text!r}: a setting given more than once")
    return settings


def _sq_log(ratio: float) -> float:
    """Squared log of a simulated / real ratio; inf where it is undefined (NaN, e.g. a median
    range without strong returns), so that such a candidate is never the lowest loss."""
    return float(np.log(max(ratio, 1e-6)) ** 2) if np.isfinite(ratio) else float("inf")


def _ratio(sim: float, real: float) -> float:
    return sim / real if real > 0 else float("nan")


def split_scene(settings: dict[str, float]) -> tuple[dict[str, float], float]:
    """(the radar's settings, the urban traffic density): ``traffic_per_km`` is the scene's, not
    the radar's (default the urban drives' ``TrafficConfig`` density)."""
    radar = {k: v for k, v in settings.items() if k != TRAFFIC}
    return radar, float(settings.get(TRAFFIC, TrafficConfig().density_per_km))


def street_score(drive, radar: RadarConfig, traffic_per_km: float) -> dict:
    """Structure ratios of the simulated street at the real poses (one chance render a scan),
    with moving traffic at ``traffic_per_km``."""
    from rslpf.evaluation.real_street import compare

    s = compare(drive, shifts=1, config=OsmWorldConfig(traffic_per_km=traffic_per_km), radar=radar)["summary"]
    ratios = {k: s[f"{k}_ratio"] for k in STRUCTURE}  # NaN where the real or simulated value is
    out = {"ratios": ratios, "streaks": s["streaks_sim"], "streaks_real": s["streaks_real"]}
    out["cartesian_correlation"] = s["cartesian_correlation"]
    streaks = _sq_log(_ratio(max(s["streaks_sim"], 0.1), s["streaks_real"]))
    out["loss"] = sum(_sq_log(v) for v in ratios.values()) + streaks
    return out


def world_traffic(world, traffic_per_km: float, rng: np.random.Generator) -> CarSet:
    """A snapshot of the world's drive traffic (an urban world's at ``traffic_per_km``)."""
    config = default_config(world.kind).traffic
    if world.kind == "urban":
        config = replace(config, density_per_km=traffic_per_km)
    one_way, offsets = edge_metadata(world)
    return Traffic(world.road_graph, 1.0, rng, config, one_way=one_way, lane_offsets=offsets).cars_at(0.5)


def world_score(world, scans: int, radar: RadarConfig, traffic_per_km: float, real: dict, real_structure: dict) -> dict:
    """Realism histogram and structure statistics of ``scans`` scans on a procedural world's roads,
    among its drives' traffic."""
    sim = RadarSimulator(world, radar)
    rng = np.random.default_rng(0)
    cars = world_traffic(world, traffic_per_km, np.random.default_rng(1))
    clearance = TrafficConfig().ego_clearance_m
    rendered = []
    for mid in road_poses(world, scans, rng):
        poses, ts = sweep_poses(mid, 9.0, 0.0, radar)
        rendered.append(sim.simulate(poses, ts, rng, clear_of(cars, mid[:2], clearance)))
    stats = scan_statistics([uint8_power(s) for s in rendered])
    structure = mean_structure(rendered)
    hist = {k: _ratio(stats[k], real[k]) for k in HISTOGRAM}
    tenths = np.array([_ratio(a, b) for a, b in zip(stats["tenths"], real["tenths"], strict=True)])
    ratios = {k: _ratio(structure[k], real_structure[k]) for k in STRUCTURE}
    loss = sum(_sq_log(v) for v in hist.values()) + sum(_sq_log(t) for t in tenths) / 2
    loss += _sq_log(_ratio(max(structure["streaks"], 0.1), real_structure["streaks"]))
    return {
        "histogram_ratios": hist,
        "tenths_ratios": tenths.tolist(),
        "structure_ratios": ratios,
        "streaks": structure["streaks"],
        "loss": loss,
    }


def _parser() -> ArgumentParser:
    p = ArgumentParser(prog="python benchmarks/radar_calibration.py", description=__doc__.split("\n\n")[0])
    p.add_argument(
        "--candidate",
        type=candidate,
        action="append",
        required=True,
        help='radar settings NAME=VALUE,... ("" for the simulator as it is); repeatable',
    )
    p.add_argument("--data", type=existing_folder, default=str(DATA), help="the shared data folder")
    p.add_argument("--worlds", type=world_spec, nargs="+", default=["urban:2050", "highway:2051"])
    p.add_argument("--scans", type=scan_count, default=11, help=f"scans per procedural world (1 to {MAX_SCANS})")
    p.add_argument("--json", type=output_file, default=None, help="default results/radar_calibration.json")
    return p


@cli_main
def main(argv: list[str] | None = None) -> int:
    a = _parser().parse_args(argv)
    from rslpf.data.arguments import loader_kwargs
    from rslpf.data.drives import load_drive

    scenes = [split_scene(settings) for settings in a.candidate]
    radars = [with_overrides(RadarConfig(), settings) for settings, _ in scenes]  # before any work
    t0 = time.perf_counter()
    oxford, osm = a.data / "oxford_radar_tiny", a.data / "osm" / "oxford.osm"
    kw = loader_kwargs(str(oxford), str(a.data / "oxford_sdk_extrinsics"), False, str(osm))
    drive = load_drive(oxford, map=osm, **kw)
    real_scans = [drive.scan(i) for i in range(len(drive))]
    real = scan_statistics([uint8_power(s) for s in real_scans])
    real_structure = mean_structure(real_scans)
    worlds = {name: load_world(name) for name in a.worlds}
    rows = []
    for settings, radar, (_, traffic) in zip(a.candidate, radars, scenes, strict=True):
        row = {"settings": settings, "street": street_score(drive, radar, traffic)}
        row["worlds"] = {n: world_score(w, a.scans, radar, traffic, real, real_structure) for n, w in worlds.items()}
        row["loss"] = row["street"]["loss"] + sum(w["loss"] for w in row["worlds"].values())
        rows.append(row)
        _print_row(row)
    best = min(rows, key=lambda r: r["loss"])
    print(f"lowest loss: {_label(best['settings'])} ({best['loss']:.2f}); {time.perf_counter() - t0:.0f} s")
    write_report(a.json or RESULTS / "radar_calibration.json", {"candidates": rows, "worlds": a.worlds})
    return 0


def _label(settings: dict) -> str:
    return ", ".join(f"{k}={v:g}" for k, v in settings.items()) or "the simulator as it is"


def _print_row(row: dict) -> None:
    st = row["street"]
    print(f"{_label(row['settings'])}: loss {row['loss']:.2f} (street {st['loss']:.2f})")
    cells = " / ".join(f"{st['ratios'][k]:.2f}" for k in STRUCTURE)
    print(f"  street: structure {cells}, streaks {st['streaks']:.1f} (real {st['streaks_real']:.1f})")
    for name, w in row["worlds"].items():
        hist = " / ".join(f"{w['histogram_ratios'][k]:.2f}" for k in HISTOGRAM)
        structure = " / ".join(f"{w['structure_ratios'][k]:.2f}" for k in STRUCTURE)
        tenths = " ".join(f"{t:.2f}" for t in w["tenths_ratios"])
        print(f"  {name}: histogram {hist}, tenths {tenths}; structure {structure}, streaks {w['streaks']:.1f}")


if __name__ == "__main__":
    raise SystemExit(main())
