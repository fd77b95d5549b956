"""How fast the radar simulator is, and what its sampling settings buy: ``python benchmarks/sim_speed.py``.

    python benchmarks/sim_speed.py [--drive robotcar_01] [--variant "range_step_bins=4" ...]

Each ``--variant`` is a comma-separated list of ``rslpf.sim.radar.RadarConfig`` settings (as
``--radar NAME=VALUE``; the simulator as it is always comes first). Each renders the same
frames of the drive on one core (the process pinned to one CPU), once with the checks below
(untimed), then in ``--rounds`` timed passes over every setting in turn (a noisy machine's drift
weighs on all alike): the median milliseconds per scan and its ratio to the simulator as it
is, over the scans that found their scatter window rasterised (a run's consecutive frames reuse
one for 20 frames or more; the scans that rasterised one are timed apart); then, against the
simulator as it is at the same frames, the fidelity checks a faster simulator has to pass: the
correlation of mean-power renders (no speckle, no noise drift) at >= 0.95, and the structure
statistics (strong returns more than 5 m behind the first, peaks per azimuth, median range of
strong returns) within 10%. The mean-power renders cannot see the speckle, so the speckle's own
statistics (lag-1 correlation along range and across azimuths, shares above 40 and 60) are
reported beside them as differences, unchecked. Writes ``--json``
(default results/sim_speed.json) and prints a table.
"""

from __future__ import annotations

import contextlib
import os
import sys
import time
from collections.abc import Iterator
from dataclasses import replace
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))

from radar_calibration import candidate  # noqa: E402

from rslpf.cache import write_report  # noqa: E402
from rslpf.cli import ArgumentParser, cli_main, command_line, int_at_least, non_negative_int, output_file  # noqa: E402
from rslpf.errors import ConfigError  # noqa: E402
from rslpf.sim.compare_real import scan_statistics  # noqa: E402
from rslpf.sim.radar import RadarConfig, RadarSimulator, with_overrides  # noqa: E402
from rslpf.sim.structure import finite_mean, structure_statistics, uint8_power  # noqa: E402

RESULTS = Path(__file__).resolve().parent / "results"
#: The structure statistics a faster simulator must keep within ``STRUCTURE_TOLERANCE``.
CHECKED = ("behind_first_share", "peaks_per_azimuth", "median_strong_range_m")
STRUCTURE_TOLERANCE = 0.10
#: What the mean-power renders cannot see of the speckle (compare_real's statistics of the scans
#: themselves): reported as differences from the simulator as it is, not checked.
SPECKLE = ("lag1_range", "lag1_azimuth", ">40", ">60")
MIN_CORRELATION = 0.95
DEFAULT_VARIANTS = (
    "range_step_bins=2,speckle_bank=0,opaque_depth_bins=0",  # simulator 1.1.1
    "range_step_bins=2,opaque_depth_bins=0",
    "speckle_bank=0",
    "rays_per_azimuth=1",
    "range_step_bins=5",
)


@contextlib.contextmanager
def one_core() -> Iterator[int | None]:
    """This thread on one CPU and OpenCV on one thread within the block (Linux; both restored
    after). Yields the CPU, or None where affinity is not available."""
    import cv2

    cv_threads = cv2.getNumThreads()
    cv2.setNumThreads(1)  # OpenCV's own pool would run beside the pinned thread
    try:
        before = os.sched_getaffinity(0)
        cpu = min(before)
        os.sched_setaffinity(0, {cpu})
    except (AttributeError, OSError):
        before = cpu = None
    try:
        yield cpu
    finally:
        cv2.setNumThreads(cv_threads)
        if before is not None:
            os.sched_setaffinity(0, before)


