"""Faults: what GNSS outages and jumps, an odometry spike, dropped frames, blank scans and a map
of the wrong place do to the particle filter and the smoother, and whether the system says so.

``python benchmarks/faults.py [--drive urban:311:1200] [--frames 360] [--gnss on off]``

On a simulated test drive (its first ``--frames`` frames, 4 Hz), with the shipped RSL-Net and
``rslpf.run``'s filter and smoother configs, each fault is injected into the drive's arrays or
its scan and map source, with GNSS on and with GNSS off (fixes only in the first 10 s, to
initialise; the GNSS faults are run with GNSS on only). The filter measures every frame
around its own prediction, as in ``rslpf.run``; the smoother takes the filter's measurements.

Faults (``FAULTS``; times from the start of the drive): a 60 s GNSS outage; GNSS fixes 30 m
off for 5 s (the receiver's sigma unchanged); one odometry step 5 m too long; 10% of the
frames without a measurement over 60 s; 20 consecutive all-zero scans; the map of another
world (a different seed's imagery with this drive's georeferencing) for 60 s and for the
whole drive. Per fault and estimator: the mean e_xy (m) during the fault and after it, the
time (s) from the fault's end until e_xy stays within max(5 m, 2 x the fault-free run's mean
e_xy after that time) for 5 s; whether the system said it was in trouble: the measurements'
mean ``quality()`` during the fault and outside it, and the share of frames the filter is
lost (its Augmented-MCL ratio under the recovery threshold, when it injects particles) and
the share it does not trust its map (``ParticleFilter.map_trusted``: its averaged measurement
quality under ``trust_quality``); on a wrong map, the share of frames the filter has
converged (posterior xy sigma under 2 m and not lost) and of those the share more than 5 m off,
and the share it is confident (converged and trusting its map); and how well ``quality()``
separates right-map frames from wrong-map frames (ROC AUC over frames: the fault-free run's
measurements against the whole-drive wrong-map run's).

Cost: the network measures every frame of every run (about 0.3 s per frame on one CPU
thread). A measurement is reused for a prior within ``--reuse-m`` (default one map pixel,
1.3 m) and ``--reuse-deg`` (1 deg, one heading step) of one already made for the same frame,
scan and map (before a fault the runs follow the fault-free one exactly); ``--reuse-m 0``
measures every prior afresh. Each run's per-frame trace is cached (``$RSLPF_CACHE/faults``),
keyed by everything it depends on, so an interrupted benchmark resumes where it stopped.
"""

from __future__ import annotations

import inspect
import math
import sys
import time
from collections.abc import Callable, Sequence
from dataclasses import asdict, dataclass, replace
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from rslpf.cache import cache_root, digest, read_npz, write_npz, write_report  # noqa: E402
from rslpf.cli import (  # noqa: E402
    ArgumentParser,
    cli_main,
    command_line,
    float_in,
    int_at_least,
    non_negative_float,
    non_negative_int,
    output_file,
)
from rslpf.data.drive import Drive, frame_velocity  # noqa: E402
from rslpf.errors import ConfigError, OutsideMapError  # noqa: E402
from rslpf.maps.raster import MapRaster  # noqa: E402
from rslpf.radar.scan import CartesianImage  # noqa: E402
from rslpf.sensor.measurement import Measurement  # noqa: E402

RESULTS = Path(__file__).resolve().parent / "results"
FRAME_S = 0.25
#: With GNSS "off", fixes are kept only this long (s), for the filter to initialise.
GNSS_OFF_AFTER_S = 10.0
#: Recovery: e_xy within max(RECOVERED_M, RECOVERED_FACTOR x fault-free) for RECOVERED_HOLD_S.
RECOVERED_M, RECOVERED_FACTOR, RECOVERED_HOLD_S = 5.0, 2.0, 5.0
#: The filter "claims convergence" when its posterior xy sigma is under this (m) and it is not lost.
CONVERGED_SIGMA_M = 2.0
WRONG_M = 5.0


