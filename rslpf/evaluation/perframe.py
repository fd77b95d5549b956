"""Per-frame localisation as in the paper, in two passes: ``predict`` runs the sensor model at
seeded priors and returns arrays (exported as ``predictions.npz``), ``score`` turns them into
the paper's Table I columns and the ratio under thresholds. ``figures`` draws the network's
stages for a few frames. ``python -m rslpf.evaluate`` is the command line."""

from __future__ import annotations

import logging
import time
from collections.abc import Callable, Iterator
from pathlib import Path

import numpy as np

from ..data.drive import frame_velocity
from ..errors import OutsideMapError
from ..maps.alignment import MapAlignment
from ..memory import HeapTrimmer
from ..radar.scan import rotate_north_up
from .metrics import pose_errors, ratio_under_threshold, summarise

__all__ = [
    "THRESHOLDS_M",
    "draw_priors",
    "draw_trials",
    "predict",
    "trial_batches",
    "measure_trials",
    "score",
    "block",
    "per_scan",
    "figures",
    "trial_figures",
    "check_not_trained_on",
]

log = logging.getLogger(__name__)
THRESHOLDS_M = np.arange(0.5, 20.01, 0.5)


def check_not_trained_on(weights_meta: dict, drive_name: str, weights: str) -> None:
    """RslpfError when the weights' training bank holds this drive (a real drive folder or a
    simulated world): weights tuned on a bank never evaluate its own scans."""
    from pathlib import PurePath

    drives = (weights_meta.get("train_bank") or {}).get("drives") or []
    mine = PurePath(drive_name).name
    if any(PurePath(str(d)).name == mine for d in drives):
        from ..errors import ConfigError

        raise ConfigError(f"{weights}: trained on a bank that holds {drive_name}; its scans are not a test for them")


def draw_priors(truth: np.ndarray, rng: np.random.Generator, max_offset_m: float, max_heading: float) -> np.ndarray:
    """Perturbed priors (F, 3): truth + U(-max, max) in world x and y, and in heading."""
    off = rng.uniform(-max_offset_m, max_offset_m, size=(truth.shape[0], 2))
    dth = rng.uniform(-max_heading, max_heading, size=truth.shape[0])
    return np.column_stack([truth[:, :2] + off, truth[:, 2] + dth])


def draw_trials(
    frames: np.ndarray,
    truth: np.ndarray,
    rng: np.random.Generator,
    max_offset_m: float,
    max_heading: float,
    per_frame: int = 1,
) -> tuple[np.ndarray, np.ndarray]:
    """(frames, priors) of the trials: one prior per frame drawn frame by frame (``draw_priors``)
    when ``per_frame`` is 1; else ``per_frame`` offsets (x, y, heading) drawn once and added to
    every frame's truth, so that every scan is tried from the same priors. ``truth`` is the
    truth of ``frames`` (F, 3); the frames come back repeated, each one's trials together."""
    if per_frame < 1:
        raise ValueError(f"per_frame must be >= 1, got {per_frame}")
    if per_frame == 1:
        return frames, draw_priors(truth, rng, max_offset_m, max_heading)
    off = rng.uniform(-max_offset_m, max_offset_m, size=(per_frame, 2))
    dth = rng.uniform(-max_heading, max_heading, size=per_frame)
    offsets = np.column_stack([off, dth])
    priors = (truth[:, None, :] + offsets[None]).reshape(-1, 3)
    return np.repeat(frames, per_frame), priors


def trial_batches(
    drive, frames: np.ndarray, batch_size: int, desc: str, progress: bool = True
) -> Iterator[tuple[np.ndarray, list, list, float]]:
    """The trials of ``frames`` (a frame listed several times in a row, once per prior, is read
    once) in batches of ``batch_size``, with a progress bar and the heap handed back between
    batches: (indices into ``frames``, their scans, their velocities, seconds spent reading the
    scans)."""
    from tqdm import tqdm

    last = None
    trim_heap = HeapTrimmer()
    for start in tqdm(range(0, frames.size, batch_size), desc=desc, disable=not progress):
        trim_heap()
        idx = np.arange(start, min(start + batch_size, frames.size))
        t0 = time.perf_counter()
        scans = []
        for k in idx:
            if last is None or last[0] != int(frames[k]):
                last = (int(frames[k]), drive.scan(int(frames[k])))
            scans.append(last[1])
        read_s = time.perf_counter() - t0
        yield idx, scans, [frame_velocity(drive, int(frames[k])) for k in idx], read_s


