"""Per-frame RSL-Net evaluation as in the paper: ``python -m rslpf.evaluate --drive robotcar_01``.

Every ``--every``-th frame (default 5), the prior is the truth plus a position offset uniform
in [-21.66, 21.66] m in x and y and a heading offset uniform in [-pi/8, pi/8] (seeded); with
``--priors-per-frame K`` every frame is tried from the same K offsets. Two passes: predictions
are exported to ``DIR/predictions.npz``, then scored into ``DIR/metrics.json`` (the paper's
Table I columns and the ratio under thresholds) beside, on the same trials, the prior alone,
the prior moved to the nearest mapped carriageway (OSM maps: where the map alone puts the
vehicle) and the classical Canny + cost-volume matcher. ``--map`` takes overhead imagery or
an OpenStreetMap file for a real drive (``imagery`` or ``osm`` for a simulated one), and the
weights that fit the map's kind. Figures like the paper's Figure 1 go to ``DIR/frame_*.png``,
the scan over the map at the truth and at the estimate to ``DIR/trial_*.png``. ``--map-check K``
tests the map against K decoys of itself (``rslpf.evaluation.map_check``): is it the map of
where the radar is?
"""

from __future__ import annotations

import argparse
import os
import sys
import tempfile
import time
from dataclasses import asdict, dataclass, replace
from pathlib import Path

import numpy as np

from .cache import atomic_path, write_report
from .cli import (
    ArgumentParser,
    cli_main,
    existing_file,
    existing_folder,
    finite_float,
    non_negative_float,
    non_negative_int,
    output_folder,
    positive_float,
    positive_int,
    torch_device,
)
from .data.arguments import (
    check_priors_on_map,
    heading_mode_argument,
    is_drive_folder,
    loader_kwargs,
    made_folder,
    map_argument,
    map_kind_of,
    with_cli_hint,
)
from .data.drive import frame_velocity
from .errors import ConfigError, OutsideMapError
from .evaluation.metrics import format_table
from .evaluation.perframe import (
    THRESHOLDS_M,
    block,
    check_not_trained_on,
    draw_priors,
    draw_trials,
    figures,
    per_scan,
    predict,
    score,
    trial_figures,
)
from .maps.alignment import known_map_alignment
from .net.rescore import HEADING_MODE_HELP
from .sensor.multicrop import RULES, crop_offsets
from .sim.radar import add_radar_option, radar_from_settings

__all__ = [
    "EvalConfig",
    "draw_priors",
    "predict",
    "score",
    "figures",
    "format_table",
    "frame_velocity",
    "main",
    "THRESHOLDS_M",
]


#: The blur (m) of the trials' prior box in the ``within_prior`` estimate (the map's registration
#: error can put the truth, seen in the map, just outside the box): the best of 0, 1, 2, 4 and 8 m
#: on simulated validation worlds, imagery and OSM pooled (``benchmarks/prior_box.py``).
PRIOR_SIGMA_M = 2.0
#: ``--crops K``'s layout: the other crops on a ring of this radius (m), their surfaces combined by
#: this rule; with 5 crops the best of 6.5, 13, 20 and 30 m and of the two rules on simulated
#: validation worlds (``benchmarks/prior_box.py --crop-spacings ...``, with the box prior).
CROP_SPACING_M = 20.0
CROP_RULE = "product"


