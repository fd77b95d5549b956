"""The whole pipeline on a drive: ``python -m rslpf.run --drive robotcar_01``.

Per frame, RSL-Net localises the radar in the satellite map; a particle filter fuses its
likelihood with odometry (and weak GNSS), measuring around its own prediction; a GTSAM
pose-graph smoother optimises the whole drive. Printed and written to ``--out``: errors
against ground truth for GNSS alone, odometry alone, per-frame RSL-Net (prior = GNSS fix and
course over ground, no fusion), the particle filter and the smoother.
"""

from __future__ import annotations

import argparse
import contextlib
import csv
import io
import logging
import sys
import time
from collections.abc import Callable, Iterator
from dataclasses import asdict, dataclass, replace
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from .cache import atomic_open, atomic_path, write_report
from .cli import (
    ArgumentParser,
    available_cores,
    cli_main,
    existing_file,
    existing_folder,
    float_in,
    int_at_least,
    non_negative_int,
    output_folder,
    positive_float,
    positive_int,
    torch_device,
)
from .data.arguments import (
    check_priors_on_map,
    heading_mode_argument,
    loader_kwargs,
    made_folder,
    map_argument,
    map_kind_of,
    with_cli_hint,
)
from .data.drive import Drive
from .errors import ConfigError, OutsideMapError
from .evaluation.metrics import pose_errors, summarise
from .geometry import compose
from .maps.alignment import MapAlignment, known_map_alignment
from .memory import HeapTrimmer, peak_resident_bytes
from .net.rescore import HEADING_MODE_HELP
from .radar.scan import RadarScan
from .sensor.measurement import Measurement, MeasurementSummary

if TYPE_CHECKING:
    from .estimators.filter import ParticleFilterConfig
    from .estimators.smoother import SmootherConfig

__all__ = [
    "RunConfig",
    "estimator_configs",
    "subsample_drive",
    "dead_reckoning",
    "run_warnings",
    "main",
]

log = logging.getLogger(__name__)
METHODS = ("gnss", "odometry", "per_frame", "particle_filter", "smoother")


@dataclass(frozen=True)
class RunConfig:
    """What a pipeline run used (written to ``config.json`` beside its outputs)."""

    drive: str
    out: str
    frames: int = 0
    every: int = 1
    particles: int = 2000
    device: str = "cpu"
    weights: str | None = None
    satellite: str | None = None  # the map (older name of ``map``)
    map: str | None = None  # a map file, or "imagery" / "osm" for a simulated drive
    extrinsics: str | None = None  # an Oxford drive's extrinsics folder (radar.txt, ins.txt)
    threads: int = 0  # torch intra-op threads (0: torch's default, one fewer than the cores when prefetching on CPU)
    prefetch: bool = True  # make the next frame's scan in a background thread while this one is measured
    seed: int = 0
    per_frame: bool = True
    skip_first: int = 20  # frames excluded from the "after convergence" maximum
    # Estimator settings: None takes the preset's (rslpf.estimators.presets; chosen on
    # validation worlds). The preset follows gnss_bias and map_alignment.
    gnss_exponent: float | None = None  # GNSS likelihood weight in the filter
    gnss_bias: bool = True  # the fixes' error as a Gauss-Markov bias plus white noise (rslpf.estimators.gnss_bias)
    smoother_gnss_sigma_scale: float | None = None  # the smoother's scale on the fixes' (white) sigma
    likelihood_exponent: float | None = None  # tempering of the RSL-Net likelihood in the filter
    gnss_outlier_weight: float | None = None  # share of GNSS fixes the filter takes for multipath outliers
    smoother_factor: str = "max_mixture"  # rslpf.estimators.smoother's measurement_factor: "gaussian" or "max_mixture"
    heading_mode: str | None = None  # RSL-Net HeadingMode key; None: the weights' default
    map_alignment: bool = True  # estimate the map's georeferencing error (rslpf.estimators.map_alignment)
    map_shift_sigma: float | None = None  # the map alignment's prior sigma on the map's shift (m)
    allow_partial: bool = False  # a drive folder's map may cover only part of it (frames off it are skipped)


