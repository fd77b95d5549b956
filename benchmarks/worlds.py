"""Figures over many worlds: ``rslpf.run``'s pipeline on a suite of simulated worlds nobody tuned on.

``python benchmarks/worlds.py [--split test|validation] [--set NAME=VALUE ...]``

The test suite is six urban and four highway worlds from the test seeds (0-999) that no test,
document or benchmark names otherwise and no choice was made on; the validation suite takes
seeds from the validation range (2000-2099) for choices. Each world is one drive (``--urban-length``
/ ``--highway-length`` metres, every frame at 4 Hz) through the whole ``rslpf.run`` pipeline
(the shipped RSL-Net imagery weights, the tuned filter and smoother presets): per-frame RSL-Net at
the GNSS prior, the particle filter, the smoother and GNSS alone, scored against the truth.
Printed: each world's mean e_xy per method and the length of its GNSS's mean offset (the drive's
mean GNSS bias, which over one drive the map alignment cannot tell from the map's own error), and
per kind the mean and the spread (standard deviation) over worlds, with the share of worlds whose
fused error lies below its GNSS-alone error.

Each world's figures are cached (``$RSLPF_CACHE/worlds``, keyed by the code, the weights and the
settings), so an interrupted suite resumes with the worlds it has not finished. ``--jobs N`` runs N
worlds at once in worker processes (``--threads`` torch threads and one OpenCV thread each): on a
machine with N free cores the suite takes about 1/N of the time, with each world's figures those
of a serial run at the same thread count.
"""

from __future__ import annotations

import inspect
import json
import sys
import time
from concurrent.futures import ProcessPoolExecutor
from multiprocessing import get_context
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from common import code_digest  # noqa: E402
from quality_gate import choose_threshold  # noqa: E402

from rslpf.cache import atomic_path, cache_root, digest, write_report  # noqa: E402
from rslpf.cli import (  # noqa: E402
    ArgumentParser,
    cli_main,
    command_line,
    int_at_least,
    name_value,
    non_negative_int,
    output_file,
    positive_float,
)

RESULTS = Path(__file__).resolve().parent / "results"
#: Seeds of the suites: the test seeds appear nowhere else in the repository.
SUITES = {
    "test": {"urban": (421, 433, 457, 479, 491, 503), "highway": (431, 447, 463, 487)},
    "validation": {"urban": (2010, 2011, 2012, 2013, 2014, 2015), "highway": (2016, 2017, 2018, 2019)},
}
METHODS = ("per_frame", "particle_filter", "smoother", "gnss")
#: The estimator settings of ``rslpf.run.RunConfig`` a suite may override (``--set NAME=VALUE``), for
#: choices made on the validation suite.
SETTINGS = (
    "likelihood_exponent",
    "gnss_exponent",
    "gnss_outlier_weight",
    "smoother_gnss_sigma_scale",
    "map_shift_sigma",
)


def world_names(split: str, urban_length: float, highway_length: float) -> list[str]:
    """The suite's drive names, KIND:SEED:LENGTH."""
    lengths = {"urban": urban_length, "highway": highway_length}
    return [f"{kind}:{seed}:{lengths[kind]:g}" for kind, seeds in SUITES[split].items() for seed in seeds]


def mean_offset(track: np.ndarray, truth: np.ndarray) -> list[float] | None:
    """A track's mean world-frame position error (east, north) in metres over the frames it has:
    the part of its error one constant offset explains (for GNSS, the drive's mean bias, which one
    drive cannot tell from the map's own error)."""
    d = np.asarray(track, float)[:, :2] - np.asarray(truth, float)[:, :2]
    d = d[np.isfinite(d).all(1)]
    return [float(v) for v in d.mean(0)] if len(d) else None


def gnss_offset(name: str) -> list[float] | None:
    """The drive's mean GNSS error (east, north) in metres, from the (cached) drive alone."""
    from rslpf.data.drives import load_drive

    drive = load_drive(name)
    return mean_offset(drive.gnss, drive.poses)


#: ``NAME=VALUE`` of ``--set``: one of ``SETTINGS`` and a finite number.
setting_argument = name_value({name: float for name in SETTINGS})


