"""Table I of the paper on rslpf's drives: ``python benchmarks/compare.py --help``.

    python benchmarks/compare.py [--drives robotcar_01 highway_01] [--every 5] [--quick]
        [--overwrite] [--train-missing --train-bank B.npz --val-bank V.npz] [--out DIR]

Methods: RSL-Net (the shipped weights or --weights); Canny edges + cost volume (the package's
tuned setting for imagery, installed by ``benchmarks/canny_cv_check.py --install``, or
--canny-config RECORD);
each learned comparison method of rslpf.baselines.registry whose weights exist
(--baseline-dir/<method>.pt, or OUT/train/<method>/weights.pt from --train-missing), listed
as "not trained" otherwise; and, from rslpf.run.run_pipeline on the same drive, GNSS alone,
odometry alone, the particle filter and the smoother.

Pass 1 exports each method's predictions once per drive to OUT/predictions/<drive>/<method>.npz,
reused while their key (drive, frames, priors, weights file, settings) is unchanged
(--overwrite redoes them). Pass 2 scores the files against ground truth at every --every-th
frame, where every per-frame method got the same seeded prior (truth + U(+-21.66 m) in x and
y, U(+-pi/8) in heading: rslpf.evaluate.draw_priors); the fused tracks are scored at the same
frames. Written to OUT: results.md (Table I: mean e_theta, e_x, e_y per method and drive, then
medians, e_xy and ms per frame), results.json, config.json and figures (ratio under threshold,
RSL-Net error histograms, trajectories over the map, example frames like the paper's Fig. 7).
"""

from __future__ import annotations

import argparse
import json
import logging
import math
import sys
from collections.abc import Callable
from dataclasses import asdict, dataclass, replace
from functools import partial
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))

from common import (  # noqa: E402
    LABELS,
    array_digest,
    cached,
    code_digest,
    drive_table,
    file_identity,
    json_ready,
    nth,
    predict_canny,
    predict_learned,
    results_markdown,
    table_one,
)

from rslpf.baselines.canny_cv import (  # noqa: E402
    TUNED_FILE,
    CannyCVConfig,
    setting_from_dict,
    tuned_settings,
)
from rslpf.cache import portable_path, write_report  # noqa: E402
from rslpf.cli import (  # noqa: E402
    ArgumentParser,
    cli_main,
    existing_file,
    existing_folder,
    int_at_least,
    non_negative_float,
    non_negative_int,
    output_folder,
    positive_int,
    torch_device,
)
from rslpf.data.drive import Drive  # noqa: E402
from rslpf.errors import ConfigError, RslpfError  # noqa: E402
from rslpf.evaluation.metrics import pose_errors, ratio_under_threshold, summarise  # noqa: E402
from rslpf.evaluation.perframe import THRESHOLDS_M, draw_priors, score  # noqa: E402
from rslpf.evaluation.perframe import figures as example_frames  # noqa: E402
from rslpf.maps.alignment import known_map_alignment  # noqa: E402

log = logging.getLogger("compare")

RESULTS = Path(__file__).resolve().parent / "results"
BASELINE_DIR = Path(__file__).resolve().parents[1] / "rslpf" / "weights" / "baselines"
PIPELINE_TRACKS = ("gnss", "odometry", "particle_filter", "smoother")


@dataclass(frozen=True)
class CompareConfig:
    """What a comparison ran with (written to OUT/config.json). Metres, radians."""

    drives: tuple[str, ...] = ("robotcar_01", "highway_01")
    out: str = str(RESULTS)
    every: int = 5
    frames: int = 0  # at most this many evaluated frames per drive (0: all)
    quick: bool = False
    quick_frames: int = 20
    seed: int = 0
    max_offset_m: float = 21.66
    max_heading_offset_rad: float = float(np.pi / 8)
    weights: str | None = None
    baseline_dir: str = str(BASELINE_DIR)
    methods: tuple[str, ...] = ()  # subset of per-frame methods (empty: all)
    overwrite: bool = False
    train_missing: bool = False
    train_bank: str | None = None
    val_bank: str | None = None
    train_steps: int = 3000
    train_minutes: float = 30.0
    canny_config: str | None = None  # a canny_cv_check record; None: the package's tuned setting
    canny_size: int = 256  # the geometry without a setting (the paper's)
    canny_resolution: float = 0.8665
    pipeline: bool = True
    pipeline_every: int = 1
    particles: int = 2000
    figures: int = 4
    batch_size: int = 4
    device: str = "cpu"
    threads: int = 0
    scan_cache_mb: float = 300.0
    satellites: tuple[tuple[str, str], ...] = ()  # (drive, imagery path) for real drive folders


