"""Per-frame localisation as in the paper, in two passes: ``predict`` runs the sensor model at
seeded priors and returns arrays (exported as ``predictions.npz``), ``score`` turns them into
the paper's Table I columns and the ratio under thresholds. ``figures`` draws the network's
stages for a few frames. ``python -m rslpf.evaluate`` is the command line."""

from __future__ import annotations

import logging
import time
from pathlib import Path

import numpy as np

from ..data.drive import frame_velocity
from ..errors import OutsideMapError
from ..maps.alignment import MapAlignment
from ..radar.scan import rotate_north_up
from .metrics import pose_errors, ratio_under_threshold, summarise

__all__ = ["THRESHOLDS_M", "draw_priors", "predict", "score", "figures"]

log = logging.getLogger(__name__)
THRESHOLDS_M = np.arange(0.5, 20.01, 0.5)


def draw_priors(truth: np.ndarray, rng: np.random.Generator, max_offset_m: float, max_heading: float) -> np.ndarray:
    """Perturbed priors (F, 3): truth + U(-max, max) in world x and y, and in heading."""
    off = rng.uniform(-max_offset_m, max_offset_m, size=(truth.shape[0], 2))
    dth = rng.uniform(-max_heading, max_heading, size=truth.shape[0])
    return np.column_stack([truth[:, :2] + off, truth[:, 2] + dth])


def predict(drive, sensor, frames: np.ndarray, priors: np.ndarray, batch_size: int = 4, progress: bool = True) -> dict:
    """Pass 1: run the sensor model on each frame; returns arrays keyed like predictions.npz."""
    from tqdm import tqdm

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

    from ..data.pairs import shift_image
    from .plots import stage_figure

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
