"""Should a per-frame estimate use what the trial's prior says, or several map crops? The surface's
mode over the whole search space (+-83 m) against its mode under the trials' prior (the offset
uniform on the box of ``--max-offset``, blurred by a Gaussian of sigma for the map's registration
error), and against multi-crop measurements (``rslpf.sensor.multicrop``), on simulated validation
worlds.

``python benchmarks/prior_box.py [--worlds urban:2060:1200 ...] [--maps imagery osm] [--sigmas 0 2 4]
[--crops 5 --crop-spacings 13 20 --rules mean product]``

``rslpf.evaluate``'s protocol on each world and map kind (``--frames`` scans every ``--every``-th
frame, ``--priors-per-frame`` priors each, the same offsets for every scan, seed 0; the shipped
weights for the map, their default heading mode). Each trial's surface is scored once per
estimate: ``mode`` (``Measurement.pose``: the likelihood's mode, the paper's estimate) and
``box sigma=S`` (``Measurement.pose_within(max_offset, S)``; S = 0 is the hard box); with
``--crop-spacings``, for each ring radius and rule the combined measurement of ``--crops`` crops
(the prior's first), its mode and its box estimate at the first sigma. Printed: mean and median
e_xy of each estimate per world and map, their means over the worlds of each map kind and pooled;
written to ``results/prior_box.json``. Seeds 2060-2069 are validation seeds no other choice
or benchmark uses.
"""

from __future__ import annotations

import math
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from common import markdown_table  # noqa: E402

from rslpf.cache import write_report  # noqa: E402
from rslpf.cli import (  # noqa: E402
    ArgumentParser,
    cli_main,
    command_line,
    int_at_least,
    non_negative_float,
    output_file,
    positive_float,
    positive_int,
)
from rslpf.sensor.measurement import Measurement  # noqa: E402
from rslpf.sensor.multicrop import RULES  # noqa: E402

RESULTS = Path(__file__).resolve().parent / "results"
WORLDS = (
    "urban:2060:1200",
    "urban:2061:1200",
    "urban:2062:1200",
    "urban:2063:1200",
    "highway:2064:3000",
    "highway:2065:3000",
)


def estimate_names(args) -> list[str]:
    """The estimates scored: the likelihood's mode, the box prior at each sigma, then for each
    multi-crop layout and rule its mode and its box prior at the first sigma."""
    names = ["mode"] + [f"box sigma={s:g}" for s in args.sigmas]
    for spacing in args.crop_spacings:
        for rule in args.rules:
            name = f"{args.crops} crops {spacing:g} m {rule}"
            names += [name, f"{name}, box sigma={args.sigmas[0]:g}"]
    return names


def trial_estimates(m: Measurement, args) -> list[np.ndarray]:
    """One measurement's mode and its box-prior estimates at each sigma."""
    return [m.pose] + [m.pose_within(args.max_offset, s) for s in args.sigmas]


def world_errors(world: str, kind: str, args) -> dict[str, np.ndarray]:
    """e_xy (m) of every trial of ``world`` with its ``kind`` map, per estimate."""
    from rslpf.data.drives import load_drive
    from rslpf.evaluation.metrics import pose_errors
    from rslpf.evaluation.perframe import draw_trials, trial_batches
    from rslpf.sensor.model import SensorModel
    from rslpf.sensor.multicrop import combine_crops, crop_offsets, measure_crops

    sensor = SensorModel.pretrained(map_kind=kind)
    drive = load_drive(world, map=kind)
    frames = np.arange(0, len(drive), args.every)[: args.frames]
    rng = np.random.default_rng(0)
    trial_frames, priors = draw_trials(
        frames, drive.poses[frames], rng, args.max_offset, math.pi / 8, args.priors_per_frame
    )
    names = estimate_names(args)
    est = np.full((len(names), trial_frames.size, 3), np.nan)
    layouts = [crop_offsets(args.crops, s) for s in args.crop_spacings]
    for idx, scans, vels, _ in trial_batches(drive, trial_frames, 4, f"{world} {kind}"):
        # per layout, per trial: the measurements of its crops
        groups = [measure_crops(sensor, scans, drive.satellite, priors[idx], offsets, vels)
                  for offsets in layouts or [np.zeros((1, 2))]]  # fmt: skip
        for t, k in enumerate(idx):
            row = trial_estimates(groups[0][t][0], args)  # the first crop of any layout is the prior's
            for group in groups if layouts else ():
                for rule in args.rules:
                    m = combine_crops(group[t], rule)
                    row += [m.pose, m.pose_within(args.max_offset, args.sigmas[0])]
            est[:, k] = np.stack(row)
    truth = drive.poses[trial_frames]
    return {n: pose_errors(e, truth)[:, 3] for n, e in zip(names, est, strict=True)}


