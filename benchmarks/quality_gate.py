"""Choose the particle filter's ``trust_quality`` on validation worlds.

``python benchmarks/quality_gate.py [--false-alarms 0.05]``

The filter trusts its map while the exponential average of its measurements' ``quality()``
(``ParticleFilter.map_quality``) is at least ``trust_quality``. On validation drives (seeds
2000-2099, never a test world), each with a map of the wrong place (another validation world's
imagery under this drive's georeferencing, as in ``benchmarks/faults.py``), the filter of
``rslpf.run`` runs the fault-free drive and the drive on the wrong map, with GNSS on and off.
``trust_quality`` is the largest threshold (0.01 steps) at which at most ``--false-alarms`` of
the right-map frames are untrusted; the table gives, per drive and GNSS, the share of right-map
frames it leaves untrusted and of wrong-map frames it still trusts, and the ROC AUC of the
averaged and of the raw quality between them. The first 10 s of each run are left out (the
average starts at the first measurement). The runs are those of ``benchmarks/faults.py`` and
share its cache (``$RSLPF_CACHE/faults``), so an interrupted run resumes.

``--suite results/worlds_validation.json`` (``python benchmarks/worlds.py --split validation``)
adds the right-map frames of that suite's drives (their per-frame averaged quality, the first
10 s left out) to the pool the threshold is chosen on, and reports the share left untrusted per
kind of world.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
import time
from dataclasses import replace
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from faults import (  # noqa: E402
    FAULTS,
    RESULTS,
    Measurer,
    cached_run,
    frame_times,
    inject,
    load_inputs,
    radar_images,
    roc_auc,
    run_key,
    run_once,
)

from rslpf.cache import cache_root, write_report  # noqa: E402
from rslpf.cli import (  # noqa: E402
    ArgumentParser,
    cli_main,
    command_line,
    existing_file,
    float_in,
    int_at_least,
    non_negative_int,
    output_file,
)
from rslpf.errors import ConfigError  # noqa: E402

#: (drive, the drive whose imagery is its wrong map): validation worlds only.
VALIDATION_PAIRS = (("urban:2001:1200", "urban:2003:1200"), ("highway:2002:3000", "highway:2004:3000"))
SETTLE_S = 10.0
GRID = np.round(np.arange(0.01, 1.0, 0.01), 2)


def choose_threshold(right: np.ndarray, false_alarms: float) -> float:
    """The largest threshold on ``GRID`` leaving at most ``false_alarms`` of ``right`` below it."""
    right = right[np.isfinite(right)]
    if right.size == 0:
        raise ConfigError("quality_gate: no right-map frames to choose a threshold on")
    ok = [t for t in GRID if np.mean(right < t) <= false_alarms]
    if not ok:
        share = float(np.mean(right < GRID[0]))
        raise ConfigError(
            f"quality_gate: even the lowest threshold {GRID[0]:g} leaves {share:.1%} of the right-map frames "
            f"untrusted, more than --false-alarms {false_alarms:g}"
        )
    return float(max(ok))


def _runs(drive_name: str, other: str, frames: int, particles: int, seed: int, progress: bool) -> dict:
    """The fault-free and whole-drive wrong-map traces of one drive, GNSS on and off."""
    from rslpf.net.checkpoint import file_sha256
    from rslpf.run import RunConfig, estimator_configs
    from rslpf.sensor.model import DEFAULT_WEIGHTS, SensorModel

    drive, wrong = load_inputs(drive_name, frames, other)
    sensor = SensorModel.pretrained()
    pf_config, sm_config = estimator_configs(RunConfig(drive_name, ""))
    pf_config = replace(pf_config, n_particles=particles)
    measurer = Measurer(
        sensor, radar_images(drive, sensor, progress), {"right": drive.satellite, "wrong": wrong}, 1.3, math.radians(1)
    )
    key_args = argparse.Namespace(
        drive=drive_name,
        frames=frames,
        wrong_map_from=other,
        seed=seed,
        particles=particles,
        reuse_m=1.3,
        reuse_deg=1.0,
    )
    sha = file_sha256(DEFAULT_WEIGHTS)
    times = frame_times(drive)
    out = {"times": times}
    for fault in (f for f in FAULTS if f.name in ("fault-free", "wrong map, whole drive")):
        for gnss_on in (True, False):
            path = cache_root() / "faults" / f"{run_key(key_args, fault, gnss_on, sha, (pf_config, sm_config))}.npz"
            trace, hit = cached_run(
                path,
                lambda f=fault, g=gnss_on: run_once(
                    inject(drive, f, g, seed), drive.poses, measurer, (pf_config, sm_config), seed
                ),
            )
            print(f"{drive_name}: {fault.name}, GNSS {'on' if gnss_on else 'off'}: {'cached' if hit else 'ran'}",
                  file=sys.stderr)  # fmt: skip
            out[(fault.kind, gnss_on)] = trace
    return out


def _parser() -> ArgumentParser:
    p = ArgumentParser(prog="python benchmarks/quality_gate.py", description=__doc__.split("\n\n")[0])
    p.add_argument("--frames", type=int_at_least(160), default=360, help="each drive's first N frames (4 Hz)")
    p.add_argument("--false-alarms", type=float_in(0, 1, True, False), default=0.05,
                   help="the share of right-map frames that may be left untrusted")  # fmt: skip
    p.add_argument("--particles", type=int_at_least(2), default=2000)
    p.add_argument("--seed", type=non_negative_int, default=0)
    p.add_argument("--threads", type=non_negative_int, default=1, help="torch threads (0: torch's default)")
    p.add_argument("--json", type=output_file, default=RESULTS / "quality_gate.json", help="write every figure here")
    p.add_argument(
        "--suite",
        type=existing_file,
        default=None,
        help="a benchmarks/worlds.py record file whose right-map frames join the pool",
    )
    p.add_argument("--no-progress", action="store_true")
    return p


def suite_traces(path: Path) -> dict[str, list[np.ndarray]]:
    """Per kind of world, each drive's averaged map quality after the first SETTLE_S (4 Hz frames)
    from a benchmarks/worlds.py record file; ConfigError if a record lacks the trace."""
    try:
        records = json.loads(Path(path).read_text())["worlds"]
        drives = [str(r["drive"]) for r in records]
    except (ValueError, KeyError, TypeError) as e:
        raise ConfigError(f"--suite {path}: not a benchmarks/worlds.py record file ({type(e).__name__}: {e})") from None
    out: dict[str, list[np.ndarray]] = {}
    for drive, r in zip(drives, records, strict=True):
        if "map_quality" not in r:
            raise ConfigError(f"--suite {path}: {drive} has no per-frame map quality (an older record)")
        try:
            trace = np.array([np.nan if q is None else q for q in r["map_quality"]], float)[int(SETTLE_S * 4) :]
        except (ValueError, TypeError):
            raise ConfigError(f"--suite {path}: {drive}'s map quality is not a list of numbers") from None
        out.setdefault(drive.split(":")[0], []).append(trace)
    return out


@cli_main
def main(argv: list[str] | None = None) -> int:
    import torch

    args = _parser().parse_args(argv)
    t0 = time.perf_counter()
    if args.threads:
        torch.set_num_threads(args.threads)
    suite = suite_traces(args.suite) if args.suite else {}  # a bad file fails before the runs
    per_run = []
    right_all, wrong_all = [], []
    for drive_name, other in VALIDATION_PAIRS:
        runs = _runs(drive_name, other, args.frames, args.particles, args.seed, not args.no_progress)
        settled = runs["times"] >= SETTLE_S
        for gnss_on in (True, False):
            right, wrong = runs[("none", gnss_on)], runs[("wrong_map", gnss_on)]
            per_run.append(
                dict(
                    drive=drive_name,
                    wrong_map_from=other,
                    gnss="on" if gnss_on else "off",
                    right=right.map_quality[settled],
                    wrong=wrong.map_quality[settled],
                    auc_average=roc_auc(right.map_quality[settled], wrong.map_quality[settled]),
                    auc_raw=roc_auc(right.quality[settled], wrong.quality[settled]),
                )
            )
            right_all.append(right.map_quality[settled])
            wrong_all.append(wrong.map_quality[settled])
    pool = right_all + [t for traces in suite.values() for t in traces]
    threshold = choose_threshold(np.concatenate(pool), args.false_alarms)
    where = f" (with the {sum(map(len, suite.values()))} drives of {args.suite})" if suite else ""
    print(f"trust_quality {threshold:.2f}: at most {args.false_alarms:.0%} of the right-map frames untrusted{where}")
    suite_untrusted = {}
    for kind, traces in suite.items():
        q = np.concatenate(traces)
        q = q[np.isfinite(q)]
        suite_untrusted[kind] = float(np.mean(q < threshold))
        print(f"{args.suite}: {kind}, {len(traces)} drives: right map untrusted on {suite_untrusted[kind]:.1%}")
    print(
        "| drive | wrong map | GNSS | right-map frames untrusted | wrong-map frames trusted | AUC averaged | AUC raw |"
    )
    print("|---|---|---|---|---|---|---|")
    rows = []
    for r in per_run:
        right, wrong = r.pop("right"), r.pop("wrong")
        r["right_untrusted"] = float(np.mean(~(right[np.isfinite(right)] >= threshold)))
        r["wrong_trusted"] = float(np.mean(wrong[np.isfinite(wrong)] >= threshold))
        r["right_mean"], r["wrong_mean"] = float(np.nanmean(right)), float(np.nanmean(wrong))
        rows.append(r)
        print(
            f"| {r['drive']} | {r['wrong_map_from']} | {r['gnss']} | {r['right_untrusted']:.1%} | "
            f"{r['wrong_trusted']:.1%} | {r['auc_average']:.3f} | {r['auc_raw']:.3f} |"
        )
    seconds = time.perf_counter() - t0
    print(f"{seconds:.0f} s")
    write_report(
        args.json,
        dict(
            trust_quality=threshold,
            false_alarms=args.false_alarms,
            frames=args.frames,
            settle_s=SETTLE_S,
            rows=rows,
            suite=str(args.suite) if args.suite else None,
            suite_right_untrusted=suite_untrusted,
            seconds=seconds,
            command=command_line("python benchmarks/quality_gate.py", argv),
        ),
    )
    return 0


if __name__ == "__main__":
    sys.exit(main())