@dataclass(frozen=True)
class Method:
    """One per-frame row: ``kind`` "rslnet" | "canny_cv" | "learned"; ``weights`` None when
    a learned method has no weights (its row reads "not trained"). The two RSL-Net rows:
    ``rslnet`` in the weights' heading mode, ``rslnet_argmax`` with the paper's argmax of alpha."""

    name: str
    kind: str
    weights: str | None = None

    @property
    def label(self) -> str:
        return LABELS.get(self.name, self.name)

    @property
    def trained(self) -> bool:
        return self.kind != "learned" or self.weights is not None


def slug(name: str) -> str:
    """A drive name as a file name (``urban:5:300`` -> ``urban_5_300``)."""
    return "".join(c if c.isalnum() or c in "-_." else "_" for c in name).strip("_") or "drive"


# -- methods ----------------------------------------------------------------------------------
@dataclass(frozen=True)
class CannySettings:
    """Canny + CV's tuning, the crop it works on (px, m/px) and where they came from."""

    config: CannyCVConfig
    size: int
    resolution: float
    source: str


def canny_settings(cfg: CompareConfig, search_radius_m: float) -> CannySettings:
    """The tuned config and geometry: the package's for imagery maps
    (``rslpf.baselines.canny_cv.tuned_settings``), or those of the canny_cv_check record
    ``cfg.canny_config``, or without that file the defaults (and the paper's geometry,
    ``cfg.canny_size`` at ``cfg.canny_resolution``). The matcher searches ``search_radius_m``
    (m), RSL-Net's search space, whatever the setting says: every method is compared over the
    same offsets."""
    if cfg.canny_config is not None and not Path(cfg.canny_config).is_file():
        log.warning("%s absent: Canny + CV uses its defaults", cfg.canny_config)
        config, size, resolution, source = CannyCVConfig(), cfg.canny_size, cfg.canny_resolution, "defaults"
    else:
        path = TUNED_FILE if cfg.canny_config is None else Path(cfg.canny_config)
        if cfg.canny_config is None:
            setting = tuned_settings()["imagery"]
        else:
            try:
                setting = setting_from_dict(json.loads(path.read_text()))
            except (json.JSONDecodeError, KeyError, TypeError, ValueError) as exc:
                raise ConfigError(f"{path}: not a canny_cv_check result ({exc})") from exc
        config, size, resolution = setting.config, setting.size, setting.resolution
        source = f"{portable_path(path)} (tuned on {list(setting.tuned_on)})"
    if not math.isclose(config.search_radius_m, search_radius_m):
        log.warning(
            "Canny + CV: searching RSL-Net's +-%.1f m (its settings say +-%.1f m)",
            search_radius_m,
            config.search_radius_m,
        )
    return CannySettings(replace(config, search_radius_m=search_radius_m), size, resolution, source)


def train_baseline(method: str, cfg: CompareConfig, rslnet_weights: str, net_config: dict) -> str:
    """Train ``method`` with rslpf.baselines.train into OUT/train/<method>; its weights path.
    Methods built on RSL-Net's modules start from (and freeze) the given RSL-Net's."""
    from rslpf.baselines.registry import METHODS
    from rslpf.baselines.train import BaselineTrainConfig, BaselineTrainer

    if not (cfg.train_bank and cfg.val_bank):
        raise ConfigError("--train-missing needs --train-bank and --val-bank (python -m rslpf.data.bank)")
    folder = Path(cfg.out) / "train"
    folder.mkdir(parents=True, exist_ok=True)
    net_json = folder / "net_config.json"
    write_report(net_json, net_config)
    uses_rslnet = bool(METHODS[method].rslnet_modules)
    tcfg = BaselineTrainConfig(
        method=method,
        train_bank=cfg.train_bank,
        val_bank=cfg.val_bank,
        out=str(folder / method),
        net=None if uses_rslnet else str(net_json),
        init_from=rslnet_weights if uses_rslnet else None,
        device=cfg.device,
        seed=cfg.seed,
        steps=(cfg.train_steps,),
        minutes=(cfg.train_minutes,),
        threads=cfg.threads,
    )
    print(f"training {method} into {tcfg.out} ({cfg.train_steps} steps, {cfg.train_minutes:g} min)", file=sys.stderr)
    return str(BaselineTrainer(tcfg).run()["weights"])