def _parser() -> ArgumentParser:
    p = ArgumentParser(prog="python benchmarks/prior_box.py", description=__doc__.split("\n\n")[0])
    p.add_argument("--worlds", nargs="+", default=list(WORLDS), help="simulated drives, KIND:SEED:LENGTH")
    p.add_argument("--maps", nargs="+", choices=("imagery", "osm"), default=["imagery", "osm"])
    p.add_argument("--every", type=positive_int, default=20, help="every K-th frame")
    p.add_argument("--frames", type=int_at_least(1), default=11, help="scans per world")
    p.add_argument("--priors-per-frame", type=positive_int, default=20)
    p.add_argument("--max-offset", type=positive_float, default=21.66, help="the priors' offset bound (m)")
    p.add_argument("--sigmas", type=non_negative_float, nargs="+", default=[0.0, 1.0, 2.0, 4.0, 8.0])
    p.add_argument("--crops", type=int_at_least(2), default=5, help="crops of a multi-crop layout")
    p.add_argument(
        "--crop-spacings", type=positive_float, nargs="*", default=[], help="multi-crop layouts: ring radii (m)"
    )
    p.add_argument("--rules", nargs="+", choices=RULES, default=list(RULES), help="multi-crop combination rules")
    p.add_argument("--json", type=output_file, default=None, help="default results/prior_box.json")
    return p


@cli_main
def main(argv: list[str] | None = None) -> int:
    args = _parser().parse_args(argv)
    t0 = time.perf_counter()
    names = estimate_names(args)
    rows = []
    for world in args.worlds:
        for kind in args.maps:
            err = world_errors(world, kind, args)
            rows.append(
                dict(
                    world=world,
                    map=kind,
                    trials=int(err["mode"].size),
                    e_xy_mean={n: float(np.nanmean(e)) for n, e in err.items()},
                    e_xy_median={n: float(np.nanmedian(e)) for n, e in err.items()},
                )
            )
    table = [[r["world"], r["map"]] + [f"{r['e_xy_mean'][n]:.2f} / {r['e_xy_median'][n]:.2f}" for n in names]
             for r in rows]  # fmt: skip
    summary = {}
    for kind in args.maps:
        mine = [r for r in rows if r["map"] == kind]
        summary[kind] = {n: float(np.mean([r["e_xy_mean"][n] for r in mine])) for n in names}
        table.append([f"mean of {len(mine)}", kind] + [f"{summary[kind][n]:.2f}" for n in names])
    print(markdown_table(["world", "map", *names], table))
    print("e_xy mean / median (m) per trial estimate\n")
    pooled = {n: float(np.mean([r["e_xy_mean"][n] for r in rows])) for n in names}
    print(markdown_table(["estimate", *(f"{k} (mean e_xy)" for k in args.maps), "pooled"],
                         [[n, *(summary[k][n] for k in args.maps), pooled[n]] for n in names]))  # fmt: skip
    seconds = time.perf_counter() - t0
    print(f"{seconds:.0f} s")
    write_report(
        args.json or RESULTS / "prior_box.json",
        dict(
            settings={k: v for k, v in vars(args).items() if k != "json"},
            rows=rows,
            summary=summary,
            pooled=pooled,
            seconds=seconds,
            command=command_line("python benchmarks/prior_box.py", argv),
        ),
    )
    return 0


if __name__ == "__main__":
    sys.exit(main())
