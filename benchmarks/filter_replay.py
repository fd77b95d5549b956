"""Estimator settings tried in seconds: record a suite's closed-loop measurements once, replay variants.

    python benchmarks/filter_replay.py [--split validation] [--variant "motion_variance_scale=2,map_shift_sigma=3" ...]

A suite world through ``rslpf.run`` takes minutes, nearly all of it the radar simulator and the
network, so the filter's settings cannot be searched by running it again for each. The first pass
records, once per world (cached: ``$RSLPF_CACHE/replay``, keyed by the code, the weights and the
filter's seed), every measurement that the shipped RSL-Net made at the filter's predictions as
``rslpf.run`` runs it. The second replays them open loop through the particle filter with each
``--variant``'s settings (and, with ``--smoother``, through the smoother) and scores the
estimates against the truth: per world, the mean e_xy over ``--seeds`` filter seeds, and the means
over the urban worlds, the highway worlds and all of them. The crops stay where the recording
filter put them, so a variant sees the measurements it would have had to within its own
prediction's difference, inside a search space of +-83 m: a first cut, to be confirmed closed loop
(``benchmarks/worlds.py``). Choices are made on the validation suite only.

Variant settings: ``likelihood_exponent``, ``gnss_exponent``, ``n_particles``,
``resample_threshold`` (the filter's), ``motion_variance_scale`` (the filter's odometry variances
against the odometry model's own), ``map_shift_sigma`` and ``map_exponent`` (its map alignment's
prior sigma on the map's shift, m, and its tempering); the smoother takes ``map_shift_sigma`` too.
The smoother's own (``smoother_*``, with ``--smoother``): ``likelihood_exponent``,
``gnss_sigma_scale``, ``motion_variance_scale``, ``max_modes``, ``min_sigma_xy``,
``map_shift_sigma`` (its alone), ``gnss_bias_sigma`` and ``gnss_bias_tau`` (its GNSS bias model,
m and s, in its graph and its map alignment). The smoother runs on the recording filter's
measurements, as in ``rslpf.run``, so a variant of the smoother alone replays it exactly.
"""

from __future__ import annotations

import sys
import time
from concurrent.futures import ProcessPoolExecutor
from dataclasses import replace
from multiprocessing import get_context
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from common import code_digest  # noqa: E402
from worlds import SUITES, world_names  # noqa: E402

from rslpf.cache import atomic_path, cache_root, digest, write_report  # noqa: E402
from rslpf.cli import ArgumentParser, cli_main, command_line, int_at_least, output_file  # noqa: E402
from rslpf.errors import ConfigError  # noqa: E402

RESULTS = Path(__file__).resolve().parent / "results"
#: What a variant may set, and the type of its value.
SETTINGS = {
    "likelihood_exponent": float,
    "gnss_exponent": float,
    "n_particles": int,
    "resample_threshold": float,
    "motion_variance_scale": float,
    "map_shift_sigma": float,
    "map_exponent": float,
    "smoother_likelihood_exponent": float,
    "smoother_gnss_sigma_scale": float,
    "smoother_motion_variance_scale": float,
    "smoother_max_modes": int,
    "smoother_min_sigma_xy": float,
    "smoother_map_shift_sigma": float,
    "smoother_gnss_bias_sigma": float,
    "smoother_gnss_bias_tau": float,
}
KINDS = ("urban", "highway", "all")
FIELDS = ("prior_pose", "grid_x", "grid_y", "log_surface", "headings", "rotation_probs", "floor")


def variant(text: str) -> dict[str, float]:
    """``NAME=VALUE[,NAME=VALUE...]`` (an empty string: the settings as they are)."""
    out: dict[str, float] = {}
    for item in filter(None, (t.strip() for t in text.split(","))):
        name, _, value = item.partition("=")
        if name not in SETTINGS or not value:
            raise ConfigError(f"--variant {text!r}: {item!r} is not NAME=VALUE with NAME one of {', '.join(SETTINGS)}")
        try:
            out[name] = SETTINGS[name](value)
        except ValueError:
            raise ConfigError(f"--variant {text!r}: {value!r} is not a {SETTINGS[name].__name__}") from None
    return out


