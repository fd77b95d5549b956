"""Classical baseline: Canny edges of both images and an exhaustive (x, y, theta) cost volume.

The paper's "Canny edges + CV" row. No learning. For each heading of the search grid the
radar's edge map is rotated north-up, and its correlation with the satellite crop's edge map
is computed for every (x, y) shift by zero-padded FFTs; the best (x, y, theta) wins.
Edges are widened by a Gaussian before correlating (a soft chamfer), which tolerates the
offsets between where a radar sees a wall and where a roof edge lies in the image.

Offsets follow ``docs/design.md``: d = p_true - p_prior (m, east/north); the radar's position lies at
crop pixel c + (-d_y, d_x) / res, and a correlation peak at shift (u_row, u_col) means
d = (u_col * res, -u_row * res).
"""

from __future__ import annotations

import json
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

import cv2
import numpy as np

from ..cache import write_report
from ..data.drive import Drive
from ..errors import ConfigError
from ..evaluation.matchers import network_inputs, predict_frames
from ..radar.scan import RadarScan, rotate_north_up

__all__ = [
    "CannyCVConfig",
    "CannyCVSetting",
    "CannyCVResult",
    "TUNED_FILE",
    "tuned_settings",
    "install_tuned",
    "setting_to_dict",
    "setting_from_dict",
    "canny_edges",
    "localise",
    "correlate_shifts",
    "map_grey",
    "predict_canny",
]

#: The channels of an OSM raster whose outlines a radar can see, summed into the matcher's image.
OSM_STRUCTURE = ("building", "barrier", "vegetation")


@dataclass(frozen=True)
class CannyCVConfig:
    """Tuning of the classical matcher (pixels of the working image; radians; metres)."""

    blur_sigma_px: float = 1.0  # smoothing before Canny
    low_quantile: float = 0.7  # Canny thresholds from gradient-magnitude quantiles
    high_quantile: float = 0.9
    spread_sigma_px: float = 1.5  # widening of edges before correlation
    heading_range: float = float(np.pi / 8)
    heading_step: float = float(np.radians(1.0))
    # The search space is the benchmark's, not a tuning knob: RSL-Net's CPU default searches
    # |dx|, |dy| <= 64 px at 1.3 m/px, and every method is compared over the same offsets.
    search_radius_m: float = 83.2
    normalise: bool = True  # zero-mean edge maps (penalises shifts onto empty areas)


@dataclass(frozen=True)
class CannyCVSetting:
    """A tuned matcher: its config and working geometry (crop ``size`` px at ``resolution``
    m/px), and the validation worlds it was tuned on (``benchmarks/canny_cv_check.py``)."""

    config: CannyCVConfig
    size: int
    resolution: float
    tuned_on: tuple[str, ...]


#: The settings chosen by ``python benchmarks/canny_cv_check.py [--map osm] --install`` on
#: validation worlds, per kind of map; that command writes this file.
TUNED_FILE = Path(__file__).with_name("canny_cv_tuned.json")


def setting_to_dict(setting: CannyCVSetting, **extra: Any) -> dict:
    """The setting as plain JSON values (the form of ``TUNED_FILE``'s entries), plus ``extra``."""
    return dict(
        config=asdict(setting.config),
        size=setting.size,
        resolution=setting.resolution,
        tuned_on=list(setting.tuned_on),
        **extra,
    )


def setting_from_dict(entry: dict) -> CannyCVSetting:
    """Inverse of ``setting_to_dict`` (extra keys ignored)."""
    if not isinstance(entry["tuned_on"], list):
        raise TypeError(f"tuned_on must be a list of world names, got {entry['tuned_on']!r}")
    return CannyCVSetting(
        CannyCVConfig(**entry["config"]), int(entry["size"]), float(entry["resolution"]), tuple(entry["tuned_on"])
    )


def tuned_settings(path: str | Path = TUNED_FILE) -> dict[str, CannyCVSetting]:
    """The tuned settings per kind of map ("imagery", "osm") from ``path``; a missing or
    malformed file is a ``ConfigError`` naming it."""
    path = Path(path)
    try:
        data = json.loads(path.read_text())
        return {kind: setting_from_dict(entry) for kind, entry in data.items()}
    except (OSError, json.JSONDecodeError, AttributeError, KeyError, TypeError, ValueError) as exc:
        raise ConfigError(f"{path}: not a file of tuned Canny + CV settings ({exc})") from exc


def install_tuned(kind: str, setting: CannyCVSetting, command: str, path: str | Path = TUNED_FILE) -> None:
    """Make ``setting`` the tuned one for maps of ``kind`` in ``path`` (the other kinds kept),
    with the ``command`` that chose it."""
    path = Path(path)
    data = json.loads(path.read_text()) if path.is_file() else {}
    data[kind] = setting_to_dict(setting, command=command)
    write_report(path, data)


@dataclass(frozen=True)
class CannyCVResult:
    """Estimated offset d (m, east/north), heading (rad) and the best score per heading."""

    offset: np.ndarray
    heading: float
    scores: np.ndarray
    headings: np.ndarray