def resolve_methods(cfg: CompareConfig, rslnet_weights: str, net_config: dict) -> list[Method]:
    """RSL-Net, Canny + CV and every learned method (with its weights, trained if asked)."""
    from rslpf.baselines.registry import METHODS

    known = ("rslnet", "rslnet_argmax", *METHODS, "canny_cv")  # the paper's row order
    bad = sorted(set(cfg.methods) - set(known))
    if bad:
        raise ConfigError(f"--methods: unknown {bad}; known: {list(known)}")
    wanted = [m for m in known if not cfg.methods or m in cfg.methods]
    out = []
    for name in wanted:
        if name in ("rslnet", "rslnet_argmax"):
            out.append(Method(name, "rslnet", rslnet_weights))
            continue
        if name == "canny_cv":
            out.append(Method(name, name))
            continue
        candidates = [Path(cfg.baseline_dir) / f"{name}.pt", Path(cfg.out) / "train" / name / "weights.pt"]
        weights = next((str(p) for p in candidates if p.is_file()), None)
        if weights is None and cfg.train_missing:
            weights = train_baseline(name, cfg, rslnet_weights, net_config)
        if weights is None:
            log.warning("%s: no weights at %s; listed as not trained", name, candidates[0])
        out.append(Method(name, "learned", weights))
    return out


# -- pass 1: predictions ----------------------------------------------------------------------
def method_key(method: Method, drive: Drive, frames: np.ndarray, priors: np.ndarray, extra: dict) -> dict:
    """Everything a method's predictions on a drive depend on."""
    return dict(
        method=method.name,
        drive=drive.name,
        frames=len(drive),
        sim_version=drive.meta.get("sim_version"),
        truth=array_digest(drive.poses),
        eval_frames=array_digest(frames),
        priors=array_digest(priors),
        weights=file_identity(method.weights),
        code=code_digest(),
        **extra,
    )


def pipeline_config(drive: Drive | None, cfg: CompareConfig):
    """The rslpf.run.RunConfig of the fused rows (it and the estimator configs it resolves to,
    every default included, are part of the pipeline's cache key)."""
    from rslpf.run import RunConfig

    return RunConfig(
        drive="" if drive is None else drive.name,
        out=cfg.out,
        every=cfg.pipeline_every,
        particles=cfg.particles,
        device=cfg.device,
        weights=cfg.weights,
        seed=cfg.seed,
        per_frame=False,
        threads=cfg.threads,  # 0: rslpf.run's default beside the scan prefetcher
    )


def pipeline_predictions(drive: Drive, sensor, cfg: CompareConfig) -> dict[str, np.ndarray]:
    """GNSS, odometry, particle filter and smoother tracks (F, 3) from rslpf.run.run_pipeline
    (on every ``pipeline_every``-th frame; NaN on the others) and their ms per frame."""
    from rslpf.run import run_pipeline, subsample_drive

    sub, idx = subsample_drive(drive, cfg.pipeline_every)
    res = run_pipeline(sub, sensor, pipeline_config(drive, cfg))
    out: dict[str, np.ndarray] = {}
    for name in PIPELINE_TRACKS:
        full = np.full((len(drive), 3), np.nan)
        full[idx] = res["tracks"][name]
        out[name] = full
    tm, n = res["timings"], len(sub)
    out["ms_particle_filter"] = np.array(1e3 * (tm["filter_total_s"] - tm["data_s"]) / n)
    out["ms_smoother"] = np.array(1e3 * tm["smoother_s"] / n)
    return out