def configs(settings: dict[str, float]):
    """The filter's and the smoother's configs of ``rslpf.run`` with ``settings`` in place."""
    from rslpf.estimators.motion_model import MotionNoise
    from rslpf.run import RunConfig, estimator_configs

    pf, sm = estimator_configs(RunConfig("replay", ""))
    s = dict(settings)
    if "motion_variance_scale" in s:
        pf = replace(pf, motion=MotionNoise().inflated(s.pop("motion_variance_scale")))
    shift, exponent = s.pop("map_shift_sigma", None), s.pop("map_exponent", None)
    if pf.map_alignment is not None:
        changed = {k: v for k, v in (("shift_sigma_m", shift), ("exponent", exponent)) if v is not None}
        pf = replace(pf, map_alignment=replace(pf.map_alignment, **changed))
    if sm.map_alignment is not None and shift is not None:
        sm = replace(sm, map_alignment=replace(sm.map_alignment, shift_sigma_m=shift))
    own = {k.removeprefix("smoother_"): s.pop(k) for k in list(s) if k.startswith("smoother_")}
    return replace(pf, **s), smoother_config(sm, own)


def smoother_config(sm, own: dict[str, float]):
    """``sm`` with the smoother's own settings ``own`` (SETTINGS' names less ``smoother_``)."""
    from rslpf.estimators.gnss_bias import GnssBias
    from rslpf.estimators.motion_model import MotionNoise

    own = dict(own)
    if "motion_variance_scale" in own:
        sm = replace(sm, motion=MotionNoise().inflated(own.pop("motion_variance_scale")))
    bias = {k: own.pop(f"gnss_bias_{k}") for k in ("sigma", "tau") if f"gnss_bias_{k}" in own}
    if bias and sm.gnss_bias is not None:
        model = GnssBias(bias.get("sigma", sm.gnss_bias.sigma_m), bias.get("tau", sm.gnss_bias.tau_s))
        sm = replace(sm, gnss_bias=model)
        if sm.map_alignment is not None and sm.map_alignment.gnss_bias is not None:
            sm = replace(sm, map_alignment=replace(sm.map_alignment, gnss_bias=model))
    shift = own.pop("map_shift_sigma", None)
    if shift is not None and sm.map_alignment is not None:
        sm = replace(sm, map_alignment=replace(sm.map_alignment, shift_sigma_m=shift))
    return replace(sm, **own)


def record_path(name: str, weights_sha: str, seed: int) -> Path:
    key = dict(drive=name, weights=weights_sha, code=code_digest(), seed=seed)
    return cache_root() / "replay" / f"{name.replace(':', '_')}_{digest(key)}.npz"


def record_world(name: str, weights_sha: str, seed: int) -> Path:
    """The world's closed-loop measurements (``rslpf.run``'s filter, its crops at the filter's
    predictions), from the cache or recorded and cached."""
    path = record_path(name, weights_sha, seed)
    if path.is_file():
        return path
    from rslpf.data.drives import load_drive
    from rslpf.data.prefetch import ScanPrefetcher
    from rslpf.estimators.filter import run_filter
    from rslpf.run import FrameMeasurer, RunConfig, estimator_configs
    from rslpf.sensor.model import SensorModel

    drive = load_drive(name)
    pf, _ = estimator_configs(RunConfig(name, ""))
    n = len(drive)
    measured = np.zeros(n, bool)
    arrays: dict[str, list] = {f: [] for f in FIELDS}
    prefetcher = ScanPrefetcher(drive, range(n))
    measurer = FrameMeasurer(drive, SensorModel.pretrained(), prefetcher.scan)

    def closed_loop(i: int, predicted: np.ndarray):
        m = measurer(i, [predicted])[0]
        if m is not None:
            measured[i] = True
            for f in FIELDS:
                arrays[f].append(np.asarray(getattr(m, f), np.float32 if f == "log_surface" else np.float64))
        return m

    with prefetcher:
        run_filter(drive, closed_loop, pf, seed=seed)
    path.parent.mkdir(parents=True, exist_ok=True)
    with atomic_path(path) as tmp:
        np.savez_compressed(tmp, drive=name, measured=measured, **{f: np.stack(v) for f, v in arrays.items()})
    return path


def load_measurements(path: Path) -> tuple[str, list]:
    """The world's name and its measurements, one per frame (None where there was none)."""
    from rslpf.sensor.measurement import Measurement

    with np.load(path) as z:
        data = {f: z[f] for f in FIELDS}
        measured, name = z["measured"], str(z["drive"])
    out, k = [], 0
    for ok in measured:
        if not ok:
            out.append(None)
            continue
        fields = {f: data[f][k] for f in FIELDS}
        fields.update(log_surface=fields["log_surface"].astype(np.float64), floor=float(fields["floor"]))
        out.append(Measurement(**fields))
        k += 1
    return name, out