def run_world(name: str, particles: int, seed: int, settings: dict[str, float] | None = None) -> dict:
    """One world through ``rslpf.run``'s pipeline (``settings``: RunConfig estimator fields that
    replace the preset's): each method's figures, the run's timings and warnings."""
    import torch

    from rslpf.data.drives import load_drive
    from rslpf.run import RunConfig, run_pipeline, run_warnings, score_tracks
    from rslpf.sensor.model import SensorModel

    t0 = time.perf_counter()
    # the suite's own thread count (--threads, set in each worker), beside the scan prefetcher
    cfg = RunConfig(name, "", particles=particles, seed=seed, threads=torch.get_num_threads(), **(settings or {}))
    sensor = SensorModel.pretrained()
    drive = load_drive(name)
    res = run_pipeline(drive, sensor, cfg)
    warnings, final = run_warnings(drive, res["filter"], res["measurer"])
    scores = score_tracks(drive, res["tracks"], cfg.skip_first)
    return dict(
        drive=name,
        frames=len(drive),
        length_m=float(drive.length_m),
        methods={k: {**scores[k], "mean_offset_m": mean_offset(res["tracks"][k], drive.poses)} for k in METHODS},
        # the filter's averaged measurement quality per frame (None before its first measurement)
        map_quality=[
            None if not np.isfinite(r.map_quality) else round(float(r.map_quality), 4) for r in res["filter"].log
        ],
        warnings=warnings,
        filter_final=final,
        timings=res["timings"],
        seconds=time.perf_counter() - t0,
    )


def world_cache_path(name: str, particles: int, seed: int, weights_sha: str, settings: dict[str, float]) -> Path:
    """Where ``run_world``'s record for these settings, this code and these weights is cached."""
    code = digest([code_digest(), inspect.getsource(run_world)])
    key = dict(
        drive=name, particles=particles, seed=seed, weights=weights_sha, code=code, settings=sorted(settings.items())
    )
    return cache_root() / "worlds" / f"{name.replace(':', '_')}_{digest(key)}.json"


def cached_world(
    name: str, particles: int, seed: int, weights_sha: str, settings: dict[str, float] | None = None
) -> tuple[dict, bool]:
    """``run_world``'s record from the cache, or computed and cached."""
    settings = settings or {}
    path = world_cache_path(name, particles, seed, weights_sha, settings)
    if path.is_file():
        return json.loads(path.read_text()), True
    record = run_world(name, particles, seed, settings)
    path.parent.mkdir(parents=True, exist_ok=True)
    with atomic_path(path) as tmp:
        Path(tmp).write_text(json.dumps(record, default=float))
    return record, False


def _worker_init(threads: int) -> None:
    import cv2
    import torch

    cv2.setNumThreads(1)
    if threads:
        torch.set_num_threads(threads)


def suite_records(
    names: list[str],
    particles: int,
    seed: int,
    weights_sha: str,
    jobs: int,
    threads: int,
    settings: dict[str, float] | None = None,
) -> list[dict]:
    """Every world's record (``settings`` as in ``run_world``), in ``names``' order, from the cache
    or computed; with ``jobs > 1``, ``jobs`` worlds at a time in spawned worker processes
    (``threads`` torch threads each, 0: torch's default). Each world is reported on stderr, in
    ``names``' order; the first world that fails cancels those not yet started and raises."""

    def report(name: str, record: dict, hit: bool) -> dict:
        done = "cached" if hit else f"ran in {record['seconds']:.0f} s"
        print(f"{name}: {done}", file=sys.stderr, flush=True)
        return record

    if jobs <= 1:
        return [report(n, *cached_world(n, particles, seed, weights_sha, settings)) for n in names]
    context = get_context("spawn")
    with ProcessPoolExecutor(jobs, mp_context=context, initializer=_worker_init, initargs=(threads,)) as pool:
        futures = [pool.submit(cached_world, n, particles, seed, weights_sha, settings) for n in names]
        try:
            return [report(n, *f.result()) for n, f in zip(names, futures, strict=True)]
        except BaseException:
            pool.shutdown(wait=False, cancel_futures=True)
            raise


def _pooled_untrusted(rows: list[dict]) -> float | None:
    """The share of frames (from the filter's initialisation on) that did not trust the map,
    pooled over the worlds."""
    shares = [(r["filter_final"].get("map_untrusted_share"), r["frames"]) for r in rows]
    shares = [(s, n) for s, n in shares if s is not None]
    return float(sum(s * n for s, n in shares) / sum(n for _, n in shares)) if shares else None


def summarise_suite(records: list[dict]) -> dict:
    """Per kind (urban, highway): each method's mean e_xy, averaged over worlds, with the spread
    over worlds (standard deviation), and the share of worlds whose fused estimate beats GNSS."""
    out: dict = {}
    for kind in ("urban", "highway"):
        rows = [r for r in records if r["drive"].startswith(kind)]
        if not rows:
            continue
        e = {m: np.array([r["methods"][m]["e_xy_mean"] for r in rows], float) for m in METHODS}
        out[kind] = {
            "worlds": len(rows),
            **{m: {"mean": float(v.mean()), "std": float(v.std(ddof=1)) if v.size > 1 else 0.0} for m, v in e.items()},
            "filter_below_gnss": float(np.mean(e["particle_filter"] < e["gnss"])),
            "smoother_below_gnss": float(np.mean(e["smoother"] < e["gnss"])),
            # right maps all: how often the filter's map trust says otherwise, pooled over frames
            "map_untrusted_share": _pooled_untrusted(rows),
            "map_untrusted_at_end": float(np.mean([not r["filter_final"].get("map_trusted", True) for r in rows])),
        }
        traces = [np.array(r["map_quality"], float) for r in rows if "map_quality" in r]
        if len(traces) == len(rows):
            q = np.concatenate(traces)
            out[kind]["trust_quality_for_5pct"] = choose_threshold(q, 0.05)
    return out


