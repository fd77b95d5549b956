"""Per-frame RSL-Net evaluation as in the paper: ``python -m rslpf.evaluate --drive robotcar_01``.

Every ``--every``-th frame (default 5), the prior is the truth plus a position offset uniform
in [-21.66, 21.66] m in x and y and a heading offset uniform in [-pi/8, pi/8] (seeded). Two
passes: predictions are exported to ``DIR/predictions.npz``, then scored into
``DIR/metrics.json`` (the paper's Table I columns and the ratio under thresholds). Figures
like the paper's Figure 1 go to ``DIR/frame_*.png``.
"""

from __future__ import annotations

import argparse
import json
import logging
import time
from dataclasses import asdict, dataclass
from pathlib import Path

import numpy as np

from .cli import cli_main
from .errors import RslpfError
from .map_alignment import MapAlignment, known_map_alignment
from .metrics import pose_errors, ratio_under_threshold, summarise
from .net.rescore import HEADING_MODE_HELP

__all__ = ["EvalConfig", "draw_priors", "predict", "score", "main", "THRESHOLDS_M"]

log = logging.getLogger(__name__)
THRESHOLDS_M = np.arange(0.5, 20.01, 0.5)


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
    satellite: str | None = None
    batch_size: int = 4
    heading_mode: str | None = None  # HeadingMode key; None: the weights' default


def draw_priors(truth: np.ndarray, rng: np.random.Generator, max_offset_m: float, max_heading: float) -> np.ndarray:
    """Perturbed priors (F, 3): truth + U(-max, max) in world x and y, and in heading."""
    off = rng.uniform(-max_offset_m, max_offset_m, size=(truth.shape[0], 2))
    dth = rng.uniform(-max_heading, max_heading, size=truth.shape[0])
    return np.column_stack([truth[:, :2] + off, truth[:, 2] + dth])


def frame_velocity(drive, i: int) -> np.ndarray | None:
    """Body velocity (vx, vy, omega) at frame i from the drive's odometry, for de-skewing."""
    if len(drive) < 2:
        return None
    j = max(i, 1)
    dt = (drive.timestamps[j] - drive.timestamps[j - 1]) * 1e-6
    from .motion import velocity_from_odometry

    return velocity_from_odometry(drive.odometry[j], dt)


def predict(drive, sensor, frames: np.ndarray, priors: np.ndarray, batch_size: int = 4, progress: bool = True) -> dict:
    """Pass 1: run the sensor model on each frame; returns arrays keyed like predictions.npz."""
    from tqdm import tqdm

    from .errors import OutsideMapError

    est = np.full((frames.size, 3), np.nan)
    soft = np.full((frames.size, 3), np.nan)
    quality = np.full(frames.size, np.nan)
    ms = np.full(frames.size, np.nan)
    ms_data = np.full(frames.size, np.nan)
    for start in tqdm(range(0, frames.size, batch_size), desc=f"evaluate {drive.name}", disable=not progress):
        idx = np.arange(start, min(start + batch_size, frames.size))
        t0 = time.perf_counter()
        scans = [drive.scan(int(frames[k])) for k in idx]
        t1 = time.perf_counter()
        vels = [frame_velocity(drive, int(frames[k])) for k in idx]
        try:
            meas = sensor.measure_batch(scans, drive.satellite, priors[idx], vels)
        except OutsideMapError:  # measure frame by frame so that only the off-map ones are lost
            meas = []
            for k, scan, v in zip(idx, scans, vels, strict=True):
                try:
                    meas.append(sensor.measure(scan, drive.satellite, priors[k], v))
                except OutsideMapError as exc:
                    log.warning("skipping frame %d: %s", frames[k], exc)
                    meas.append(None)
        t2 = time.perf_counter()
        for k, m in zip(idx, meas, strict=True):
            if m is None:
                continue
            est[k] = m.pose
            d = m.offset_expectation
            soft[k] = [m.prior_pose[0] + d[0], m.prior_pose[1] + d[1], m.heading]
            quality[k] = m.quality()
            ms[k] = 1e3 * (t2 - t1) / idx.size
            ms_data[k] = 1e3 * (t1 - t0) / idx.size
    return dict(frames=frames, priors=priors, estimate=est, soft=soft, quality=quality, ms=ms, ms_data=ms_data)