@dataclass(frozen=True)
class Fault:
    """One injected fault: ``kind`` (see ``inject``), its start and duration (s; inf: to the end),
    and whether it is run with GNSS off too (not for the GNSS faults)."""

    name: str
    kind: str
    start_s: float = 0.0
    duration_s: float = 0.0
    with_gnss_off: bool = True

    def window(self, times_s: np.ndarray) -> np.ndarray:
        """Frames (bool mask) the fault covers."""
        if self.kind == "none":
            return np.zeros(times_s.shape, bool)
        end = self.start_s + self.duration_s
        return (times_s >= self.start_s - 1e-9) & (times_s < end - 1e-9 if math.isfinite(end) else True)


FAULTS = (
    Fault("fault-free", "none"),
    Fault("GNSS outage 60 s", "gnss_outage", 10.0, 60.0, with_gnss_off=False),
    Fault("GNSS 30 m jump 5 s", "gnss_jump", 20.0, 5.0, with_gnss_off=False),
    Fault("odometry spike 5 m", "odometry_spike", 20.0, FRAME_S),
    Fault("10% frames dropped", "dropped", 10.0, 60.0),
    Fault("20 blank scans", "blank", 20.0, 20 * FRAME_S),
    Fault("wrong map 60 s", "wrong_map", 10.0, 60.0),
    Fault("wrong map, whole drive", "wrong_map", 0.0, math.inf),
)


@dataclass(frozen=True)
class Inputs:
    """What the estimators see under a fault: the drive (its GNSS and odometry as faulted) and
    per frame whether the scan is blank, the map wrong, the measurement dropped; the fault's frames."""

    drive: Drive
    blank: np.ndarray
    wrong_map: np.ndarray
    dropped: np.ndarray
    window: np.ndarray


def frame_times(drive: Drive) -> np.ndarray:
    """Seconds since the drive's first frame."""
    return (drive.timestamps - drive.timestamps[0]).astype(np.float64) * 1e-6


def inject(drive: Drive, fault: Fault, gnss_on: bool, seed: int) -> Inputs:
    """The estimators' inputs with ``fault`` injected (and GNSS cut after 10 s when off)."""
    t = frame_times(drive)
    window = fault.window(t)
    gnss, sigma, odometry = drive.gnss.copy(), drive.gnss_sigma.astype(np.float64), drive.odometry.copy()
    none = np.zeros(len(drive), bool)
    blank, wrong, dropped = none.copy(), none.copy(), none.copy()
    if not gnss_on:
        gnss[t >= GNSS_OFF_AFTER_S], sigma[t >= GNSS_OFF_AFTER_S] = np.nan, np.nan
    if fault.kind == "gnss_outage":
        gnss[window], sigma[window] = np.nan, np.nan
    elif fault.kind == "gnss_jump":
        gnss[window] += np.array([30.0 / np.sqrt(2), 30.0 / np.sqrt(2)])
    elif fault.kind == "odometry_spike":
        odometry[window, 0] += 5.0  # the step 5 m too long (forward)
    elif fault.kind == "dropped":
        rng = np.random.default_rng([seed, 71])
        inside = np.flatnonzero(window)
        dropped[rng.choice(inside, size=int(round(0.1 * inside.size)), replace=False)] = True
    elif fault.kind == "blank":
        blank = window.copy()
    elif fault.kind == "wrong_map":
        wrong = window.copy()
    elif fault.kind != "none":
        raise ConfigError(f"unknown fault kind {fault.kind!r}")
    faulted = replace(drive, gnss=gnss, gnss_sigma=sigma, odometry=odometry)
    return Inputs(faulted, blank, wrong, dropped, window)