def _table(records: list[dict], summary: dict) -> str:
    lines = [
        "| world | frames | per-frame RSL-Net | particle filter | smoother | GNSS | GNSS mean offset | warnings |",
        "|---|---|---|---|---|---|---|---|",
    ]
    for r in records:
        e = [f"{r['methods'][m]['e_xy_mean']:.2f}" for m in METHODS]
        offset = r.get("gnss_offset_m")
        bias = f"{np.hypot(*offset):.2f}" if offset else "-"
        lines.append(f"| {r['drive']} | {r['frames']} | {' | '.join(e)} | {bias} | {len(r['warnings'])} |")
    for kind, s in summary.items():
        cells = [f"{s[m]['mean']:.2f} +- {s[m]['std']:.2f}" for m in METHODS]
        lines.append(f"| **{kind}, {s['worlds']} worlds** | | {' | '.join(cells)} | | |")
    return "\n".join(lines)


def _parser() -> ArgumentParser:
    p = ArgumentParser(prog="python benchmarks/worlds.py", description=__doc__.split("\n\n")[0])
    p.add_argument("--split", choices=sorted(SUITES), default="test", help="the suite of worlds")
    p.add_argument("--urban-length", type=positive_float, default=1200.0, help="each urban drive's length (m)")
    p.add_argument("--highway-length", type=positive_float, default=3000.0, help="each highway drive's length (m)")
    p.add_argument("--particles", type=int_at_least(2), default=2000)
    p.add_argument("--seed", type=non_negative_int, default=0, help="the filter's seed")
    p.add_argument("--threads", type=non_negative_int, default=1, help="torch threads (0: torch's default)")
    p.add_argument("--jobs", type=int_at_least(1), default=1, help="worlds run at once, in worker processes")
    p.add_argument(
        "--set",
        type=setting_argument,
        action="append",
        default=[],
        metavar="NAME=VALUE",
        help=f"an estimator setting in place of the preset's (repeatable; NAME one of {', '.join(SETTINGS)})",
    )
    p.add_argument(
        "--json", type=output_file, default=None, help="write every figure here (default results/worlds_SPLIT.json)"
    )
    return p


@cli_main
def main(argv: list[str] | None = None) -> int:
    import torch

    from rslpf.net.checkpoint import file_sha256
    from rslpf.sensor.model import DEFAULT_WEIGHTS

    args = _parser().parse_args(argv)
    if args.threads:
        torch.set_num_threads(args.threads)
    t0 = time.perf_counter()
    sha = file_sha256(DEFAULT_WEIGHTS)
    names = world_names(args.split, args.urban_length, args.highway_length)
    settings = dict(args.set)
    records = suite_records(names, args.particles, args.seed, sha, args.jobs, args.threads, settings)
    for r in records:  # records cached before the offsets were kept: the drive's alone is cheap
        r.setdefault("gnss_offset_m", r["methods"]["gnss"].get("mean_offset_m") or gnss_offset(r["drive"]))
    summary = summarise_suite(records)
    changed = "".join(f", {k}={v:g}" for k, v in settings.items())
    print(
        f"{args.split} worlds; shipped RSL-Net, rslpf.run's filter ({args.particles} particles, seed {args.seed}"
        f"{changed})"
    )
    print("mean e_xy (m) per world; per kind the mean +- standard deviation over worlds")
    print(_table(records, summary))
    for kind, s in summary.items():
        line = (
            f"{kind}: particle filter below GNSS on {s['filter_below_gnss']:.0%} of the worlds, smoother on "
            f"{s['smoother_below_gnss']:.0%}"
        )
        if s["map_untrusted_share"] is not None:
            line += (
                f"; the filter distrusted these right maps on {s['map_untrusted_share']:.1%} of the frames and at "
                f"the end of {s['map_untrusted_at_end']:.0%} of the drives"
            )
        if "trust_quality_for_5pct" in s:
            line += f"; 5% of their frames average a quality below {s['trust_quality_for_5pct']:.2f}"
        print(line)
    seconds = time.perf_counter() - t0
    print(f"{seconds:.0f} s")
    write_report(
        args.json or RESULTS / f"worlds_{args.split}.json",
        dict(
            split=args.split,
            settings={k: v for k, v in vars(args).items() if k != "json"},
            worlds=records,
            summary=summary,
            seconds=seconds,
            command=command_line("python benchmarks/worlds.py", argv),
        ),
    )
    return 0


if __name__ == "__main__":
    sys.exit(main())