def subsample_drive(drive: Drive, every: int = 1, frames: int = 0) -> tuple[Drive, np.ndarray]:
    """Every ``every``-th frame (at most ``frames`` of them, 0 = all); odometry is composed
    over the skipped frames. Returns the new drive and the original frame indices."""
    idx = np.arange(0, len(drive), max(1, every))
    if frames:
        idx = idx[:frames]
    if every <= 1:
        odo = drive.odometry[idx]
    else:
        odo = np.zeros((idx.size, 3))
        for k in range(1, idx.size):
            acc = np.zeros(3)
            for j in range(idx[k - 1] + 1, idx[k] + 1):
                acc = compose(acc, drive.odometry[j])
            odo[k] = acc
    src = drive.scan_source
    sub = Drive(
        name=drive.name,
        timestamps=drive.timestamps[idx],
        poses=drive.poses[idx],
        gnss=drive.gnss[idx],
        gnss_sigma=drive.gnss_sigma[idx],
        odometry=odo,
        satellite=drive.satellite,
        scan_source=None if src is None else (lambda i: src(int(idx[i]))),
        meta=dict(drive.meta, every=every),
    )
    return sub, idx


def dead_reckoning(drive: Drive) -> np.ndarray:
    """Odometry alone from the first GNSS fix and its course over ground (F, 3); NaN before it."""
    out = np.full((len(drive), 3), np.nan)
    course = drive.gnss_course()
    ok = np.flatnonzero(np.isfinite(drive.gnss).all(1) & np.isfinite(course))
    if ok.size == 0:
        return out
    i0 = int(ok[0])
    pose = np.array([*drive.gnss[i0], course[i0]])
    out[i0] = pose
    for i in range(i0 + 1, len(drive)):
        step = drive.odometry[i]
        pose = compose(pose, step if np.all(np.isfinite(step)) else np.zeros(3))
        out[i] = pose
    return out


def _velocity(drive: Drive, i: int) -> np.ndarray | None:
    from .data.drive import frame_velocity

    return frame_velocity(drive, i)


class FrameMeasurer:
    """Measures each frame once for all its priors: the scan is read (or simulated) once and the
    priors go through the sensor model in one batched call. Times the data (the wait for the scan,
    when ``scan_of`` is a prefetcher's) and the network."""

    def __init__(self, drive: Drive, sensor, scan_of: Callable[[int], RadarScan] | None = None) -> None:
        self.drive, self.sensor = drive, sensor
        self.scan_of = scan_of or drive.scan
        self.seconds_data = 0.0
        self.seconds_sensor = 0.0
        self.calls = 0
        self.skipped: list[tuple[int, str]] = []

    def __call__(self, i: int, priors: list[np.ndarray | None]) -> list[Measurement | None]:
        """One Measurement (or None: no finite prior, or the crop leaves the map) per prior."""
        out: list[Measurement | None] = [None] * len(priors)
        ok = [k for k, p in enumerate(priors) if p is not None and np.all(np.isfinite(p))]
        if len(ok) < len(priors):
            self.skipped.append((i, "no prior"))
        if not ok:
            return out
        t0 = time.perf_counter()
        scan = self.scan_of(i)
        t1 = time.perf_counter()
        velocity = _velocity(self.drive, i)
        chosen = np.stack([priors[k] for k in ok])
        try:
            measured = self.sensor.measure_batch([scan] * len(ok), self.drive.satellite, chosen, [velocity] * len(ok))
        except OutsideMapError:  # one by one, so that only the crops off the map are lost
            measured = []
            for p in chosen:
                try:
                    measured.append(self.sensor.measure(scan, self.drive.satellite, p, velocity))
                except OutsideMapError as exc:
                    self.skipped.append((i, f"crop off the map: {exc}"))
                    measured.append(None)
        for k, m in zip(ok, measured, strict=True):
            out[k] = m
        self.seconds_data += t1 - t0
        self.seconds_sensor += time.perf_counter() - t1
        self.calls += 1
        return out