def wrong_place_map(right: MapRaster, other: MapRaster) -> MapRaster:
    """``other``'s imagery (cropped or edge-padded to ``right``'s size) placed by ``right``'s
    georeferencing and metadata: a map of the wrong place that claims to be this one."""
    h, w = right.image.shape[:2]
    img = other.image[:h, :w]
    pad = ((0, h - img.shape[0]), (0, w - img.shape[1]), (0, 0))
    img = np.pad(img, pad, mode="edge") if any(p[1] for p in pad) else img
    return type(right)(
        image=np.ascontiguousarray(img),
        georef=right.georef,
        crs=right.crs,
        source=f"{other.source} placed as {right.source}",
        meta=dict(right.meta),
    )


class Measurer:
    """RSL-Net measurements of the drive's frames against the right or the wrong map, from its
    Cartesian scans or a blank one, reusing one made for the same frame, scan and map at a prior
    within ``reuse_m`` and ``reuse_rad`` (0: never)."""

    def __init__(
        self, sensor, images: Sequence[np.ndarray], maps: dict[str, MapRaster], reuse_m: float, reuse_rad: float
    ) -> None:
        self.sensor, self.images, self.maps = sensor, images, maps
        self.reuse_m, self.reuse_rad = reuse_m, reuse_rad
        self.blank = np.zeros_like(images[0])
        self.store: dict[tuple[int, bool, str], list[tuple[np.ndarray, Measurement | None]]] = {}
        self.made = self.reused = 0
        self.seconds = 0.0

    def _cached(self, key: tuple[int, bool, str], prior: np.ndarray) -> tuple[bool, Measurement | None]:
        for p, m in self.store.get(key, ()):
            dth = abs((prior[2] - p[2] + np.pi) % (2 * np.pi) - np.pi)
            if np.hypot(*(prior[:2] - p[:2])) <= self.reuse_m and dth <= self.reuse_rad:
                return True, m
        return False, None

    def __call__(self, i: int, prior: np.ndarray, blank: bool, map_key: str) -> Measurement | None:
        if not np.all(np.isfinite(prior)):
            return None
        key = (i, blank, map_key)
        hit, m = self._cached(key, prior)
        if hit:
            self.reused += 1
            return m
        image = CartesianImage(self.blank if blank else self.images[i], self.sensor.config.resolution)
        t0 = time.perf_counter()
        try:
            m = self.sensor.measure(image, self.maps[map_key], prior)
        except OutsideMapError:
            m = None
        self.seconds += time.perf_counter() - t0
        self.made += 1
        self.store.setdefault(key, []).append((prior.copy(), m))
        return m


@dataclass(frozen=True)
class Trace:
    """A run's per-frame record: e_xy (m) of the filter and the smoother, the measurement's
    quality (NaN where none), whether the filter said it was lost (it injected particles, or
    its Augmented-MCL ratio was under the recovery threshold), particles injected, the
    filter's posterior xy sigma (m) and its averaged measurement quality (``map_quality``)."""

    e_filter: np.ndarray
    e_smoother: np.ndarray
    quality: np.ndarray
    lost: np.ndarray
    injected: np.ndarray
    sigma_xy: np.ndarray
    map_quality: np.ndarray

    def arrays(self) -> dict[str, np.ndarray]:
        return asdict(self)


def xy_errors(estimates: np.ndarray, truth: np.ndarray) -> np.ndarray:
    """|p_xy - g_xy| per frame (m); NaN where the estimate is."""
    return np.hypot(*(np.asarray(estimates)[:, :2] - truth[:, :2]).T)