def argmax_sensor(sensor):
    """The same network and weights with the paper's heading estimate (argmax of alpha)."""
    from rslpf.sensor.calibration import stored_calibration
    from rslpf.sensor.model import SensorModel

    if sensor.heading_mode.key == "argmax":
        return sensor
    return SensorModel(
        sensor.model, stored_calibration(sensor.meta, "argmax"), sensor.meta, sensor.channels_last, "argmax"
    )


# -- pass 2: scores ---------------------------------------------------------------------------
def score_track(estimate: np.ndarray, truth: np.ndarray, ms: float | None) -> dict:
    """The per-frame scores (as rslpf.evaluate.score) of a track sampled at the eval frames."""
    out = summarise(estimate, truth)
    out["ratio_thresholds_m"] = THRESHOLDS_M.tolist()
    out["ratio_under_threshold"] = ratio_under_threshold(estimate, truth, THRESHOLDS_M).tolist()
    out["ms_per_localisation"] = ms
    return out


def drive_figures(drive: Drive, frames: np.ndarray, rows: dict, preds: dict, out: Path) -> list[Path]:
    from rslpf.evaluation.plots import histogram_figure, ratio_figure, trajectory_figure

    s, paths = slug(drive.name), []
    ratios = {r["label"]: np.array(r["ratio_under_threshold"]) for r in rows.values() if r.get("ratio_under_threshold")}
    paths.append(
        ratio_figure(
            THRESHOLDS_M, ratios, out / f"ratio_{s}.png", f"{drive.name}: |e_x|, |e_y| < t and |e_theta| < 5 deg"
        )
    )
    if "rslnet" in preds:
        e = pose_errors(preds["rslnet"]["estimate"], drive.poses[frames])[:, :3].copy()
        e[:, 2] = np.degrees(e[:, 2])
        paths.append(histogram_figure(e, out / f"histogram_rslnet_{s}.png", f"RSL-Net on {drive.name}"))
    tracks = {"ground truth": drive.poses}
    if "pipeline" in preds:
        tracks.update({LABELS[t]: preds["pipeline"][t] for t in PIPELINE_TRACKS})
    points = {"RSL-Net per frame": preds["rslnet"]["estimate"]} if "rslnet" in preds else None
    paths.append(trajectory_figure(drive.satellite, tracks, out / f"trajectory_{s}.png", drive.name, points=points))
    return paths