@dataclass(frozen=True)
class EvalConfig:
    """What an evaluation ran with (written beside its outputs)."""

    drive: str
    out: str
    weights: str | None = None
    every: int = 5
    frames: int = 0  # 0: all frames (every ``every``-th)
    seed: int = 0
    max_offset_m: float = 21.66
    max_heading_offset_rad: float = float(np.pi / 8)
    figures: int = 4
    device: str = "cpu"
    satellite: str | None = None  # the map (older name of ``map``)
    batch_size: int = 4
    heading_mode: str | None = None  # HeadingMode key; None: the weights' default
    map: str | None = None  # a map file, or "imagery" / "osm" for a simulated drive
    priors_per_frame: int = 1
    map_shift_m: tuple[float, float] | None = None  # a wrong map: the map moved by (dx, dy) m
    classical: bool = True  # score the Canny + cost-volume matcher on the same trials
    extrinsics: str | None = None  # an Oxford drive's extrinsics folder (radar.txt, ins.txt)
    threads: int = 0  # torch intra-op threads (0: torch's default)
    allow_partial: bool = False  # a drive folder's map may cover only part of it (trials off it are skipped)
    min_range_m: float = 0.0  # RSL-Net's radar blanked nearer than this (m); 0: none
    radar: tuple[tuple[str, float], ...] = ()  # a simulated drive's radar settings other than the simulator's
    map_check: int = 0  # decoys of the map check (rslpf.evaluation.map_check); 0: no check
    map_check_radius_m: float = 250.0  # how far the decoys are shifted (m)
    prior_sigma_m: float = PRIOR_SIGMA_M  # the within_prior estimate's blur of the prior's box (m)
    crops: int = 1  # crops each trial is measured against (rslpf.sensor.multicrop); 1: the prior's only
    crop_spacing_m: float = CROP_SPACING_M  # the other crops' distance from the prior (m)
    crop_rule: str = CROP_RULE  # how the crops' surfaces combine (rslpf.sensor.multicrop.RULES)
    simulated_street: bool = False  # a real drive's scans replaced by the simulated street's at the same poses


def parse_args(argv: list[str] | None) -> EvalConfig:
    """The EvalConfig of a command line; every option is checked while parsing (one
    ConfigError line for any bad one), then what depends on several of them."""
    p = ArgumentParser(prog="python -m rslpf.evaluate", description=__doc__.split("\n\n")[0])
    p.add_argument("--drive", default="robotcar_01", help="built-in name, urban:SEED, highway:SEED, or a folder")
    p.add_argument("--out", type=output_folder, default=None, help="output folder (default runs/eval-<drive>-<time>)")
    p.add_argument(
        "--weights", type=existing_file, default=None, help="checkpoint (default: the shipped weights for the map)"
    )
    p.add_argument("--every", type=positive_int, default=5, help="evaluate every K-th frame (>= 1)")
    p.add_argument("--frames", type=non_negative_int, default=0, help="evaluate at most N frames (0: all)")
    p.add_argument("--seed", type=non_negative_int, default=0)
    p.add_argument("--max-offset", type=non_negative_float, default=21.66, help="prior position offset bound (m)")
    p.add_argument(
        "--priors-per-frame", type=positive_int, default=1, help="K trials per frame, the same K offsets for each"
    )
    p.add_argument("--figures", type=non_negative_int, default=4, help="example figures of each kind (0: none)")
    p.add_argument("--device", default="cpu", type=torch_device, help="cpu, cuda, cuda:N (where this torch has it)")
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
        "--map-shift",
        type=finite_float,
        nargs=2,
        metavar=("DX", "DY"),
        default=None,
        help="a control: the map moved DX, DY metres east/north (a map of the wrong place)",
    )
    p.add_argument(
        "--simulated-street",
        action="store_true",
        help="a real drive with an OpenStreetMap map: its scans replaced by the simulator's, rendered at the same "
        "poses in the street built from the map (rslpf.evaluation.real_street), the rest unchanged",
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
        help="a drive folder's map may cover only part of the drive: trials whose crop leaves it are skipped "
        "(and counted)",
    )
    p.add_argument(
        "--classical",
        action=argparse.BooleanOptionalAction,
        default=True,
        help="also score the Canny + cost-volume matcher on the same trials",
    )
    p.add_argument("--batch-size", type=positive_int, default=4, help="trials per network call (>= 1)")
    p.add_argument("--threads", type=non_negative_int, default=0, help="torch intra-op threads (0: torch's default)")
    p.add_argument("--heading-mode", type=heading_mode_argument, default=None, help=HEADING_MODE_HELP)
    p.add_argument(
        "--min-range",
        type=non_negative_float,
        default=0.0,
        help="blank RSL-Net's radar returns nearer than this (m; 0: none): a probe of what the near field does",
    )
    p.add_argument(
        "--map-check",
        type=non_negative_int,
        default=0,
        metavar="K",
        help="test the map against K decoys of itself (the map shifted on a ring; K more localisations per "
        "trial): is it the map of where the radar is? (0: no check)",
    )
    p.add_argument(
        "--map-check-radius", type=positive_float, default=250.0, help="how far the map check's decoys lie (m)"
    )
    p.add_argument(
        "--prior-sigma",
        type=non_negative_float,
        default=PRIOR_SIGMA_M,
        help="the within-prior estimate: the surface's mode under the trials' prior, their offset box blurred by "
        "a Gaussian of this sigma (m; 0: the hard box)",
    )
    p.add_argument(
        "--crops",
        type=positive_int,
        default=1,
        help="measure each trial against K map crops, the prior's and K - 1 on a ring around it, and combine "
        "their surfaces (K network passes; 1: the prior's crop only)",
    )
    p.add_argument("--crop-spacing", type=positive_float, default=CROP_SPACING_M, help="the ring's radius (m)")
    p.add_argument("--crop-rule", choices=RULES, default=CROP_RULE, help="how the crops' surfaces combine")
    add_radar_option(p, "for a simulated drive (e.g. a candidate simulator; the shipped weights saw none)")
    a = p.parse_args(argv)
    if a.map and a.satellite:
        raise ConfigError("--map and --satellite both name a map; give one")
    out = a.out or f"runs/eval-{a.drive.replace(':', '_').replace('/', '_')}-{time.strftime('%Y%m%d-%H%M%S')}"
    if a.out is None:  # the default place must be writable too
        try:
            output_folder(out)
        except argparse.ArgumentTypeError as exc:
            raise ConfigError(f"--out (default): {exc}") from None
    cfg = EvalConfig(
        drive=a.drive,
        out=str(out),
        weights=None if a.weights is None else str(a.weights),
        every=a.every,
        frames=a.frames,
        seed=a.seed,
        max_offset_m=a.max_offset,
        prior_sigma_m=a.prior_sigma,
        crops=a.crops,
        crop_spacing_m=a.crop_spacing,
        crop_rule=a.crop_rule,
        figures=a.figures,
        device=a.device,
        satellite=None if a.satellite is None else str(a.satellite),
        batch_size=a.batch_size,
        heading_mode=a.heading_mode,
        map=a.map,
        priors_per_frame=a.priors_per_frame,
        map_shift_m=tuple(a.map_shift) if a.map_shift else None,
        classical=a.classical,
        extrinsics=None if a.extrinsics is None else str(a.extrinsics),
        threads=a.threads,
        allow_partial=a.allow_partial,
        min_range_m=a.min_range,
        radar=tuple(a.radar),
        map_check=a.map_check,
        map_check_radius_m=a.map_check_radius,
        simulated_street=a.simulated_street,
    )
    if cfg.simulated_street and not (is_drive_folder(cfg.drive) and map_kind_of(cfg.map or cfg.satellite) == "osm"):
        raise ConfigError("--simulated-street: only for a real drive folder with an OpenStreetMap map (--map FILE.osm)")
    loader_kwargs(cfg.drive, cfg.extrinsics, cfg.allow_partial, cfg.map or cfg.satellite)
    if cfg.radar:
        if is_drive_folder(cfg.drive):
            raise ConfigError("--radar: only for simulated drives, not a drive folder")
        radar_from_settings(list(cfg.radar))  # a name given twice, or a value out of range
    return cfg