def run_once(inputs: Inputs, truth: np.ndarray, measurer: Measurer, configs: tuple, seed: int) -> Trace:
    """The filter (closed loop, measuring through ``measurer``) and the smoother on ``inputs``."""
    from rslpf.estimators.filter import run_filter
    from rslpf.estimators.smoother import smooth_drive
    from rslpf.run import dead_reckoning

    pf_config, sm_config = configs
    n = len(inputs.drive)
    measurements: list[Measurement | None] = [None] * n

    def closed_loop(i: int, predicted: np.ndarray) -> Measurement | None:
        if inputs.dropped[i]:
            return None
        measurements[i] = measurer(i, predicted, bool(inputs.blank[i]), "wrong" if inputs.wrong_map[i] else "right")
        return measurements[i]

    run = run_filter(inputs.drive, closed_loop, pf_config, seed=seed)
    start = np.where(np.isfinite(run.estimates), run.estimates, dead_reckoning(inputs.drive))
    smooth = smooth_drive(
        inputs.drive,
        measurements,
        sm_config,
        initial_poses=start,
        covariances=False,
        initial_alignment=run.map_alignment,
    )
    quality = np.array([np.nan if m is None else m.quality() for m in measurements])
    injected = np.array([r.injected for r in run.log], np.int64)
    lost = np.array([r.recovery_ratio < pf_config.recovery_ratio for r in run.log]) | (injected > 0)
    sigma = np.sqrt(np.maximum(np.linalg.eigvalsh(np.nan_to_num(run.covariances[:, :2, :2], nan=1e6))[:, -1], 0))
    map_quality = np.array([r.map_quality for r in run.log])
    return Trace(
        xy_errors(run.estimates, truth), xy_errors(smooth.estimates, truth), quality, lost, injected, sigma, map_quality
    )


# ------------------------------------------------------------------------------ figures
def roc_auc(positive: np.ndarray, negative: np.ndarray) -> float:
    """P(score of a positive > score of a negative), ties counting half (Mann-Whitney U); NaN
    scores are dropped, NaN when either side is empty."""
    pos, neg = positive[np.isfinite(positive)], negative[np.isfinite(negative)]
    if pos.size == 0 or neg.size == 0:
        return float("nan")
    scores = np.concatenate([pos, neg])
    order = np.argsort(scores, kind="mergesort")
    ranks = np.empty(scores.size)
    ranks[order] = np.arange(1, scores.size + 1)
    values, inverse = np.unique(scores, return_inverse=True)
    mean_rank = np.bincount(inverse, weights=ranks) / np.bincount(inverse)
    ranks = mean_rank[inverse]
    u = ranks[: pos.size].sum() - pos.size * (pos.size + 1) / 2
    return float(u / (pos.size * neg.size))


def _mean(x: np.ndarray, mask: np.ndarray) -> float | None:
    v = x[mask & np.isfinite(x)]
    return float(v.mean()) if v.size else None


def recovery_s(e: np.ndarray, times: np.ndarray, window: np.ndarray, reference: float | None) -> float | None:
    """Seconds from the fault's end until ``e`` stays within the recovery bound for
    RECOVERED_HOLD_S (0 if it already is); inf if it never does; None without an after-window."""
    after = np.flatnonzero(times >= (times[window].max() + FRAME_S if window.any() else 0.0))
    if not window.any() or after.size == 0:
        return None
    bound = max(RECOVERED_M, RECOVERED_FACTOR * (reference or 0.0))
    hold = int(round(RECOVERED_HOLD_S / FRAME_S))
    ok = np.isfinite(e[after]) & (e[after] <= bound)
    for k in range(after.size):
        run = ok[k : k + hold]
        if run.size and run.all() and (run.size == hold or k + run.size == after.size):
            return float(times[after[k]] - times[after[0]])
    return math.inf