def score(pred: dict, truth: np.ndarray, map_alignment: MapAlignment | None = None) -> dict:
    """Pass 2: the paper's Table I columns, medians, e_xy figures and the ratio curve. With the
    map's known georeferencing error (``map_alignment``: simulated maps) also the errors
    against the truth seen in the map's frame (``map_frame``): what the network could reach
    on that map, the map's own error taken out."""
    gt = truth[pred["frames"]]
    out = summarise(pred["estimate"], gt)
    if map_alignment is not None:
        out["map_frame"] = {
            k: v
            for k, v in summarise(pred["estimate"], map_alignment.to_map(gt)).items()
            if k.startswith("e_") or k.startswith("within")
        }
    out["soft_argmax"] = {k: v for k, v in summarise(pred["soft"], gt).items() if k.startswith("e_")}
    out["prior"] = {k: v for k, v in summarise(pred["priors"], gt).items() if k.startswith("e_")}
    ratios = ratio_under_threshold(pred["estimate"], gt, THRESHOLDS_M)
    out["ratio_thresholds_m"] = THRESHOLDS_M.tolist()
    out["ratio_under_threshold"] = ratios.tolist()
    err = pose_errors(pred["estimate"], gt)
    for t in (1.0, 2.0, 5.0, 10.0):
        out[f"ratio_xy_under_{t:g}m_theta_under_5deg"] = float(
            ratio_under_threshold(pred["estimate"], gt, np.array([t]))[0]
        )
    out["ratio_theta_under_5deg"] = float(np.mean(np.degrees(np.abs(np.nan_to_num(err[:, 2], nan=np.inf))) < 5.0))
    out["ms_per_localisation"] = float(np.nanmean(pred["ms"])) if np.isfinite(pred["ms"]).any() else None
    out["ms_per_frame_data"] = float(np.nanmean(pred["ms_data"])) if np.isfinite(pred["ms_data"]).any() else None
    return out


def figures(drive, sensor, pred: dict, out: Path, count: int, prefix: str = "frame") -> list[Path]:
    """Figure-1/7-like rows for ``count`` evaluated frames spread over the drive, written to
    ``out/<prefix>_<frame>.png``: satellite crop, radar, rotated radar, the true radar (north-up
    at the true heading, shifted into the crop's pose), synthetic radar and both embeddings.
    Frames whose crop falls off the map are left out."""
    import torch

    from .data.pairs import shift_image
    from .errors import OutsideMapError
    from .plots import stage_figure
    from .radar import rotate_north_up

    paths = []
    picks = np.unique(np.linspace(0, pred["frames"].size - 1, count).round().astype(int)) if count else []
    for k in picks:
        f, prior, truth = int(pred["frames"][k]), pred["priors"][k], drive.poses[int(pred["frames"][k])]
        try:
            radar = sensor.radar_image(drive.scan(f), frame_velocity(drive, f))
            crop = sensor.satellite_crop(drive.satellite, prior[:2])
        except OutsideMapError:
            continue
        res = sensor.forward(radar[None], crop[None], prior[2:3])
        res_m = sensor.config.resolution
        truth_img = shift_image(rotate_north_up(radar, float(truth[2])), truth[:2] - prior[:2], res_m)
        with torch.no_grad():
            panels = {
                "satellite I_S": crop,
                "radar I_R": radar,
                "rotated radar": res.rotated[0, 0].cpu().numpy(),
                "true radar, crop pose": truth_img,
                "synthetic radar": res.synthetic[0, 0].cpu().numpy(),
                "e_A(synthetic)": res.emb_a[0].cpu().numpy(),
                "e_B(rotated)": res.emb_b[0].cpu().numpy(),
            }
        e = pose_errors(pred["estimate"][k : k + 1], truth[None])[0]
        title = f"{drive.name} frame {f}: e_x {e[0]:.1f} m, e_y {e[1]:.1f} m, e_theta {np.degrees(e[2]):.1f} deg"
        paths.append(stage_figure(panels, out / f"{prefix}_{f:05d}.png", title))
    return paths