# -- the two passes over one drive --------------------------------------------------------------
def evaluate_drive(
    drive: Drive,
    frames: np.ndarray,
    priors: np.ndarray,
    methods: list[Method],
    sensor,
    canny: CannySettings,
    cfg: CompareConfig,
    out: Path,
) -> dict:
    """Pass 1 (predictions, cached) and pass 2 (scores, figures) for one drive."""
    from rslpf.evaluation.perframe import predict

    pred_dir = out / "predictions" / slug(drive.name)
    print(
        f"{drive.name}: {frames.size} of {len(drive)} frames (every {nth(cfg.every)}), prior seed {cfg.seed}",
        file=sys.stderr,
    )
    preds: dict[str, dict] = {}
    reused: dict[str, bool] = {}
    for m in methods:
        if not m.trained:
            continue
        if m.kind == "rslnet":
            mode = argmax_sensor(sensor) if m.name == "rslnet_argmax" else sensor
            extra = dict(calibration=asdict(mode.calibration), heading_mode=mode.heading_mode.key)
            compute = partial(predict, drive, mode, frames, priors, cfg.batch_size)
        elif m.kind == "canny_cv":
            extra = dict(canny=asdict(canny.config), size=canny.size, resolution=canny.resolution)
            compute = partial(predict_canny, drive, frames, priors, canny.size, canny.resolution, canny.config)
        else:
            extra = {}
            compute = partial(predict_learned, drive, frames, priors, m.weights, cfg.batch_size, cfg.device)
        key = method_key(m, drive, frames, priors, extra)
        preds[m.name], reused[m.name] = cached(pred_dir / f"{m.name}.npz", key, cfg.overwrite, compute)
    if cfg.pipeline:
        from rslpf.run import estimator_configs

        key = dict(
            method="pipeline",
            drive=drive.name,
            frames=len(drive),
            truth=array_digest(drive.poses),
            sim_version=drive.meta.get("sim_version"),
            weights=file_identity(rslnet_weights(cfg)),
            code=code_digest(),
            calibration=asdict(sensor.calibration),
            heading_mode=sensor.heading_mode.key,
            run={k: v for k, v in asdict(pipeline_config(drive, cfg)).items() if k != "out"},
            estimators=[asdict(c) for c in estimator_configs(pipeline_config(drive, cfg))],
        )
        preds["pipeline"], reused["pipeline"] = cached(
            pred_dir / "pipeline.npz", key, cfg.overwrite, partial(pipeline_predictions, drive, sensor, cfg)
        )

    rows: dict[str, dict] = {}
    alignment = known_map_alignment(drive.satellite)  # simulated maps: per-frame errors in the map's frame too
    for m in methods:
        if not m.trained:
            rows[m.name] = dict(label=m.label, status="not trained", kind=m.kind, weights=None)
            continue
        s = score(preds[m.name], drive.poses, alignment)
        rows[m.name] = dict(label=m.label, status="ok", kind=m.kind, weights=m.weights, cached=reused[m.name], **s)
    gt = drive.poses[frames]
    rows["prior"] = dict(label=LABELS["prior"], status="ok", kind="prior", **score_track(priors, gt, None))
    if cfg.pipeline:
        p = preds["pipeline"]
        ms = {"particle_filter": float(p["ms_particle_filter"]), "smoother": float(p["ms_smoother"])}
        for t in PIPELINE_TRACKS:
            s = score_track(p[t][frames], gt, ms.get(t))
            rows[t] = dict(label=LABELS[t], status="ok", kind="pipeline", cached=reused["pipeline"], **s)
    figures = drive_figures(drive, frames, rows, preds, out)
    if "rslnet" in preds:
        figures += example_frames(drive, sensor, preds["rslnet"], out, cfg.figures, prefix=f"frame_{slug(drive.name)}")
    return dict(
        frames=int(frames.size),
        every=cfg.every,
        drive_frames=len(drive),
        length_m=drive.length_m,
        prior_seed=cfg.seed,
        rows=rows,
        figures=[p.name for p in figures],
    )


# -- the whole run ----------------------------------------------------------------------------
def rslnet_weights(cfg: CompareConfig) -> str:
    from rslpf.sensor.model import DEFAULT_WEIGHTS

    return str(cfg.weights or DEFAULT_WEIGHTS)


def load_named_drive(name: str, cfg: CompareConfig) -> Drive:
    """``load_drive``; simulated drives keep their scans as PNGs so that methods share them."""
    from rslpf.data.drives import BUILTIN_DRIVES, load_drive

    simulated = name in BUILTIN_DRIVES or name.split(":")[0] in ("urban", "highway")
    kw: dict = dict(cache_scans=True, scan_cache_mb=cfg.scan_cache_mb) if simulated else {}
    satellite = dict(cfg.satellites).get(name)
    return load_drive(name, satellite=satellite, **kw)


def run_compare(cfg: CompareConfig, loader: Callable[[str], Drive] | None = None) -> dict:
    """Both passes over ``cfg.drives`` (loaded by ``loader``, default load_drive); writes every
    output into ``cfg.out`` and returns what results.json holds."""
    import torch

    if cfg.every < 1 or cfg.pipeline_every < 1 or cfg.every % cfg.pipeline_every:
        raise ConfigError(f"--every {cfg.every} must be a multiple of --pipeline-every {cfg.pipeline_every}")
    threads = torch.get_num_threads()
    if cfg.threads:
        torch.set_num_threads(cfg.threads)
    try:
        return _run_compare(cfg, loader)
    finally:
        torch.set_num_threads(threads)