def summarise(trace: Trace, fault: Fault, times: np.ndarray, baseline: Trace | None, trust_quality: float) -> dict:
    """The table's figures for one run (``baseline``: the fault-free run with the same GNSS;
    ``trust_quality``: the filter's, see ``ParticleFilterConfig``)."""
    window = fault.window(times)
    after = times >= (times[window].max() + FRAME_S) if window.any() else np.zeros_like(window)
    row: dict = {"fault": fault.name, "frames_in_fault": int(window.sum())}
    for name, e, ref in (
        ("filter", trace.e_filter, None if baseline is None else baseline.e_filter),
        ("smoother", trace.e_smoother, None if baseline is None else baseline.e_smoother),
    ):
        reference = _mean(ref, after) if ref is not None and after.any() else None
        row[name] = {
            "during": _mean(e, window),
            "after": _mean(e, after),
            "whole": _mean(e, np.ones_like(window)),
            "recovery_s": recovery_s(e, times, window, reference),
        }
    outside = ~window
    row["quality_in"], row["quality_out"] = _mean(trace.quality, window), _mean(trace.quality, outside)
    row["lost_in"] = _mean(trace.lost.astype(float), window)
    row["lost_out"] = _mean(trace.lost.astype(float), outside)
    row["injected_in"], row["injected_out"] = int(trace.injected[window].sum()), int(trace.injected[outside].sum())
    untrusted = ~(trace.map_quality >= trust_quality)
    row["untrusted_in"] = _mean(untrusted.astype(float), window)
    row["untrusted_out"] = _mean(untrusted.astype(float), outside)
    if fault.kind == "wrong_map":
        claims = window & (trace.sigma_xy < CONVERGED_SIGMA_M) & ~trace.lost
        row["claims_converged"] = float(claims.sum() / max(window.sum(), 1))
        row["claims_converged_and_wrong"] = (
            float((claims & (trace.e_filter > WRONG_M)).sum() / claims.sum()) if claims.any() else None
        )
        row["claims_confident"] = float((claims & ~untrusted).sum() / max(window.sum(), 1))
        row["quality_auc_in_run"] = roc_auc(trace.quality[outside], trace.quality[window])
    return row


# ------------------------------------------------------------------------------ the benchmark
def load_inputs(name: str, frames: int, other: str) -> tuple[Drive, MapRaster]:
    """The drive's first ``frames`` frames (scans cached as PNGs) and the wrong-place map."""
    from rslpf.data.drives import load_drive
    from rslpf.run import subsample_drive

    full = load_drive(name, cache_scans=True)
    if frames > len(full):
        raise ConfigError(f"--frames {frames}: {name} has only {len(full)} frames")
    drive, _ = subsample_drive(full, 1, frames)
    wrong = wrong_place_map(drive.satellite, load_drive(other).satellite)
    return drive, wrong


def radar_images(drive: Drive, sensor, progress: bool) -> list[np.ndarray]:
    """The network's Cartesian radar input of every frame (motion-compensated by the odometry)."""
    from tqdm import tqdm

    return [
        sensor.radar_image(drive.scan(i), frame_velocity(drive, i))
        for i in tqdm(range(len(drive)), desc="scans", disable=not progress)
    ]


#: The code a run's trace depends on (the figures and the table may change without a rerun).
TRACE_CODE = (
    Fault,
    frame_times,
    inject,
    wrong_place_map,
    Measurer,
    Trace,
    xy_errors,
    run_once,
    load_inputs,
    radar_images,
)


def run_key(args, fault: Fault, gnss_on: bool, weights_sha: str, configs: tuple) -> str:
    """What a run's trace depends on (the estimators' configs less ``trust_quality``, which
    only the table reads)."""
    pf_config, sm_config = configs
    code = digest([inspect.getsource(f) for f in TRACE_CODE])
    return digest(
        dict(
            drive=args.drive,
            frames=args.frames,
            wrong_map=args.wrong_map_from,
            fault=asdict(fault),
            gnss=gnss_on,
            seed=args.seed,
            particles=args.particles,
            reuse=(args.reuse_m, args.reuse_deg),
            weights=weights_sha,
            filter=repr(replace(pf_config, trust_quality=0.0)),
            smoother=repr(sm_config),
            code=code,
        )
    )


def cached_run(path: Path, compute: Callable[[], Trace]) -> tuple[Trace, bool]:
    """A run's trace from ``path`` if present, else computed and written there."""
    if path.is_file():
        return Trace(**read_npz(path)), True
    trace = compute()
    write_npz(path, **trace.arrays())
    return trace, False


def _cell(v: float | None, fmt: str = "{:.1f}") -> str:
    if v is None:
        return "-"
    return "never" if v == math.inf else fmt.format(v)