def map_grey(crop: np.ndarray, channel_names: tuple[str, ...]) -> np.ndarray:
    """The matcher's image of a map crop (C, N, N): the mean of imagery's bands, or for an
    OpenStreetMap raster the sum of its structure channels (``OSM_STRUCTURE``: footprints,
    barriers, vegetation), clipped to [0, 1], whose edges are what a radar can return from."""
    crop = np.asarray(crop, np.float32)
    if any(name in channel_names for name in OSM_STRUCTURE):
        idx = [channel_names.index(n) for n in OSM_STRUCTURE if n in channel_names]
        return np.clip(crop[idx].sum(0), 0.0, 1.0)
    return crop.mean(0) if crop.ndim == 3 else crop


def canny_edges(image: np.ndarray, config: CannyCVConfig) -> np.ndarray:
    """Float32 edge map (N, N) in {0, 1} of a greyscale or (C, N, N) image in [0, 1]."""
    img = image.mean(0) if image.ndim == 3 else image
    u8 = np.clip(img * 255.0, 0, 255).astype(np.uint8)
    if config.blur_sigma_px > 0:
        u8 = cv2.GaussianBlur(u8, (0, 0), config.blur_sigma_px)
    gx = cv2.Sobel(u8, cv2.CV_32F, 1, 0)
    gy = cv2.Sobel(u8, cv2.CV_32F, 0, 1)
    mag = np.hypot(gx, gy)
    nz = mag[mag > 0]
    if nz.size == 0:
        return np.zeros_like(img, dtype=np.float32)
    # OpenCV's Canny compares L1 Sobel magnitudes; quantiles of L2 are a close, stable proxy.
    low, high = np.quantile(nz, [config.low_quantile, config.high_quantile])
    return (cv2.Canny(u8, float(low), float(high), L2gradient=True) > 0).astype(np.float32)


def correlate_shifts(fixed: np.ndarray, moving: np.ndarray, radius_px: int) -> np.ndarray:
    """C[k, u] = sum_p fixed[p + u] * moving[k, p] for every shift |u_row|, |u_col| <= radius_px.

    ``fixed`` (N, N); ``moving`` (K, N, N). Zero-padded FFTs, so no wrap-around. Returns
    (K, 2R + 1, 2R + 1) with shift u = (i - R, j - R).
    """
    n = fixed.shape[-1]
    size = cv2.getOptimalDFTSize(n + radius_px + 1)
    f = np.fft.rfft2(fixed, s=(size, size))
    m = np.fft.rfft2(moving, s=(size, size))
    corr = np.fft.irfft2(f[None] * np.conj(m), s=(size, size))
    idx = np.arange(-radius_px, radius_px + 1) % size
    return corr[:, idx][:, :, idx]


def localise(
    radar: np.ndarray,
    satellite: np.ndarray,
    prior_heading: float,
    resolution: float,
    config: CannyCVConfig = CannyCVConfig(),
) -> CannyCVResult:
    """Best (d, heading) for a forward-up radar image (N, N) and a north-up crop (C, N, N)
    at ``resolution`` m/px, searching headings prior_heading + [-range, range]."""
    deltas = np.arange(-config.heading_range, config.heading_range + 1e-9, config.heading_step)
    headings = prior_heading + deltas
    radar_edges = canny_edges(radar, config)
    sat_edges = canny_edges(satellite, config)
    if config.spread_sigma_px > 0:
        radar_edges = cv2.GaussianBlur(radar_edges, (0, 0), config.spread_sigma_px)
        sat_edges = cv2.GaussianBlur(sat_edges, (0, 0), config.spread_sigma_px)
    if config.normalise:
        sat_edges = sat_edges - sat_edges.mean()
    rotated = np.stack([rotate_north_up(radar_edges, float(h)) for h in headings])
    radius = int(np.ceil(config.search_radius_m / resolution))
    corr = correlate_shifts(sat_edges, rotated, radius)
    k, i, j = np.unravel_index(np.argmax(corr), corr.shape)
    offset = np.array([(j - radius) * resolution, -(i - radius) * resolution])
    return CannyCVResult(offset, float(headings[k]), corr.reshape(len(headings), -1).max(1), headings)


def predict_canny(
    drive: Drive, frames: np.ndarray, priors: np.ndarray, size: int, resolution: float, config: CannyCVConfig
) -> dict[str, np.ndarray]:
    """Canny edges + cost volume (``rslpf.baselines.canny_cv``) at ``size`` px and ``resolution``
    m/px; crops reaching off the map are zero-filled (canny_cv_check.py tunes it on the same inputs)."""
    names = drive.satellite.channel_names

    def inputs(scan: RadarScan, frame: int, prior: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        channels = drive.satellite.channels
        return network_inputs(drive, frame, scan, prior[:2], size, resolution, channels, allow_partial=True)

    def run(batch: list, pri: np.ndarray) -> np.ndarray:
        out = []
        for (radar, crop), p in zip(batch, pri, strict=True):
            r = localise(radar, map_grey(crop, names), float(p[2]), resolution, config)
            out.append([p[0] + r.offset[0], p[1] + r.offset[1], r.heading])
        return np.array(out)

    return predict_frames(drive, frames, priors, inputs, run, 1, f"Canny + CV {drive.name}")
