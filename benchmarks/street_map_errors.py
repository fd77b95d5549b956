"""How much map error does the real street's figure take? RSL-Net on the simulated street against
copies of its map with the errors real OpenStreetMap has, at growing sizes.

``python benchmarks/street_map_errors.py --drive ../shared/data/oxford_radar_tiny --map ../shared/data/osm/oxford.osm``

On the simulated street (``rslpf.evaluate --simulated-street``: the real drive's poses, priors
and map, each real scan replaced by the simulator's of the street built from that map) the map is
the street's exact plan. Here the simulated street's scans are localised instead against the
street's world drawn again as an OSM map with the simulator's OSM errors
(``rslpf.sim.osm_map.world_osm_features``: a georeferencing shift and turn, footprints simplified
and each shifted by its own tracing error, missing buildings, walls and trees, roads by class),
first at the simulator's own sizes, then with the shifts scaled up towards published figures of
real OSM (Fan et al. 2014: building footprints about 4 m from the cadastre on average). The
scans, the priors (``rslpf.evaluate``'s protocol: every frame, ``--priors-per-frame`` seeded
priors each) and the weights are the same in every row; only the map changes. A probe that
chooses nothing: the real scans are not read beyond their poses and timestamps. Errors are
against the truth, the map's georeferencing error included, as on the real scans. Written to
``results/street_map_errors.json``.
"""

from __future__ import annotations

import sys
import time
from dataclasses import replace
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from common import markdown_table  # noqa: E402

from rslpf.cache import write_report  # noqa: E402
from rslpf.cli import ArgumentParser, cli_main, command_line, existing_folder, positive_int  # noqa: E402

RESULTS = Path(__file__).resolve().parent / "results"
#: (row name, OsmSimConfig fields): the simulator's OSM errors, then their shifts scaled up.
VARIANTS: tuple[tuple[str, dict], ...] = (
    ("the map itself", {}),
    ("simulator's OSM errors", {"none": 0.0}),
    (
        "shifts x2",
        {"shift_sigma_m": 2.0, "shift_max_m": 6.0, "footprint_shift_sigma_m": 1.4, "road_shift_sigma_m": 1.6},
    ),
    (
        "shifts x4 (footprints ~4 m off)",
        {"shift_sigma_m": 4.0, "shift_max_m": 12.0, "footprint_shift_sigma_m": 2.8, "road_shift_sigma_m": 3.2},
    ),
    ("simulator's errors, 80% of buildings", {"building_share": 0.8}),
)


def degraded_map(street, seed: int, fields: dict):
    """The simulated street's world drawn as an OSM map with ``OsmSimConfig(**fields)``'s errors,
    in the real map's CRS and resolution."""
    from rslpf.maps.osm import render_osm_map
    from rslpf.sim.osm_map import OsmSimConfig, world_osm_features

    real = street.drive.satellite
    config = OsmSimConfig(**{k: v for k, v in fields.items() if k != "none"})
    data, record = world_osm_features(street.sim.world, seed, config)
    data = replace(data.translated(*street.origin), crs=real.features.crs, source=f"{real.source} (degraded)")
    return render_osm_map(data, real.resolution, meta={"osm_errors": record})


@cli_main
def main(argv: list[str] | None = None) -> int:
    p = ArgumentParser(prog="python benchmarks/street_map_errors.py", description=__doc__.split("\n\n")[0])
    p.add_argument("--drive", required=True, type=existing_folder, help="a real drive folder (Oxford)")
    p.add_argument("--map", required=True, help="its OpenStreetMap file")
    p.add_argument("--extrinsics", type=existing_folder, default=None, help="an Oxford drive's extrinsics folder")
    p.add_argument("--priors-per-frame", type=positive_int, default=20)
    p.add_argument("--map-seeds", type=positive_int, default=3, help="degraded maps per variant (seeds 0..K-1)")
    p.add_argument("--threads", type=positive_int, default=1)
    p.add_argument("--json", default=None, help="where to write the record (default results/street_map_errors.json)")
    a = p.parse_args(argv)
    import torch

    from rslpf.data.arguments import loader_kwargs
    from rslpf.data.drives import load_drive
    from rslpf.evaluation.metrics import summarise
    from rslpf.evaluation.perframe import draw_trials, predict
    from rslpf.evaluation.real_street import street_scans
    from rslpf.sensor.model import SensorModel

    torch.set_num_threads(a.threads)
    t0 = time.perf_counter()
    drive = load_drive(
        a.drive, map=a.map, **loader_kwargs(str(a.drive), a.extrinsics and str(a.extrinsics), False, a.map)
    )
    street = street_scans(drive)
    scans = {i: street.render(i, drive.poses[i], 0) for i in range(len(drive))}  # rendered once, for every map
    sim_drive = replace(drive, name=f"{drive.name}:simulated_street", scan_source=lambda i: scans[int(i)])
    sensor = SensorModel.pretrained(map_kind="osm")
    frames = np.arange(len(drive))
    trial_frames, priors = draw_trials(
        frames, drive.poses, np.random.default_rng(0), 21.66, np.pi / 8, a.priors_per_frame
    )
    rows = []
    for name, fields in VARIANTS:
        seeds = [None] if not fields else list(range(a.map_seeds))
        runs = []
        for seed in seeds:
            osm = drive.satellite if seed is None else degraded_map(street, seed, fields)
            pred = predict(replace(sim_drive, satellite=osm), sensor, trial_frames, priors, 4, progress=False)
            s = summarise(pred["estimate"], drive.poses[pred["frames"]])
            runs.append({"map_seed": seed, **{k: s[k] for k in ("e_theta_mean_deg", "e_xy_mean", "e_xy_median")}})
            runs[-1]["within_5m"] = s["within_5m"]
            runs[-1]["quality_mean"] = float(np.nanmean(pred["quality"]))
        mean = {k: float(np.mean([r[k] for r in runs])) for k in ("e_theta_mean_deg", "e_xy_mean", "e_xy_median")}
        rows.append({"variant": name, "osm_errors": fields, "runs": runs, **mean})
        print(f"{name}: e_xy {mean['e_xy_mean']:.2f} / {mean['e_xy_median']:.2f} m over {len(runs)} map(s)", flush=True)
    table = [
        [r["variant"], f"{r['e_xy_mean']:.2f} / {r['e_xy_median']:.2f}", f"{r['e_theta_mean_deg']:.2f}",
         ", ".join(f"{x['e_xy_mean']:.2f}" for x in r["runs"])]
        for r in rows
    ]  # fmt: skip
    print(markdown_table(["map", "RSL-Net e_xy mean / median (m)", "e_theta (deg)", "per map"], table))
    seconds = time.perf_counter() - t0
    print(f"{len(trial_frames)} trials per map; {seconds:.0f} s")
    record = {"drive": drive.name, "trials": int(len(trial_frames)), "variants": rows, "seconds": seconds}
    record["command"] = command_line("python benchmarks/street_map_errors.py", argv)
    write_report(Path(a.json) if a.json else RESULTS / "street_map_errors.json", record)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