def _run_compare(cfg: CompareConfig, loader: Callable[[str], Drive] | None) -> dict:
    import torch

    from rslpf.run import pipeline_threads, subsample_drive
    from rslpf.sensor.model import SensorModel

    out = Path(cfg.out)
    out.mkdir(parents=True, exist_ok=True)
    weights = rslnet_weights(cfg)
    sensor = SensorModel.pretrained(weights, device=cfg.device)
    methods = resolve_methods(cfg, weights, sensor.config.to_dict())
    canny = canny_settings(cfg, sensor.config.correlation.search_radius_m)
    resolved = dict(
        config=asdict(cfg),
        rslnet_weights=file_identity(weights),
        rslnet_net=sensor.config.name,
        rslnet_meta={k: v for k, v in sensor.meta.items() if k != "history"},
        canny_cv=asdict(canny.config),
        canny_cv_size=canny.size,
        canny_cv_resolution=canny.resolution,
        canny_cv_source=canny.source,
        methods={m.name: m.weights for m in methods if m.kind == "learned"},
        torch_threads=torch.get_num_threads(),
        pipeline_torch_threads=pipeline_threads(pipeline_config(None, cfg)) or torch.get_num_threads(),
        prior_seed=cfg.seed,
        code_digest=code_digest(),
    )
    write_report(out / "config.json", json_ready(resolved))
    results: dict = {"config": resolved, "drives": {}}
    for name in cfg.drives:
        drive = loader(name) if loader is not None else load_named_drive(name, cfg)
        if drive.satellite is None:
            raise RslpfError(f"{name}: no overhead imagery to localise in")
        limit = cfg.quick_frames if cfg.quick else cfg.frames
        if limit:  # the stretch of the drive the evaluated frames span (the pipeline runs on it too)
            drive, _ = subsample_drive(drive, 1, limit * cfg.every)
        frames = np.arange(0, len(drive), cfg.every)
        priors = draw_priors(
            drive.poses[frames], np.random.default_rng(cfg.seed), cfg.max_offset_m, cfg.max_heading_offset_rad
        )
        results["drives"][drive.name] = evaluate_drive(drive, frames, priors, methods, sensor, canny, cfg, out)
    write_report(out / "results.json", json_ready(results))
    (out / "results.md").write_text(results_markdown(results))
    return results


def satellite_argument(text: str) -> tuple[str, str]:
    """``--satellite DRIVE=IMAGERY``: a drive and its overhead imagery file (which must exist)."""
    name, sep, path = text.partition("=")
    if not sep or not name or not path:
        raise argparse.ArgumentTypeError(f"{text!r}: expected DRIVE=IMAGERY")
    return name, str(existing_file(path))


def not_a_folder(text: str) -> str:
    """A file that may be absent (then defaults are used) but is not a folder."""
    if Path(text).expanduser().is_dir():
        raise argparse.ArgumentTypeError(f"{text!r} is a folder, expected a file")
    return text