def parse_args(argv: list[str] | None) -> EvalConfig:
    p = argparse.ArgumentParser(prog="python -m rslpf.evaluate", description=__doc__.split("\n\n")[0])
    p.add_argument("--drive", default="robotcar_01", help="built-in name, urban:SEED, highway:SEED, or a folder")
    p.add_argument("--out", default=None, help="output folder (default runs/eval-<drive>-<time>)")
    p.add_argument("--weights", default=None, help="checkpoint (default: the shipped weights)")
    p.add_argument("--every", type=int, default=5)
    p.add_argument("--frames", type=int, default=0, help="evaluate at most N frames (0: all)")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--max-offset", type=float, default=21.66, help="prior position offset bound (m)")
    p.add_argument("--figures", type=int, default=4)
    p.add_argument("--device", default="cpu")
    p.add_argument("--satellite", default=None, help="overhead imagery for a real drive folder")
    p.add_argument("--batch-size", type=int, default=4)
    p.add_argument("--heading-mode", default=None, help=HEADING_MODE_HELP)
    a = p.parse_args(argv)
    out = a.out or f"runs/eval-{a.drive.replace(':', '_').replace('/', '_')}-{time.strftime('%Y%m%d-%H%M%S')}"
    return EvalConfig(
        drive=a.drive,
        out=out,
        weights=a.weights,
        every=a.every,
        frames=a.frames,
        seed=a.seed,
        max_offset_m=a.max_offset,
        figures=a.figures,
        device=a.device,
        satellite=a.satellite,
        batch_size=a.batch_size,
        heading_mode=a.heading_mode,
    )


def format_table(rows: dict[str, dict]) -> str:
    """A text table of mean and median errors per method (the product, not debug output)."""

    def f(v, w=7):
        return f"{'-':>{w}}" if v is None else f"{v:{w}.2f}"

    head = f"{'method':<22}{'e_th mean':>10}{'e_x mean':>9}{'e_y mean':>9}{'e_th med':>9}{'e_x med':>8}"
    head += f"{'e_y med':>8}{'e_xy mean':>10}{'e_xy med':>9}{'e_xy max':>9}{'<2m':>6}{'<5m':>6}"
    lines = [head, "-" * len(head)]
    for name, m in rows.items():
        line = f"{name:<22}{f(m['e_theta_mean_deg'], 10)}{f(m['e_x_mean'], 9)}{f(m['e_y_mean'], 9)}"
        line += f"{f(m['e_theta_median_deg'], 9)}{f(m['e_x_median'], 8)}{f(m['e_y_median'], 8)}"
        line += f"{f(m['e_xy_mean'], 10)}{f(m['e_xy_median'], 9)}{f(m['e_xy_max'], 9)}"
        line += f"{f(m['within_2m'], 6)}{f(m['within_5m'], 6)}"
        lines.append(line)
    return "\n".join(lines)


@cli_main
def main(argv: list[str] | None = None) -> int:
    logging.basicConfig(level=logging.WARNING, format="%(levelname)s %(name)s: %(message)s")
    cfg = parse_args(argv)
    from .data.drives import load_drive
    from .sensor import SensorModel

    out = Path(cfg.out)
    out.mkdir(parents=True, exist_ok=True)
    (out / "config.json").write_text(json.dumps(asdict(cfg), indent=2))
    drive = load_drive(cfg.drive, satellite=cfg.satellite)
    if drive.satellite is None:
        raise RslpfError(f"{cfg.drive}: no overhead imagery; pass --satellite")
    sensor = SensorModel.pretrained(cfg.weights, device=cfg.device, heading_mode=cfg.heading_mode)
    frames = np.arange(0, len(drive), cfg.every)
    if cfg.frames:
        frames = frames[: cfg.frames]
    rng = np.random.default_rng(cfg.seed)
    priors = draw_priors(drive.poses[frames], rng, cfg.max_offset_m, cfg.max_heading_offset_rad)
    pred_path = out / "predictions.npz"
    pred = predict(drive, sensor, frames, priors, cfg.batch_size)
    np.savez(pred_path, **pred)
    metrics = score(dict(np.load(pred_path)), drive.poses, known_map_alignment(drive.satellite))
    metrics.update(
        drive=drive.name,
        seed=cfg.seed,
        weights=str(cfg.weights or "shipped"),
        heading_mode=sensor.heading_mode.key,
        sensor_meta={k: v for k, v in sensor.meta.items() if k != "history"},
    )
    (out / "metrics.json").write_text(json.dumps(metrics, indent=2, default=float))
    figures(drive, sensor, pred, out, cfg.figures)
    print(
        f"{drive.name}: every {cfg.every}th frame, {metrics['frames']} frames, prior seed {cfg.seed}, "
        f"{sensor.heading_mode.describe()}"
    )
    prior = {**metrics["prior"], "within_2m": None, "within_5m": None}
    rows = {"prior (no localisation)": prior, "RSL-Net": metrics}
    if "map_frame" in metrics:
        rows["RSL-Net, map's frame"] = metrics["map_frame"]
    print(format_table(rows))
    if "map_frame" in metrics:
        print("map's frame: against the truth as the simulated map shows it (its georeferencing error taken out)")
    print(f"ms per localisation: {metrics['ms_per_localisation']:.1f}")
    print(f"wrote {out}/metrics.json")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