def estimator_configs(cfg: RunConfig) -> tuple[ParticleFilterConfig, SmootherConfig]:
    """The filter's and the smoother's configs a run uses: the preset its ``gnss_bias`` and
    ``map_alignment`` name (``rslpf.estimators.presets``), with the run's explicit settings."""
    from .estimators.presets import filter_preset, preset_name, smoother_preset

    preset = preset_name(cfg.map_alignment, cfg.gnss_bias)
    pf = {
        "n_particles": cfg.particles,
        "gnss_exponent": cfg.gnss_exponent,
        "likelihood_exponent": cfg.likelihood_exponent,
        "gnss_outlier_weight": cfg.gnss_outlier_weight,
    }
    sm = {"measurement_factor": cfg.smoother_factor, "gnss_sigma_scale": cfg.smoother_gnss_sigma_scale}
    pf_config = filter_preset(preset, **{k: v for k, v in pf.items() if v is not None})
    smoother_config = smoother_preset(preset, **{k: v for k, v in sm.items() if v is not None})
    if cfg.map_shift_sigma is None or not cfg.map_alignment:
        return pf_config, smoother_config

    def shifted(config):
        return replace(config, map_alignment=replace(config.map_alignment, shift_sigma_m=cfg.map_shift_sigma))

    return shifted(pf_config), shifted(smoother_config)


def run_pipeline(drive: Drive, sensor, cfg: RunConfig) -> dict:
    """Run every method over ``drive`` in one pass per frame: each scan is read (or simulated)
    once and measured in one batched call at the per-frame baseline's prior (the GNSS fix and
    its course over ground) and at the particle filter's prediction; the smoother then uses the
    filter's measurements. With ``cfg.prefetch`` the next scan is made in a background thread
    meanwhile, and torch runs ``pipeline_threads(cfg)`` threads (restored after the loop).
    Returns trajectories, metrics and timings."""
    from tqdm import tqdm

    from .data.prefetch import ScanPrefetcher
    from .estimators.filter import run_filter
    from .estimators.smoother import smooth_drive

    n = len(drive)
    course = drive.gnss_course()
    tracks = {
        "gnss": np.column_stack([drive.gnss, course]),
        "odometry": dead_reckoning(drive),
    }
    timings: dict[str, Any] = {}
    per_frame = np.full((n, 3), np.nan)
    prefetcher = ScanPrefetcher(drive, range(n)) if cfg.prefetch else None
    measurer = FrameMeasurer(drive, sensor, prefetcher.scan if prefetcher else None)
    # The smoother keeps what it reads of each measurement, not its surface: memory stays that of
    # the drive's arrays however long the drive.
    measurements: list[MeasurementSummary | None] = [None] * n
    what = "per-frame RSL-Net and particle filter" if cfg.per_frame else "particle filter"
    bar = tqdm(total=n, desc=what, unit="frame")
    pf_config, smoother_config = estimator_configs(cfg)
    trim_heap = HeapTrimmer()

    def closed_loop(i: int, predicted: np.ndarray) -> Measurement | None:
        baseline, m = measurer(i, [tracks["gnss"][i] if cfg.per_frame else None, predicted])
        if baseline is not None:
            per_frame[i] = baseline.pose
        if m is not None:
            measurements[i] = m.summary(smoother_config.max_modes, smoother_config.mode_separation_m)
        trim_heap(at=i)
        bar.update(i + 1 - bar.n)
        return m

    t0 = time.perf_counter()
    with torch_threads(cfg) as threads, prefetcher or contextlib.nullcontext():
        run = run_filter(drive, closed_loop, pf_config, seed=cfg.seed)
    timings["torch_threads"] = threads
    bar.update(n - bar.n)
    bar.close()
    timings["filter_total_s"] = time.perf_counter() - t0
    timings["sensor_s"] = measurer.seconds_sensor
    timings["data_s"] = measurer.seconds_data
    # With a prefetcher, data_s is the loop's wait for scans; scan_s the time spent making them.
    timings["scan_s"] = prefetcher.seconds_making + prefetcher.seconds_direct if prefetcher else measurer.seconds_data
    timings["heap_trims"] = trim_heap.trims
    timings["heap_trim_history"] = [[c, round(b), round(a)] for c, b, a in trim_heap.history]
    tracks["per_frame"] = per_frame
    tracks["particle_filter"] = run.estimates

    t0 = time.perf_counter()
    print(f"smoothing {n} frames (GTSAM, Levenberg-Marquardt) ...", file=sys.stderr)
    smooth = smooth_drive(
        drive,
        measurements,
        smoother_config,
        initial_poses=np.where(np.isfinite(run.estimates), run.estimates, tracks["odometry"]),
        covariances=False,
        initial_alignment=run.map_alignment,
    )
    timings["smoother_s"] = time.perf_counter() - t0
    tracks["smoother"] = smooth.estimates
    return dict(tracks=tracks, timings=timings, filter=run, smoother=smooth, measurer=measurer)