def render(drive, radar: RadarConfig, frames: list[int], checks: bool = True) -> dict:
    """``frames`` with one simulator: with ``checks``, their structure statistics, mean-power
    renders and speckle statistics (untimed); else the seconds of each scan that found its
    scatter window rasterised, their median in ms, and the seconds of the scans that rasterised
    one (as a run uses the simulator: settings rendered in turn evict each other's raster
    windows from the caches, and time differently). Frames this far apart leave the raster
    window every second scan or so, where consecutive frames of a run leave it every 20 or more:
    the median of all the scans would be the slowest of those that did not."""
    sim = RadarSimulator(drive.world, radar)
    mean = RadarSimulator(drive.world, replace(radar, stochastic=False)) if checks else None
    drive.simulate_scan(frames[0], sim)  # the raster window, once, untimed
    seconds, window_seconds, stats, powers, levels = [], [], [], [], []
    for i in frames:
        built = sim.windows_built
        t0 = time.perf_counter()
        scan = drive.simulate_scan(i, sim)
        (seconds if sim.windows_built == built else window_seconds).append(time.perf_counter() - t0)
        if checks:
            stats.append(structure_statistics(scan))
            levels.append(uint8_power(scan))
            powers.append(drive.simulate_scan(i, mean).power.astype(np.float64))
    if not checks and not seconds:
        raise ConfigError("every scan rasterised a window of its own: ask for frames closer together (--step)")
    if not checks:
        return {"ms_median": 1e3 * float(np.median(seconds)), "seconds": seconds, "window_seconds": window_seconds}
    speckle = {k: v for k, v in scan_statistics(levels).items() if k in SPECKLE}
    return {"stats": stats, "powers": powers, "speckle": speckle, "seconds": [], "window_seconds": []}


def fidelity(ref: dict, other: dict) -> dict:
    """The variant against the simulator as it is: mean-power correlation (mean over frames) and
    each structure statistic's ratio of means, with the verdict."""
    pairs = zip(ref["powers"], other["powers"], strict=True)
    corr = float(np.mean([np.corrcoef(a.ravel(), b.ravel())[0, 1] for a, b in pairs]))

    def ratio(key: str) -> float:
        a = finite_mean([r[key] for r in other["stats"]])
        b = finite_mean([r[key] for r in ref["stats"]])
        return a / b if b else (1.0 if a == 0 else float("inf"))

    ratios = {k: ratio(k) for k in ref["stats"][0]}
    speckle = {k: other["speckle"][k] - ref["speckle"][k] for k in SPECKLE}
    passes = corr >= MIN_CORRELATION and all(abs(ratios[k] - 1.0) <= STRUCTURE_TOLERANCE for k in CHECKED)
    return {
        "mean_power_correlation": corr,
        "structure_ratios": ratios,
        "speckle_differences": speckle,
        "passes": bool(passes),
    }


def parse_args(argv: list[str] | None):
    p = ArgumentParser(prog="python benchmarks/sim_speed.py", description=__doc__.split("\n\n")[0])
    p.add_argument("--drive", default="robotcar_01", help="a simulated drive: robotcar_01, urban:SEED[:LENGTH], ...")
    p.add_argument("--first", type=non_negative_int, default=100, help="the first frame rendered")
    p.add_argument("--frames", type=int_at_least(2), default=15, help="frames rendered per variant (>= 2)")
    p.add_argument("--step", type=int_at_least(1), default=20, help="frames between two rendered ones")
    p.add_argument(
        "--variant",
        action="append",
        type=candidate,
        default=None,
        help='settings to try, e.g. "range_step_bins=5" (repeatable; default: simulator 1.1.1\'s radar, and the '
        "sampling settings and the speckle bank one at a time)",
    )
    p.add_argument(
        "--rounds", type=int_at_least(1), default=3, help="timed passes over every setting after the checks (>= 1)"
    )
    p.add_argument("--json", type=output_file, default=RESULTS / "sim_speed.json", help="write every figure here")
    return p.parse_args(argv)