def _errors(row: dict, method: dict) -> str:
    """ "during / after" e_xy, or the whole drive's for a run without a fault."""
    if row["frames_in_fault"] == 0:
        return f"{_cell(method['whole'])} (whole drive)"
    return f"{_cell(method['during'])} / {_cell(method['after'])}"


def table(rows: list[dict]) -> str:
    """The Markdown table of every run."""
    head = (
        "| fault | GNSS | PF e_xy during / after (m) | PF recovery (s) | smoother e_xy during / after (m) | "
        "smoother recovery (s) | quality in / out | PF lost in / out | PF map untrusted in / out | "
        "PF converged on the wrong map (of those > 5 m off) | PF confident on the wrong map |"
    )
    lines = [head, "|" + "---|" * 11]
    for r in rows:
        f, s = r["filter"], r["smoother"]
        wrong = confident = "-"
        if "claims_converged" in r:
            wrong = f"{r['claims_converged']:.0%} ({_cell(r['claims_converged_and_wrong'], '{:.0%}')})"
            confident = f"{r['claims_confident']:.0%}"
        lost = f"{_cell(r['lost_in'], '{:.0%}')} / {_cell(r['lost_out'], '{:.0%}')}"
        untrusted = f"{_cell(r['untrusted_in'], '{:.0%}')} / {_cell(r['untrusted_out'], '{:.0%}')}"
        lines.append(
            f"| {r['fault']} | {r['gnss']} | {_errors(r, f)} | {_cell(f['recovery_s'])} | "
            f"{_errors(r, s)} | {_cell(s['recovery_s'])} | "
            f"{_cell(r['quality_in'], '{:.2f}')} / {_cell(r['quality_out'], '{:.2f}')} | {lost} | {untrusted} | "
            f"{wrong} | {confident} |"
        )
    return "\n".join(lines)


def _parser() -> ArgumentParser:
    p = ArgumentParser(prog="python benchmarks/faults.py", description=__doc__.split("\n\n")[0])
    p.add_argument("--drive", default="urban:311:1200", help="a simulated test drive (seeds 0-999)")
    p.add_argument("--frames", type=int_at_least(160), default=360, help="its first N frames (4 Hz; >= 160)")
    p.add_argument("--wrong-map-from", default="urban:312:1200", help="the drive whose imagery is the wrong map")
    p.add_argument("--gnss", nargs="+", choices=["on", "off"], default=["on", "off"])
    p.add_argument("--faults", nargs="+", choices=sorted({f.kind for f in FAULTS}), default=None, help="a subset")
    p.add_argument("--particles", type=int_at_least(2), default=2000)
    p.add_argument("--seed", type=non_negative_int, default=0, help="the filter's and the dropped frames' seed")
    p.add_argument("--threads", type=non_negative_int, default=1, help="torch threads (0: torch's default)")
    p.add_argument(
        "--quality-threshold",
        type=float_in(0, 1),
        default=None,
        help="what if the filter skipped measurements of lower quality() (default: the preset's)",
    )
    p.add_argument("--reuse-m", type=non_negative_float, default=1.3, help="reuse a measurement this close (m)")
    p.add_argument("--reuse-deg", type=non_negative_float, default=1.0, help="... and this close in heading (deg)")
    p.add_argument("--json", type=output_file, default=RESULTS / "faults.json", help="write every figure here")
    p.add_argument("--no-progress", action="store_true")
    return p


def runs_of(args) -> list[tuple[Fault, bool]]:
    """(fault, GNSS on) of every run, fault-free first in each GNSS condition."""
    kinds = set(args.faults or [f.kind for f in FAULTS]) | {"none"}
    out = []
    for gnss in args.gnss:
        on = gnss == "on"
        out += [(f, on) for f in FAULTS if f.kind in kinds and (on or f.with_gnss_off)]
    return out