def alignment_report(drive: Drive, filtered: MapAlignment | None, smoothed: MapAlignment | None) -> dict | None:
    """The estimated map alignments and, for a simulated map, the true one, all about the same
    pivot (the smoother's, else the filter's) so that they compare entry by entry."""
    if filtered is None and smoothed is None:
        return None
    pivot = (smoothed or filtered).pivot
    out = {
        name: a.at_pivot(pivot).as_dict()
        for name, a in (("particle_filter", filtered), ("smoother", smoothed))
        if a is not None
    }
    known = known_map_alignment(drive.satellite)
    if known is not None:
        out["simulated_map_error"] = known.at_pivot(pivot).as_dict()
    return out


def score_tracks(drive: Drive, tracks: dict[str, np.ndarray], skip_first: int) -> dict:
    metrics = {}
    for name in METHODS:
        t = tracks[name]
        m = summarise(t, drive.poses)
        after = np.arange(len(drive)) >= skip_first
        e = pose_errors(t, drive.poses)[:, 3]
        finite = after & np.isfinite(e)
        m[f"e_xy_max_after_{skip_first}"] = float(e[finite].max()) if finite.any() else None
        metrics[name] = m
    return metrics


def write_trajectory_csv(path: Path, drive: Drive, tracks: dict[str, np.ndarray]) -> None:
    """The ground truth and every method's track, one row per frame (written atomically)."""
    cols = ["time_s", "gt_x", "gt_y", "gt_theta"]
    for name in METHODS:
        cols += [f"{name}_x", f"{name}_y", f"{name}_theta"]
    t = (drive.timestamps - drive.timestamps[0]) * 1e-6
    buf = io.StringIO(newline="")
    w = csv.writer(buf)
    w.writerow(cols)
    for i in range(len(drive)):
        row = [f"{t[i]:.3f}", *(f"{v:.3f}" for v in drive.poses[i])]
        for name in METHODS:
            row += ["" if not np.isfinite(v) else f"{v:.3f}" for v in tracks[name][i]]
        w.writerow(row)
    with atomic_open(path, "w") as fh:
        fh.write(buf.getvalue())


