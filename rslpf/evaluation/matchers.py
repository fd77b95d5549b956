"""Running a per-frame localiser over a drive's frames at given priors: the inputs every
localiser shares (the motion-compensated radar image, the map crop), the loop that times them,
The arrays they return are those of
``rslpf.evaluation.perframe.predict``, so that ``score`` scores any method alike."""

from __future__ import annotations

import logging
import time
from collections.abc import Callable

import numpy as np

from ..data.drive import Drive, frame_velocity
from ..errors import DataFormatError, OutsideMapError, ShapeError
from ..radar.scan import RadarScan, polar_to_cartesian

__all__ = ["network_inputs", "predict_frames"]

log = logging.getLogger(__name__)


def network_inputs(
    drive: Drive,
    frame: int,
    scan: RadarScan,
    prior_xy: np.ndarray,
    size: int,
    resolution: float,
    channels: int = 3,
    allow_partial: bool = False,
) -> tuple[np.ndarray, np.ndarray]:
    """A localiser's inputs for one frame: the forward-up radar image (N, N) of ``scan``,
    motion-compensated with the drive's odometry as ``SensorModel`` does, and the north-up
    map crop (C, N, N) at ``prior_xy`` (metres), single-band maps replicated to
    ``channels``. N = ``size`` px at ``resolution`` m/px. Raises OutsideMapError when the crop
    leaves the map, unless ``allow_partial`` (then zero-filled outside)."""
    if drive.satellite is None:
        raise DataFormatError(f"{drive.name}: no map to crop")
    velocity = frame_velocity(drive, frame)
    ok = velocity is not None and bool(np.all(np.isfinite(velocity)))
    radar = polar_to_cartesian(scan, size, resolution, velocity=velocity if ok else None).image
    crop = drive.satellite.crop(prior_xy, size, resolution, allow_partial=allow_partial).image
    if crop.shape[0] == 1 and channels > 1:
        crop = np.repeat(crop, channels, axis=0)
    if crop.shape[0] != channels:
        raise ShapeError(f"{drive.satellite.source}: {crop.shape[0]} bands, the method needs {channels}")
    return radar, crop


def predict_frames(
    drive: Drive,
    frames: np.ndarray,
    priors: np.ndarray,
    inputs: Callable[[RadarScan, int, np.ndarray], tuple[np.ndarray, np.ndarray]],
    localise: Callable[[list, np.ndarray], np.ndarray],
    batch_size: int,
    desc: str,
) -> dict[str, np.ndarray]:
    """Run a per-frame localiser over ``frames`` with ``priors`` (F, 3): ``inputs(scan, frame,
    prior)`` builds one frame's inputs (OutsideMapError: that frame's estimate stays NaN),
    ``localise(list of inputs, priors (B, 3))`` returns poses (B, 3). Returns the arrays of
    ``rslpf.evaluation.perframe.predict``: ``ms`` per frame for inputs + localisation, ``ms_data`` for
    loading (simulating) the scan; ``soft`` is the estimate (no soft-argmax here)."""
    from tqdm import tqdm

    est = np.full((frames.size, 3), np.nan)
    ms, ms_data = np.full(frames.size, np.nan), np.full(frames.size, np.nan)
    for start in tqdm(range(0, frames.size, batch_size), desc=desc, leave=False):
        idx = np.arange(start, min(start + batch_size, frames.size))
        t0 = time.perf_counter()
        scans = [drive.scan(int(frames[k])) for k in idx]
        t1 = time.perf_counter()
        ok, batch = [], []
        for k, scan in zip(idx, scans, strict=True):
            try:
                batch.append(inputs(scan, int(frames[k]), priors[k]))
                ok.append(k)
            except OutsideMapError as exc:
                log.warning("%s frame %d: %s", drive.name, frames[k], exc)
        if ok:
            est[ok] = localise(batch, priors[ok])
        t2 = time.perf_counter()
        ms[ok] = 1e3 * (t2 - t1) / max(len(ok), 1)
        ms_data[idx] = 1e3 * (t1 - t0) / idx.size
    return dict(frames=frames, priors=priors, estimate=est, soft=est.copy(), ms=ms, ms_data=ms_data)