@cli_main
def main(argv: list[str] | None = None) -> int:
    args = parse_args(argv)
    from rslpf.data.drives import load_drive

    variants = args.variant if args.variant is not None else [candidate(v) for v in DEFAULT_VARIANTS]
    configs = {"": RadarConfig()} | {
        ",".join(f"{k}={x:g}" for k, x in settings.items()): with_overrides(RadarConfig(), settings)
        for settings in variants
        if settings
    }
    drive = load_drive(args.drive)
    sim_drive = getattr(drive.scan_source, "drive", None)
    if sim_drive is None:
        raise ConfigError(f"--drive {args.drive}: not a simulated drive")
    frames = list(range(args.first, args.first + args.frames * args.step, args.step))
    if frames[-1] >= len(drive):
        raise ConfigError(f"--drive {args.drive}: {len(drive)} frames; frame {frames[-1]} asked for")
    t0 = time.perf_counter()
    with one_core() as cpu:
        # the checks' pass is not timed (its mean-power renders and statistics between the
        # scans evict what a scan keeps in cache); then timed rounds over every setting in turn,
        # every other round in the reverse order, so that the machine's drift during the run
        # weighs on each alike
        rendered = {name: render(sim_drive, cfg, frames) for name, cfg in configs.items()}
        by_round: dict[str, list[float]] = {name: [] for name in configs}
        for k in range(args.rounds):
            for name, cfg in list(configs.items())[:: -1 if k % 2 else 1]:
                again = render(sim_drive, cfg, frames, checks=False)
                rendered[name]["seconds"] += again["seconds"]
                rendered[name]["window_seconds"] += again["window_seconds"]
                by_round[name].append(again["ms_median"])
    ref = rendered[""]
    ref_ms = 1e3 * float(np.median(ref["seconds"]))
    rows = {}
    for name, r in rendered.items():
        ms = 1e3 * float(np.median(r["seconds"]))
        rows[name or "as it is"] = {
            "ms_median": ms,
            "ms_median_by_round": by_round[name],
            "scans_timed": len(r["seconds"]),
            # a scan that rasterised its window, beyond the median scan
            "window_ms_median": 1e3 * float(np.median(r["window_seconds"])) - ms if r["window_seconds"] else None,
            "time_against_as_it_is": ms / ref_ms,
            # the same ratio round by round, each against the round's own reference (the VM's
            # speed drifts by tens of percent over minutes): its median is the figure printed
            "time_against_as_it_is_by_round": [a / b for a, b in zip(by_round[name], by_round[""], strict=True)],
            "time_against_as_it_is_median_of_rounds": float(np.median(np.divide(by_round[name], by_round[""]))),
            **fidelity(ref, r),
        }
    print(
        f"{args.drive}, frames {frames[0]}..{frames[-1]} every {args.step}; one core (CPU {cpu}); {args.rounds} "
        f"rounds; the simulator as it is, per round: {', '.join(f'{x:.1f}' for x in by_round[''])} ms"
    )
    head = ["settings", "ms per scan (median)", "time / as it is (median of rounds)", "mean-power correlation"]
    head += [*CHECKED, "passes"]
    print("| " + " | ".join(head + [f"{k} difference" for k in SPECKLE]) + " |")
    print("|" + "---|" * (len(head) + len(SPECKLE)))
    for name, r in rows.items():
        ratios = " | ".join(f"{r['structure_ratios'][k]:.3f}" for k in CHECKED)
        speckle = " | ".join(f"{r['speckle_differences'][k]:+.4f}" for k in SPECKLE)
        cells = (
            f"{r['ms_median']:.1f} | {r['time_against_as_it_is_median_of_rounds']:.3f} | "
            f"{r['mean_power_correlation']:.3f} | "
            f"{ratios} | {r['passes']} | {speckle}"
        )
        print(f"| {name} | {cells} |")
    windows = [r["window_ms_median"] for r in rows.values() if r["window_ms_median"] is not None]
    if windows:
        print(f"a scan that rasterised its window took {min(windows):.0f}-{max(windows):.0f} ms more (per setting)")
    write_report(
        args.json,
        {
            "drive": args.drive,
            "frames": frames,
            "cpu": cpu,
            "rounds": args.rounds,
            "checks": {"min_correlation": MIN_CORRELATION, "structure_tolerance": STRUCTURE_TOLERANCE},
            "rows": rows,
            "seconds": time.perf_counter() - t0,
            "command": command_line("python benchmarks/sim_speed.py", argv),
        },
    )
    print(f"wrote {args.json}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