def _load(cfg: EvalConfig):
    from .data.drives import load_drive

    map_source = cfg.map or cfg.satellite
    kw = loader_kwargs(cfg.drive, cfg.extrinsics, cfg.allow_partial, map_source)
    if cfg.radar:
        kw["radar"] = radar_from_settings(list(cfg.radar))
    try:
        drive = load_drive(cfg.drive, map=map_source, **kw)
    except OutsideMapError as exc:
        raise with_cli_hint(exc) from None
    if drive.satellite is None:
        raise ConfigError(f"{cfg.drive}: no map; pass --map (imagery or an OpenStreetMap file)")
    if cfg.simulated_street:  # the street built from the map where it is, before any shift of it
        from .evaluation.real_street import simulated_street

        drive = simulated_street(drive)
    if cfg.map_shift_m is not None:
        drive = replace(drive, satellite=drive.satellite.shifted(*cfg.map_shift_m))
    return drive


def _print_report(cfg: EvalConfig, drive, sensor, metrics: dict, scans: list[dict] | None) -> None:
    trials = f", {cfg.priors_per_frame} priors per frame" if cfg.priors_per_frame > 1 else ""
    print(
        f"{drive.name}: every {cfg.every}th frame, {metrics['frames']} trials{trials}, prior seed {cfg.seed}; "
        f"{drive.satellite.kind} map {drive.satellite.source}; {sensor.heading_mode.describe()}"
        + (f"; {cfg.crops} crops ({cfg.crop_spacing_m:g} m apart, {cfg.crop_rule})" if cfg.crops > 1 else "")
    )
    rows = {"prior (no localisation)": metrics["prior"]}
    if "prior_on_road" in metrics:
        rows["prior on the mapped road"] = metrics["prior_on_road"]
    if "canny_cv" in metrics:
        rows["Canny edges + CV"] = metrics["canny_cv"]
    rows["RSL-Net"] = metrics
    if "within_prior" in metrics:
        rows["RSL-Net, in prior box"] = metrics["within_prior"]
    if "map_frame" in metrics:
        rows["RSL-Net, map's frame"] = {**metrics["map_frame"], "e_xy_max": None}
    print(format_table(rows))
    if "within_prior" in metrics:
        print(
            f"in prior box: the surface's mode under the trials' prior (offsets uniform within {cfg.max_offset_m:g} m "
            f"in x and y, blurred by {cfg.prior_sigma_m:g} m)"
        )
    if "map_frame" in metrics:
        print("map's frame: against the truth as the simulated map shows it (its georeferencing error taken out)")
    if scans:
        print(f"\n{'scan':>6}{'trials':>7}{'consist.':>9}{'e_along':>9}{'e_across':>9}{'e_med':>7}{'step':>7}"
              f"{'odo step':>9}{'step err':>9}")  # fmt: skip
        for r in scans:
            vals = [r.get(k) for k in ("consistency", "e_along_mean", "e_across_mean", "e_xy_median_estimate",
                                       "step_m", "odometry_step_m", "step_error_m")]  # fmt: skip
            cells = "".join(f"{v:>9.2f}" if v is not None else f"{'-':>9}" for v in vals)
            print(f"{r['frame']:>6}{r['trials']:>7}{cells}")
    ms, quality = metrics.get("ms_per_localisation"), metrics.get("quality_mean")
    print(
        f"ms per localisation: {'-' if ms is None else f'{ms:.1f}'}"
        + (f"; mean quality {quality:.3f}" if quality is not None else "")
    )
    check = metrics.get("map_check")
    if check:
        verdict = "confirmed" if check["confirmed"] else "NOT confirmed"
        print(
            f"map check: {verdict} (the scans beat {check['decoys']} decoys {check['radius_m']:g} m away with mean "
            f"rank {check['rank_mean']:.2f}, 0.5 by chance, at least {check['min_rank']:g} asked; Wilcoxon p = "
            f"{check['p_value']:.2g} over {check['scans']} scans, alpha {check['alpha']:g}); mean quality "
            f"{check['quality_map']:.3f} on the map, {check['quality_decoys']:.3f} on its decoys"
        )