def run_warnings(drive: Drive, run, measurer: FrameMeasurer, max_sigma_xy_m: float = 5.0,
                 max_sigma_theta_deg: float = 10.0) -> tuple[list[str], dict]:  # fmt: skip
    """What makes a run's figures unreliable, one sentence each: frames whose crop left the map,
    no GNSS course over ground before the last frame (no heading prior: the car has not moved
    far enough yet), a filter that never initialised or has not converged by the last frame
    (posterior xy sigma over ``max_sigma_xy_m``, heading sigma over ``max_sigma_theta_deg``, or
    lost: its Augmented-MCL ratio under the recovery threshold, or injecting), and a filter that
    does not trust its map at the last frame (its averaged measurement quality under
    ``trust_quality``: a map of the wrong place, or a radar the map does not explain). Also
    returns the filter's final state."""
    n = len(drive)
    out: list[str] = []
    off_map = sorted({i for i, why in measurer.skipped if why.startswith("crop off the map")})
    if off_map:
        out.append(f"{len(off_map)} of {n} frames lost a measurement: the crop left the map ({drive.satellite.source})")
    course = drive.gnss_course()
    if n < 2 or not np.isfinite(course[:-1]).any():
        out.append(
            f"no GNSS course over ground before the last frame ({drive.length_m:.0f} m driven): the filter "
            "started without a heading prior and the per-frame baseline had none; headings are unreliable"
        )
    done = np.flatnonzero(np.isfinite(run.estimates).all(1))
    final: dict = {"initialised": bool(done.size)}
    if not done.size:
        out.append("the particle filter never initialised (no valid GNSS fix): no fused estimate")
        return out, final
    cov = run.covariances[done[-1]]
    sigma_xy = float(np.sqrt(max(np.linalg.eigvalsh(cov[:2, :2]).max(), 0.0)))
    sigma_theta = float(np.degrees(np.sqrt(max(cov[2, 2], 0.0))))
    last = run.log[-1]
    lost = bool(last.recovery_ratio < run.config.recovery_ratio or last.injected > 0)
    final.update(sigma_xy_m=sigma_xy, sigma_theta_deg=sigma_theta, recovery_ratio=float(last.recovery_ratio),
                 lost=lost, converged=True)  # fmt: skip
    why = []
    if sigma_xy > max_sigma_xy_m:
        why.append(f"posterior xy sigma {sigma_xy:.1f} m > {max_sigma_xy_m:g} m")
    if sigma_theta > max_sigma_theta_deg:
        why.append(f"heading sigma {sigma_theta:.1f} deg > {max_sigma_theta_deg:g} deg")
    if lost:
        why.append(f"lost: recovery ratio {last.recovery_ratio:.2f} < {run.config.recovery_ratio:g}")
    if why:
        final["converged"] = False
        out.append(
            f"the particle filter has not converged by the last frame ({'; '.join(why)}): its estimates "
            "and the smoother's are unreliable"
        )
    trusted = np.array([r.map_trusted for r in run.log[done[0] :]])
    measured = bool(np.isfinite(last.map_quality))
    final.update(map_quality=float(last.map_quality) if measured else None, map_trusted=bool(last.map_trusted),
                 map_untrusted_share=float(1.0 - trusted.mean()))  # fmt: skip
    if not measured:
        out.append(
            "the particle filter has had no measurement since it initialised: its estimates are GNSS and "
            "odometry alone, and whether the map fits is unknown"
        )
    elif not last.map_trusted:
        out.append(
            f"the measurements disagree with the map at the last frame (averaged quality {last.map_quality:.2f} < "
            f"trust_quality {run.config.trust_quality:g}; untrusted on {1.0 - trusted.mean():.0%} of the frames): "
            "a map of the wrong place, or a radar the map does not explain; the fused estimates are unreliable"
        )
    return out, final