def measure_trials(
    measure_batch: Callable[[list, np.ndarray, list], list],
    measure_one: Callable[[object, np.ndarray, object], object],
    scans: list,
    priors: np.ndarray,
    velocities: list,
    on_skip: Callable[[int, OutsideMapError], None] | None = None,
) -> list:
    """``measure_batch(scans, priors, velocities)``; where a crop leaves the map, ``measure_one(scan,
    prior, velocity)`` trial by trial, so that only the trials off the map are lost: None in their
    place (``on_skip(k, error)`` is told of each)."""
    try:
        return list(measure_batch(scans, priors, velocities))
    except OutsideMapError:
        out = []
        for k, (scan, velocity) in enumerate(zip(scans, velocities, strict=True)):
            try:
                out.append(measure_one(scan, priors[k], velocity))
            except OutsideMapError as exc:
                if on_skip is not None:
                    on_skip(k, exc)
                out.append(None)
        return out


def predict(
    drive,
    sensor,
    frames: np.ndarray,
    priors: np.ndarray,
    batch_size: int = 4,
    progress: bool = True,
    prior_box: tuple[float, float] | None = None,
    crops: tuple[np.ndarray, str] | None = None,
) -> dict:
    """Pass 1: run the sensor model on each frame (a frame listed several times in a row, once
    per prior, is read once); returns arrays keyed like predictions.npz. With ``prior_box`` =
    (the bound of the trials' prior offsets, its blur; m) also ``within_prior``: each surface's
    mode under that prior (``Measurement.pose_within``), the estimate that uses what the prior says.
    With ``crops`` = (crop-centre offsets (K, 2) m, rule) each trial is measured against K crops
    and their surfaces combined (``rslpf.sensor.multicrop``); its time counts all K passes."""
    from ..sensor.multicrop import measure_multicrop

    def measure(batch_scans: list, batch_priors: np.ndarray, batch_vels: list) -> list:
        if crops is None:
            return sensor.measure_batch(batch_scans, drive.satellite, batch_priors, batch_vels)
        return measure_multicrop(sensor, batch_scans, drive.satellite, batch_priors, crops[0], batch_vels, crops[1])

    def measure_one(scan, prior: np.ndarray, velocity):
        if crops is None:
            return sensor.measure(scan, drive.satellite, prior, velocity)
        return measure([scan], prior[None], [velocity])[0]

    est = np.full((frames.size, 3), np.nan)
    within = np.full((frames.size, 3), np.nan)
    soft = np.full((frames.size, 3), np.nan)
    quality = np.full(frames.size, np.nan)
    ms = np.full(frames.size, np.nan)
    ms_data = np.full(frames.size, np.nan)
    for idx, scans, vels, read_s in trial_batches(drive, frames, batch_size, f"evaluate {drive.name}", progress):
        t1 = time.perf_counter()

        def skipped(k: int, exc: OutsideMapError, idx: np.ndarray = idx) -> None:
            log.warning("skipping frame %d: %s", frames[idx[k]], exc)

        meas = measure_trials(measure, measure_one, scans, priors[idx], vels, skipped)
        t2 = time.perf_counter()
        for k, m in zip(idx, meas, strict=True):
            if m is None:
                continue
            est[k] = m.pose
            if prior_box is not None:
                within[k] = m.pose_within(*prior_box)
            d = m.offset_expectation
            soft[k] = [m.prior_pose[0] + d[0], m.prior_pose[1] + d[1], m.heading]
            quality[k] = m.quality()
            ms[k] = 1e3 * (t2 - t1) / idx.size
            ms_data[k] = 1e3 * read_s / idx.size
    out = dict(frames=frames, priors=priors, estimate=est, soft=soft, quality=quality, ms=ms, ms_data=ms_data)
    if prior_box is not None:
        out["within_prior"] = within
    return out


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
    if "within_prior" in pred:
        out["within_prior"] = block(pred["within_prior"], gt)
    out["prior"] = block(pred["priors"], gt)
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
    q = pred.get("quality")
    if q is not None and np.isfinite(q).any():
        out["quality_mean"], out["quality_median"] = float(np.nanmean(q)), float(np.nanmedian(q))
    return out


def block(estimate: np.ndarray, truth: np.ndarray, ms: np.ndarray | None = None) -> dict:
    """A method's scores on the same trials as the network's (``summarise``'s keys, and its
    ``ms_per_localisation`` when timed; None for methods that take no time, like the prior)."""
    out = summarise(estimate, truth)
    out["ms_per_localisation"] = float(np.nanmean(ms)) if ms is not None and np.isfinite(ms).any() else None
    return out