def check_map(drive, sensor, pred: dict, cfg: EvalConfig) -> dict:
    """The map check's figures (``rslpf.evaluation.map_check``) for the trials of ``pred``."""
    from .evaluation.map_check import decoy_offsets, decoy_qualities, rank_test

    offsets = decoy_offsets(cfg.map_check, cfg.map_check_radius_m)
    decoys, ms = decoy_qualities(drive, sensor, pred["frames"], pred["priors"], offsets, cfg.batch_size)
    result = rank_test(pred["quality"], decoys, pred["frames"])
    return dict(result, radius_m=cfg.map_check_radius_m, offsets_m=offsets.round(3).tolist(), ms_per_localisation=ms)


def _write_figures(out: Path, draw) -> list[Path]:
    """Figures drawn by ``draw(folder)`` into a temporary folder inside ``out``, then each moved
    into ``out`` whole (no half-written PNG under its final name)."""
    with tempfile.TemporaryDirectory(prefix=".figures.", dir=out) as tmp:
        paths = []
        for path in draw(Path(tmp)):
            os.replace(path, out / path.name)
            paths.append(out / path.name)
    return paths


@cli_main
def main(argv: list[str] | None = None) -> int:
    cfg = parse_args(argv)
    from .baselines.canny_cv import predict_canny, tuned_settings
    from .maps.osm import road_direction, snap_to_roads
    from .sensor.model import SensorModel

    if cfg.threads:
        import torch

        torch.set_num_threads(cfg.threads)
    # Everything that can refuse the evaluation is checked before its folder is made: the
    # weights (read before any drive is simulated), the drive and its map, the map against the
    # weights, the weights against the drive, the crops at the priors.
    kind = map_kind_of(cfg.map or cfg.satellite)
    sensor = SensorModel.pretrained(
        cfg.weights, device=cfg.device, heading_mode=cfg.heading_mode, map_kind=kind, min_range_m=cfg.min_range_m
    )
    drive = _load(cfg)
    sensor.check_map_kind(drive.satellite)
    check_not_trained_on(sensor.meta, drive.name, cfg.weights or "the shipped weights")
    frames = np.arange(0, len(drive), cfg.every)
    if cfg.frames:
        frames = frames[: cfg.frames]
    rng = np.random.default_rng(cfg.seed)
    trial_frames, priors = draw_trials(
        frames, drive.poses[frames], rng, cfg.max_offset_m, cfg.max_heading_offset_rad, cfg.priors_per_frame
    )
    what = f"the spread of {drive.name}'s priors"
    off_map = check_priors_on_map(drive, sensor, priors[:, :2], what, cfg.allow_partial)
    warnings = []
    if off_map:
        warnings.append(
            f"{off_map} of {len(priors)} trials skipped: their crop left the map ({drive.satellite.source})"
        )
    out = Path(cfg.out)
    with made_folder(out):
        write_report(out / "config.json", asdict(cfg))
        pred_path = out / "predictions.npz"
        box = (cfg.max_offset_m, cfg.prior_sigma_m)
        crops = None if cfg.crops == 1 else (crop_offsets(cfg.crops, cfg.crop_spacing_m), cfg.crop_rule)
        pred = predict(drive, sensor, trial_frames, priors, cfg.batch_size, prior_box=box, crops=crops)
        with atomic_path(pred_path) as tmp:
            np.savez(tmp, **pred)
        pred = dict(np.load(pred_path))
        gt = drive.poses[pred["frames"]]
        metrics = score(pred, drive.poses, known_map_alignment(drive.satellite))
        features = getattr(drive.satellite, "features", None)
        if features is not None:
            metrics["prior_on_road"] = block(snap_to_roads(pred["priors"], features), gt)
        if cfg.classical:
            tuned = tuned_settings()
            setting = tuned.get(drive.satellite.kind, tuned["imagery"])
            canny_cfg = replace(setting.config, search_radius_m=sensor.config.correlation.search_radius_m)
            canny = predict_canny(drive, pred["frames"], pred["priors"], setting.size, setting.resolution, canny_cfg)
            with atomic_path(out / "predictions_canny_cv.npz") as tmp:
                np.savez(tmp, **canny)
            metrics["canny_cv"] = block(canny["estimate"], gt, canny["ms"])
            metrics["canny_cv"]["tuned_on"] = list(setting.tuned_on)
        if cfg.map_check:
            metrics["map_check"] = check_map(drive, sensor, pred, cfg)
        scans = None
        if cfg.priors_per_frame > 1:
            dirs = road_direction(drive.poses[:, :2], features) if features is not None else None
            scans = per_scan(pred, drive.poses, drive.odometry, dirs)
            metrics["per_scan"] = scans
        metrics.update(
            drive=drive.name,
            seed=cfg.seed,
            priors_per_frame=cfg.priors_per_frame,
            map={"kind": drive.satellite.kind, "source": drive.satellite.source, "shift_m": cfg.map_shift_m},
            weights=str(cfg.weights or "shipped"),
            heading_mode=sensor.heading_mode.key,
            crops=dict(count=cfg.crops, spacing_m=cfg.crop_spacing_m, rule=cfg.crop_rule) if cfg.crops > 1 else None,
            min_range_m=cfg.min_range_m,
            radar_settings=drive.meta.get("radar_settings"),  # None: the simulator's own radar
            sensor_meta={k: v for k, v in sensor.meta.items() if k != "history"},
            truth=drive.meta.get("note") or drive.meta.get("pose_source"),
            trials_off_map=off_map,
            warnings=warnings,
        )
        write_report(out / "metrics.json", metrics)
        _write_figures(out, lambda folder: figures(drive, sensor, pred, folder, cfg.figures))
        _write_figures(out, lambda folder: trial_figures(drive, pred, folder, cfg.figures))
    for w in warnings:
        print(f"warning: {w}", file=sys.stderr)
    _print_report(cfg, drive, sensor, metrics, scans)
    print(f"wrote {out}/metrics.json")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