def parse_args(argv: list[str] | None) -> RunConfig:
    """The RunConfig of a command line; every option is checked while parsing (one
    ConfigError line for any bad one), then what depends on several of them."""
    from .estimators.smoother import MEASUREMENT_FACTORS  # gtsam loads with the estimators, not on import

    p = ArgumentParser(prog="python -m rslpf.run", description=__doc__.split("\n\n")[0])
    p.add_argument(
        "--drive", default="robotcar_01", help="robotcar_01, highway_01, urban:SEED, highway:SEED or a folder"
    )
    p.add_argument("--frames", type=non_negative_int, default=0, help="use at most N frames (0: all)")
    p.add_argument("--every", type=positive_int, default=1, help="use every K-th frame (>= 1)")
    p.add_argument("--particles", type=int_at_least(2), default=2000, help="particles of the filter (>= 2)")
    p.add_argument("--device", default="cpu", type=torch_device, help="cpu, cuda, cuda:N (where this torch has it)")
    p.add_argument(
        "--threads",
        type=non_negative_int,
        default=0,
        help="torch intra-op threads (0: torch's default, or one fewer than the cores when the scans are "
        "prefetched on CPU)",
    )
    p.add_argument(
        "--prefetch",
        action=argparse.BooleanOptionalAction,
        default=RunConfig.prefetch,
        help="make the next frame's scan in a background thread while this one is measured",
    )
    p.add_argument("--weights", type=existing_file, default=None, help="RSL-Net checkpoint (default: shipped)")
    p.add_argument(
        "--map",
        type=map_argument,
        default=None,
        help="the map: a file (overhead imagery, or OpenStreetMap .osm/.pbf) for a real drive; imagery or osm "
        "for a simulated one (default imagery)",
    )
    p.add_argument(
        "--satellite", type=existing_file, default=None, help="overhead imagery for a real drive folder (as --map FILE)"
    )
    p.add_argument(
        "--extrinsics",
        type=existing_folder,
        default=None,
        help="an Oxford drive's extrinsics folder (radar.txt, ins.txt)",
    )
    p.add_argument(
        "--allow-partial",
        action="store_true",
        help="a drive folder's map may cover only part of the drive: frames whose crop leaves it are skipped "
        "(and counted)",
    )
    p.add_argument(
        "--seed", type=non_negative_int, default=0, help="the particle filter's random seed (the drive is its name's)"
    )
    p.add_argument("--no-per-frame", action="store_true", help="skip the per-frame RSL-Net baseline")
    p.add_argument(
        "--gnss-exponent",
        type=float_in(0.0, 1.0),
        default=None,
        help="GNSS likelihood weight in the filter, in [0, 1] (default: the preset's, 1 with the GNSS bias "
        "model, else 0.5)",
    )
    p.add_argument(
        "--gnss-bias",
        action=argparse.BooleanOptionalAction,
        default=RunConfig.gnss_bias,
        help="model the GNSS error as a wandering (Gauss-Markov) bias plus white noise",
    )
    p.add_argument(
        "--likelihood-exponent",
        type=float_in(0.0, 1.0, low_closed=False),
        default=None,
        help="RSL-Net likelihood tempering, in (0, 1] (default: 0.5)",
    )
    p.add_argument(
        "--gnss-outlier-weight",
        type=float_in(0.0, 1.0, high_closed=False),
        default=None,
        help="weight of the filter's wide GNSS component, in [0, 1) (multipath outliers; default 0.05); "
        "0: a plain Gaussian",
    )
    p.add_argument(
        "--map-alignment",
        action=argparse.BooleanOptionalAction,
        default=RunConfig.map_alignment,
        help="estimate the satellite map's georeferencing error (an SE(2) transform) in the filter and the smoother",
    )
    p.add_argument(
        "--map-shift-sigma",
        type=positive_float,
        default=None,
        help="the map alignment's prior sigma on the map's shift, m, in the filter and the smoother "
        "(default: the preset's, 3 in the filter and 10 in the smoother)",
    )
    p.add_argument(
        "--smoother-factor",
        default=RunConfig.smoother_factor,
        choices=MEASUREMENT_FACTORS,
        help="the smoother's measurement factor: the mode as a Gaussian, or a max-mixture of the "
        "surface's peaks and its floor",
    )
    p.add_argument("--heading-mode", type=heading_mode_argument, default=None, help="RSL-Net's " + HEADING_MODE_HELP)
    p.add_argument("--out", type=output_folder, default=None, help="output folder (default runs/<drive>-<time>)")
    a = p.parse_args(argv)
    if a.map and a.satellite:
        raise ConfigError("--map and --satellite both name a map; give one")
    out = a.out or f"runs/{a.drive.replace(':', '_').replace('/', '_')}-{time.strftime('%Y%m%d-%H%M%S')}"
    if a.out is None:  # the default place must be writable too
        try:
            output_folder(out)
        except argparse.ArgumentTypeError as exc:
            raise ConfigError(f"--out (default): {exc}") from None
    cfg = RunConfig(
        drive=a.drive,
        out=str(out),
        frames=a.frames,
        every=a.every,
        particles=a.particles,
        device=a.device,
        weights=None if a.weights is None else str(a.weights),
        satellite=None if a.satellite is None else str(a.satellite),
        map=a.map,
        extrinsics=None if a.extrinsics is None else str(a.extrinsics),
        threads=a.threads,
        prefetch=a.prefetch,
        seed=a.seed,
        per_frame=not a.no_per_frame,
        gnss_exponent=a.gnss_exponent,
        likelihood_exponent=a.likelihood_exponent,
        smoother_factor=a.smoother_factor,
        heading_mode=a.heading_mode,
        map_alignment=a.map_alignment,
        map_shift_sigma=a.map_shift_sigma,
        gnss_outlier_weight=a.gnss_outlier_weight,
        gnss_bias=a.gnss_bias,
        allow_partial=a.allow_partial,
    )
    estimator_configs(cfg)  # what the estimators refuse, and what no drive loader takes, before any work
    loader_kwargs(cfg.drive, cfg.extrinsics, cfg.allow_partial, cfg.map or cfg.satellite)
    return cfg