@cli_main
def main(argv: list[str] | None = None) -> int:
    import torch

    from rslpf.net.checkpoint import file_sha256
    from rslpf.run import RunConfig, estimator_configs
    from rslpf.sensor.model import DEFAULT_WEIGHTS, SensorModel

    args = _parser().parse_args(argv)
    t_start = time.perf_counter()
    if args.threads:
        torch.set_num_threads(args.threads)
    drive, wrong = load_inputs(args.drive, args.frames, args.wrong_map_from)
    sensor = SensorModel.pretrained()
    pf_config, sm_config = estimator_configs(RunConfig(args.drive, ""))
    pf_config = replace(pf_config, n_particles=args.particles)
    if args.quality_threshold is not None:
        pf_config = replace(pf_config, quality_threshold=args.quality_threshold)
    measurer = Measurer(
        sensor,
        radar_images(drive, sensor, not args.no_progress),
        {"right": drive.satellite, "wrong": wrong},
        args.reuse_m,
        math.radians(args.reuse_deg),
    )
    times, folder, sha = frame_times(drive), cache_root() / "faults", file_sha256(DEFAULT_WEIGHTS)
    rows, baselines, traces = [], {}, {}
    for fault, gnss_on in runs_of(args):
        inputs = inject(drive, fault, gnss_on, args.seed)
        path = folder / f"{run_key(args, fault, gnss_on, sha, (pf_config, sm_config))}.npz"
        trace, hit = cached_run(
            path, lambda i=inputs: run_once(i, drive.poses, measurer, (pf_config, sm_config), args.seed)
        )
        if fault.kind == "none":
            baselines[gnss_on] = trace
        traces[(fault.name, gnss_on)] = trace
        row = summarise(trace, fault, times, baselines.get(gnss_on), pf_config.trust_quality)
        row["gnss"] = "on" if gnss_on else "off"
        rows.append(row)
        print(f"{fault.name}, GNSS {row['gnss']}: {'cached' if hit else 'ran'}", file=sys.stderr)
    auc = {
        ("on" if on else "off"): roc_auc(
            traces[("fault-free", on)].quality, traces[("wrong map, whole drive", on)].quality
        )
        for on in (True, False)
        if ("fault-free", on) in traces and ("wrong map, whole drive", on) in traces
    }
    in_run = {r["gnss"]: r["quality_auc_in_run"] for r in rows if r["fault"] == "wrong map 60 s"}
    seconds = time.perf_counter() - t_start
    print(
        f"{args.drive}, first {args.frames} frames ({args.frames * FRAME_S:.0f} s); wrong map: imagery of "
        f"{args.wrong_map_from}; {args.particles} particles, seed {args.seed}; rslpf.run's filter and smoother"
    )
    print(table(rows))
    for gnss, value in auc.items():
        print(
            f"quality() ROC AUC, right-map frames (fault-free run) vs wrong-map frames (whole drive), "
            f"GNSS {gnss}: {value:.2f}"
        )
    for gnss, value in in_run.items():
        print(
            f"quality() ROC AUC in the 60 s wrong-map run, frames outside vs inside the fault, GNSS {gnss}: {value:.2f}"
        )
    print(
        f"{measurer.made} measurements made ({measurer.seconds:.0f} s of network), {measurer.reused} reused; "
        f"{seconds:.0f} s in all"
    )
    record = dict(
        drive=args.drive,
        frames=args.frames,
        wrong_map_from=args.wrong_map_from,
        seed=args.seed,
        particles=args.particles,
        quality_threshold=pf_config.quality_threshold,
        reuse_m=args.reuse_m,
        reuse_deg=args.reuse_deg,
        faults=[asdict(f) for f in FAULTS],
        rows=rows,
        quality_auc=auc,
        quality_auc_in_wrong_map_60s=in_run,
        measurements_made=measurer.made,
        measurements_reused=measurer.reused,
        seconds=seconds,
        command=command_line("python benchmarks/faults.py", argv),
    )
    write_report(args.json, record)
    return 0


if __name__ == "__main__":
    sys.exit(main())