def per_scan(pred: dict, truth: np.ndarray, odometry: np.ndarray, road_dirs: np.ndarray | None = None) -> list[dict]:
    """Per scan of the trials (``pred["frames"]`` repeated, one trial per prior):

    - ``consistency``: share of the trials within 3 m of that scan's median estimate;
    - ``e_along_mean`` / ``e_across_mean``: mean absolute error along and across the road at
      the truth (``road_dirs`` (F,) rad per frame of the drive; NaN without a road);
    - ``e_xy_median_estimate``: error of the median estimate;
    - ``step_m`` / ``odometry_step_m`` / ``step_error_m``: the displacement from the previous
      evaluated scan's median estimate to this one's, the radar odometry's displacement over
      the same frames (``odometry`` (F, 3) of the drive, composed), and the norm of their
      difference with the odometry turned by the previous median estimate's heading: a check
      that needs no absolute truth.
    """
    from ..geometry import compose, rotation_matrix

    frames = np.asarray(pred["frames"])
    rows, prev = [], None
    for f in dict.fromkeys(int(v) for v in frames):
        k = np.flatnonzero(frames == f)
        est = pred["estimate"][k]
        ok = np.isfinite(est[:, :2]).all(1)
        g = truth[f]
        row: dict = {"frame": f, "trials": int(k.size), "estimated": int(ok.sum())}
        if ok.any():
            med = np.median(est[ok], axis=0)
            med[2] = float(np.arctan2(np.median(np.sin(est[ok, 2])), np.median(np.cos(est[ok, 2]))))
            row["consistency"] = float(np.mean(np.linalg.norm(est[ok, :2] - med[:2], axis=1) <= 3.0))
            row["e_xy_median_estimate"] = float(np.linalg.norm(med[:2] - g[:2]))
            d = est[ok, :2] - g[:2]
            a = road_dirs[f] if road_dirs is not None else np.nan
            if np.isfinite(a):
                along = d @ np.array([np.cos(a), np.sin(a)])
                across = d @ np.array([-np.sin(a), np.cos(a)])
                row["e_along_mean"], row["e_across_mean"] = float(np.abs(along).mean()), float(np.abs(across).mean())
            if prev is not None:
                pf, pmed = prev
                odo = np.zeros(3)
                for j in range(pf + 1, f + 1):
                    odo = compose(odo, odometry[j])
                step = med[:2] - pmed[:2]
                odo_world = rotation_matrix(pmed[2]) @ odo[:2]
                row["step_m"] = float(np.linalg.norm(step))
                row["odometry_step_m"] = float(np.linalg.norm(odo[:2]))
                row["step_error_m"] = float(np.linalg.norm(step - odo_world))
            prev = (f, med)
        rows.append(row)
    return rows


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
                "map I_S": drive.satellite.preview(crop),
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


def trial_figures(drive, pred: dict, out: Path, count: int, prefix: str = "trial") -> list[Path]:
    """For ``count`` trials spread over the run: the scan (north-up, red) over the map at the
    truth and at the trial's estimate, written to ``out/<prefix>_<k>.png``."""
    import matplotlib.pyplot as plt

    from ..radar.scan import polar_to_cartesian

    size, res = 192, 0.8665
    paths = []
    picks = np.unique(np.linspace(0, pred["frames"].size - 1, count).round().astype(int)) if count else []
    for k in picks:
        f, est = int(pred["frames"][k]), pred["estimate"][k]
        if not np.isfinite(est).all():
            continue
        cart = polar_to_cartesian(drive.scan(f), size, res, velocity=frame_velocity(drive, f)).image
        gain = 1.0 / max(float(np.percentile(cart, 99.5)), 1e-6)
        fig, axes = plt.subplots(1, 2, figsize=(8.4, 4.4))
        for ax, pose, name in ((axes[0], drive.poses[f], "truth"), (axes[1], est, "estimate")):
            crop = drive.satellite.crop(pose[:2], size, res, allow_partial=True).image
            picture = drive.satellite.preview(crop)
            picture = picture if picture.ndim == 3 else np.repeat(picture[..., None], 3, -1)
            radar = np.clip(rotate_north_up(cart, float(pose[2])) * gain, 0, 1)[..., None]
            ax.imshow(picture * (1 - radar) + radar * np.array([0.9, 0.0, 0.0]))
            e = pose_errors(pose[None], drive.poses[f][None])[0]
            ax.set_title(f"at the {name} (e_xy {e[3]:.1f} m, e_theta {np.degrees(e[2]):.1f} deg)", fontsize=9)
            ax.set_axis_off()
        fig.suptitle(f"{drive.name} frame {f}, trial {k}: radar (red) over the {drive.satellite.kind} map", fontsize=10)
        fig.tight_layout()
        path = Path(out) / f"{prefix}_{k:04d}.png"
        fig.savefig(path, dpi=90)
        plt.close(fig)
        paths.append(path)
    return paths