def _load_drive(cfg: RunConfig) -> Drive:
    """The drive and its map (a partial map refused unless ``--allow-partial``), every
    ``every``-th frame, at most ``frames``."""
    from .data.drives import load_drive

    map_source = cfg.map or cfg.satellite
    kw = loader_kwargs(cfg.drive, cfg.extrinsics, cfg.allow_partial, map_source)
    try:
        full = load_drive(cfg.drive, map=map_source, **kw)
    except OutsideMapError as exc:
        raise with_cli_hint(exc) from None
    if full.satellite is None:
        raise ConfigError(f"{cfg.drive}: no map; pass --map (imagery or an OpenStreetMap file)")
    drive, _ = subsample_drive(full, cfg.every, cfg.frames)
    return drive


def timing_line(metrics: dict) -> str:
    """The run's time per frame and per stage, one line."""
    ms = {k: 1e3 * metrics[f"seconds_per_frame{k}"] for k in ("", "_data", "_scan", "_network", "_estimators")}
    if metrics["prefetch"]:
        data = f"scans made alongside in {ms['_scan']:.0f}, of which the loop waited {ms['_data']:.0f}; "
    else:
        data = f"{ms['_data']:.0f} to simulate or read the scan, "
    return (
        f"{metrics['frames']} frames in {metrics['seconds_total']:.0f} s: {ms['']:.0f} ms per frame ({data}"
        f"{ms['_network']:.0f} for the network at both priors, {ms['_estimators']:.0f} for the estimators); "
        f"peak memory {metrics['peak_rss_mb']:.0f} MB"
    )


def pipeline_threads(cfg: RunConfig) -> int:
    """torch's intra-op threads for ``run_pipeline`` (0: leave torch's setting): ``cfg.threads``;
    by default, when the scans are prefetched on CPU, one fewer than the cores this process may
    use: the prefetching thread keeps one busy (on two cores, with a scan simulated beside it, the
    network at two priors took 115 ms with one torch thread and 420 ms with two)."""
    import torch

    if cfg.threads:
        return cfg.threads
    if cfg.prefetch and torch.device(cfg.device).type == "cpu":
        return max(1, available_cores() - 1)
    return 0


@contextlib.contextmanager
def torch_threads(cfg: RunConfig) -> Iterator[int]:
    """``pipeline_threads(cfg)`` torch threads within the block, torch's own count restored
    after it. Yields the count in use."""
    import torch

    before = torch.get_num_threads()
    torch.set_num_threads(pipeline_threads(cfg) or before)
    try:
        yield torch.get_num_threads()
    finally:
        torch.set_num_threads(before)