def parse_args(argv: list[str] | None = None) -> CompareConfig:
    """The CompareConfig of a command line; every option is checked while parsing (one
    ConfigError line for any bad one)."""
    p = ArgumentParser(
        prog="python benchmarks/compare.py",
        description=__doc__.split("\n\n")[0],
        epilog="Outputs and caching: see the module docstring.",
    )
    p.add_argument(
        "--drives",
        nargs="+",
        default=["robotcar_01", "highway_01"],
        help="built-in names, urban:SEED[:LENGTH_M], highway:SEED[:LENGTH_M] or folders",
    )
    p.add_argument("--every", type=positive_int, default=5, help="evaluate every K-th frame (the paper: 5)")
    p.add_argument("--frames", type=non_negative_int, default=0, help="at most N evaluated frames per drive (0: all)")
    p.add_argument(
        "--quick",
        action="store_true",
        help="first look / CI: the first --quick-frames evaluated frames of each drive (and the "
        "pipeline on that stretch only); output into benchmarks/results/quick by default",
    )
    p.add_argument("--quick-frames", type=positive_int, default=20)
    p.add_argument("--seed", type=non_negative_int, default=0, help="seed of the priors (the same for every method)")
    p.add_argument("--max-offset", type=non_negative_float, default=21.66, help="prior position offset bound (m)")
    p.add_argument(
        "--weights", type=existing_file, default=None, help="RSL-Net checkpoint (default: the shipped weights)"
    )
    p.add_argument(
        "--baseline-dir", type=existing_folder, default=str(BASELINE_DIR), help="folder of <method>.pt baseline weights"
    )
    p.add_argument("--methods", nargs="+", default=[], help="only these per-frame methods (default: all)")
    p.add_argument("--overwrite", action="store_true", help="recompute predictions even when cached")
    p.add_argument("--train-missing", action="store_true", help="train learned methods without weights")
    p.add_argument("--train-bank", type=existing_file, default=None, help="training pair bank for --train-missing")
    p.add_argument("--val-bank", type=existing_file, default=None, help="validation pair bank for --train-missing")
    p.add_argument("--train-steps", type=non_negative_int, default=3000)
    p.add_argument("--train-minutes", type=non_negative_float, default=30.0)
    p.add_argument(
        "--canny-config",
        type=not_a_folder,
        default=None,
        help="a canny_cv_check.py record whose setting to use (default: the package's tuned setting)",
    )
    p.add_argument("--no-pipeline", action="store_true", help="skip GNSS/odometry/filter/smoother rows")
    p.add_argument("--pipeline-every", type=positive_int, default=1, help="run the filter on every K-th frame")
    p.add_argument("--particles", type=int_at_least(2), default=2000)
    p.add_argument("--figures", type=non_negative_int, default=4, help="example frames per drive")
    p.add_argument("--batch-size", type=positive_int, default=4)
    p.add_argument("--device", default="cpu", type=torch_device)
    p.add_argument("--threads", type=non_negative_int, default=0, help="torch threads (0: torch's default)")
    p.add_argument("--scan-cache-mb", type=non_negative_float, default=300.0, help="PNG scan cache per simulated drive")
    p.add_argument(
        "--satellite",
        type=satellite_argument,
        action="append",
        default=[],
        metavar="DRIVE=IMAGERY",
        help="overhead imagery of a real drive folder (repeatable)",
    )
    p.add_argument("--out", type=output_folder, default=None, help="output folder (default benchmarks/results[/quick])")
    a = p.parse_args(argv)
    if a.every % a.pipeline_every:
        raise ConfigError(f"--every {a.every} must be a multiple of --pipeline-every {a.pipeline_every}")
    if a.train_missing and not (a.train_bank and a.val_bank):
        raise ConfigError("--train-missing needs --train-bank and --val-bank (python -m rslpf.data.bank)")
    satellites = list(a.satellite)
    out = str(a.out) if a.out else str(RESULTS / "quick" if a.quick else RESULTS)
    return CompareConfig(
        drives=tuple(a.drives),
        out=out,
        every=a.every,
        frames=a.frames,
        quick=a.quick,
        quick_frames=a.quick_frames,
        seed=a.seed,
        max_offset_m=a.max_offset,
        weights=None if a.weights is None else str(a.weights),
        baseline_dir=str(a.baseline_dir),
        methods=tuple(a.methods),
        overwrite=a.overwrite,
        train_missing=a.train_missing,
        train_bank=None if a.train_bank is None else str(a.train_bank),
        val_bank=None if a.val_bank is None else str(a.val_bank),
        train_steps=a.train_steps,
        train_minutes=a.train_minutes,
        canny_config=a.canny_config,
        pipeline=not a.no_pipeline,
        pipeline_every=a.pipeline_every,
        particles=a.particles,
        figures=a.figures,
        batch_size=a.batch_size,
        device=a.device,
        threads=a.threads,
        scan_cache_mb=a.scan_cache_mb,
        satellites=tuple(satellites),
    )


@cli_main
def main(argv: list[str] | None = None, loader: Callable[[str], Drive] | None = None) -> int:
    cfg = parse_args(argv)
    results = run_compare(cfg, loader)
    print(table_one(results))
    for name, d in results["drives"].items():
        print(f"\n{name}: {d['frames']} frames, every {nth(d['every'])}, prior seed {d['prior_seed']}")
        print(drive_table(d))
    n_fig = sum(len(d["figures"]) for d in results["drives"].values())
    print(f"\nwrote {cfg.out}/results.md, results.json, config.json and {n_fig} figures")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