def replay_world(path: Path, variants: list[dict], seeds: int, smoother: bool) -> dict:
    """Each variant's mean e_xy on the world, filter (mean over seeds) and smoother."""
    from rslpf.data.drives import load_drive
    from rslpf.estimators.filter import run_filter
    from rslpf.estimators.smoother import smooth_drive
    from rslpf.evaluation.metrics import summarise
    from rslpf.run import dead_reckoning

    name, measurements = load_measurements(path)
    drive = load_drive(name)
    out, filter_runs = [], {}
    for settings in variants:
        pf, sm = configs(settings)
        key = repr(pf)  # variants of the smoother alone share the filter's runs
        if key not in filter_runs:
            filter_runs[key] = [run_filter(drive, measurements, pf, seed=seed) for seed in range(seeds)]
        runs = filter_runs[key]
        errors = [summarise(run.estimates, drive.poses)["e_xy_mean"] for run in runs]
        estimates = runs[0].estimates  # the smoother starts from seed 0's, as rslpf.run's from its filter's
        row = {"particle_filter": float(np.mean(errors)), "particle_filter_by_seed": errors}
        if smoother:
            summaries = [None if m is None else m.summary(sm.max_modes, sm.mode_separation_m) for m in measurements]
            initial = np.where(np.isfinite(estimates), estimates, dead_reckoning(drive))
            smooth = smooth_drive(drive, summaries, sm, initial_poses=initial, covariances=False)
            row["smoother"] = summarise(smooth.estimates, drive.poses)["e_xy_mean"]
        out.append(row)
    return {"drive": name, "variants": out}


def _pool(jobs: int):
    return ProcessPoolExecutor(jobs, mp_context=get_context("spawn"))


def _parser() -> ArgumentParser:
    p = ArgumentParser(prog="python benchmarks/filter_replay.py", description=__doc__.split("\n\n")[0])
    p.add_argument("--split", choices=sorted(SUITES), default="validation", help="the suite of worlds")
    p.add_argument("--urban-length", type=float, default=1200.0, help="each urban drive's length (m)")
    p.add_argument("--highway-length", type=float, default=3000.0, help="each highway drive's length (m)")
    p.add_argument("--worlds", nargs="+", default=None, help="these drives instead of the suite")
    p.add_argument(
        "--variant",
        action="append",
        type=variant,
        default=None,
        help='settings to replay, e.g. "map_shift_sigma=3" (repeatable; the settings as they are always come first)',
    )
    p.add_argument("--seeds", type=int_at_least(1), default=2, help="filter seeds per variant")
    p.add_argument("--smoother", action="store_true", help="replay the smoother too")
    p.add_argument("--jobs", type=int_at_least(1), default=1, help="worlds at once, in worker processes")
    p.add_argument("--json", type=output_file, default=RESULTS / "filter_replay.json", help="write every figure here")
    return p


@cli_main
def main(argv: list[str] | None = None) -> int:
    from rslpf.net.checkpoint import file_sha256
    from rslpf.sensor.model import DEFAULT_WEIGHTS

    args = _parser().parse_args(argv)
    t0 = time.perf_counter()
    names = args.worlds or world_names(args.split, args.urban_length, args.highway_length)
    variants = [{}, *(v for v in args.variant or [] if v)]
    sha = file_sha256(DEFAULT_WEIGHTS)
    with _pool(args.jobs) as pool:
        paths = list(pool.map(record_world, names, [sha] * len(names), [0] * len(names)))
        print(f"recorded {len(paths)} worlds ({time.perf_counter() - t0:.0f} s)", file=sys.stderr)
        n = len(paths)
        worlds = list(pool.map(replay_world, paths, [variants] * n, [args.seeds] * n, [args.smoother] * n))
    rows = []
    for k, settings in enumerate(variants):
        row = {"settings": settings}
        for method in ("particle_filter", "smoother") if args.smoother else ("particle_filter",):
            per_world = {w["drive"]: w["variants"][k][method] for w in worlds}
            by_kind = {
                kind: float(np.mean([e for n, e in per_world.items() if n.startswith(kind)]))
                for kind in ("urban", "highway")
                if any(n.startswith(kind) for n in per_world)
            }
            row[method] = {"per_world": per_world, **by_kind, "all": float(np.mean(list(per_world.values())))}
        rows.append(row)
        label = ",".join(f"{n}={v:g}" for n, v in settings.items()) or "as they are"
        cells = "; ".join(
            f"{method} " + " / ".join(f"{kind} {row[method][kind]:.3f}" for kind in KINDS if kind in row[method])
            for method in row
            if method != "settings"
        )
        print(f"{label}: {cells}")
    seconds = time.perf_counter() - t0
    print(f"{seconds:.0f} s")
    write_report(
        args.json,
        dict(
            worlds=names,
            seeds=args.seeds,
            rows=rows,
            seconds=seconds,
            command=command_line("python benchmarks/filter_replay.py", argv),
        ),
    )
    return 0


if __name__ == "__main__":
    sys.exit(main())