@cli_main
def main(argv: list[str] | None = None) -> int:
    t_start = time.perf_counter()
    cfg = parse_args(argv)
    import torch

    from .evaluation.metrics import format_table
    from .evaluation.perframe import check_not_trained_on
    from .evaluation.plots import error_figure, trajectory_figure
    from .sensor.model import SensorModel

    pf_config, smoother_config = estimator_configs(cfg)
    # Everything that can refuse the run is checked before its folder is made: the weights
    # (read first: no drive is simulated for weights that cannot be read), the drive and its
    # map, the map against the weights, the weights against the drive, the GNSS priors' crops.
    kind = map_kind_of(cfg.map or cfg.satellite)
    sensor = SensorModel.pretrained(cfg.weights, device=cfg.device, heading_mode=cfg.heading_mode, map_kind=kind)
    t_load = time.perf_counter()
    drive = _load_drive(cfg)
    t_load = time.perf_counter() - t_load
    sensor.check_map_kind(drive.satellite)
    check_not_trained_on(sensor.meta, drive.name, cfg.weights or "the shipped weights")
    check_priors_on_map(drive, sensor, drive.gnss, f"{drive.name}'s GNSS track", cfg.allow_partial)
    if drive.meta.get("note"):
        print(f"note: {drive.name}: {drive.meta['note']}", file=sys.stderr)
    threads = pipeline_threads(cfg) or torch.get_num_threads()
    print(
        f"{drive.name}: {len(drive)} frames, {drive.length_m:.0f} m, {drive.duration_s:.0f} s; weights "
        f"{sensor.meta.get('name', cfg.weights or 'shipped')}, heading mode {sensor.heading_mode.key}; "
        f"{threads} torch thread{'s' if threads > 1 else ''}{', scans prefetched' if cfg.prefetch else ''}",
        file=sys.stderr,
    )
    out = Path(cfg.out)
    with made_folder(out):
        resolved = {
            **asdict(cfg),
            "particle_filter_config": asdict(pf_config),
            "smoother_config": asdict(smoother_config),
        }
        write_report(out / "config.json", resolved)
        res = run_pipeline(drive, sensor, cfg)
        tracks, tm = res["tracks"], res["timings"]
        warnings, final = run_warnings(drive, res["filter"], res["measurer"])
        for w in warnings:
            print(f"warning: {w}", file=sys.stderr)
        metrics = score_tracks(drive, tracks, cfg.skip_first)
        n = len(drive)
        metrics.update(
            drive=drive.name,
            frames=n,
            every=cfg.every,
            seed=cfg.seed,
            map={"kind": drive.satellite.kind, "source": drive.satellite.source},
            heading_mode=sensor.heading_mode.key,
            warnings=warnings,
            filter_final=final,
            seconds_per_frame=(tm["filter_total_s"] + tm["smoother_s"]) / n,
            seconds_per_frame_data=tm["data_s"] / n,
            seconds_per_frame_scan=tm["scan_s"] / n,
            prefetch=cfg.prefetch,
            torch_threads=tm["torch_threads"],
            seconds_per_frame_network=tm["sensor_s"] / n,
            seconds_per_frame_estimators=(tm["filter_total_s"] - tm["data_s"] - tm["sensor_s"] + tm["smoother_s"]) / n,
            seconds_per_frame_filter=(tm["filter_total_s"] - tm["data_s"] - tm["sensor_s"]) / n,
            seconds_per_frame_smoother=tm["smoother_s"] / n,
            seconds_load_drive=t_load,
            seconds_total=time.perf_counter() - t_start,
            peak_rss_mb=peak_resident_bytes() / 2**20,
            heap_trims=tm["heap_trims"],
            heap_trim_history_mb=tm["heap_trim_history"],  # [frame, resident MB before, after]
            filter_skipped=res["filter"].skipped(),
            measurement_skipped=len(res["measurer"].skipped),
            frames_off_map=len({i for i, why in res["measurer"].skipped if why.startswith("crop off the map")}),
            smoother_counts=res["smoother"].counts,
            smoother_outlier_frames=len(res["smoother"].outlier_frames),
            smoother_secondary_peak_frames=len(res["smoother"].secondary_peak_frames),
            map_alignment=alignment_report(drive, res["filter"].map_alignment, res["smoother"].map_alignment),
        )
        write_report(out / "metrics.json", metrics)
        write_trajectory_csv(out / "trajectory.csv", drive, tracks)
        with atomic_path(out / "trajectory.png") as tmp:
            trajectory_figure(
                drive.satellite, {"ground truth": drive.poses, **{k: tracks[k] for k in METHODS}}, tmp, drive.name
            )
        t = (drive.timestamps - drive.timestamps[0]) * 1e-6
        errors = {k: pose_errors(tracks[k], drive.poses)[:, 3] for k in METHODS}
        with atomic_path(out / "errors.png") as tmp:
            error_figure(t, errors, tmp, drive.name)
    print(format_table({k: metrics[k] for k in METHODS}))
    print(timing_line(metrics))
    print(f"wrote {out}: metrics.json, trajectory.csv, trajectory.png, errors.png, config.json")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
