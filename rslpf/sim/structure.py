"""Structure statistics of a Navtech scan, for setting simulated scans beside real ones.

A strong return is a uint8 power above ``STRONG`` (2% of the real Oxford bins exceed it) beyond
``MIN_RANGE_M``; a streak is an azimuth with over ``STREAK_SHARE`` of its bins above
``STREAK_LEVEL``. Used by ``rslpf.sim.compare_real`` and ``rslpf.evaluation.real_street``.
"""

from __future__ import annotations

from itertools import pairwise

import numpy as np

from ..radar.scan import RadarScan

__all__ = [
    "STRONG",
    "MIN_RANGE_M",
    "STREAK_LEVEL",
    "STREAK_SHARE",
    "RANGE_BANDS_M",
    "uint8_power",
    "strong_returns",
    "first_strong",
    "structure_statistics",
    "finite_mean",
]

STRONG = 60  # uint8 power of a strong return (2% of the real Oxford bins exceed it)
MIN_RANGE_M = 3.0
STREAK_LEVEL, STREAK_SHARE = 40, 0.3
RANGE_BANDS_M = (3.0, 10.0, 20.0, 40.0, 60.0, 100.0, 165.0)  # edges of the strong share by range


def uint8_power(scan: RadarScan) -> np.ndarray:
    """The scan's power as the sensor's uint8 levels (float array, 0-255)."""
    return np.round(np.clip(scan.power, 0, 1) * 255.0)


def strong_returns(scan: RadarScan) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The scan's uint8 power (A, B), its bins' ranges (B,) in metres and the strong-return mask
    (A, B): power above STRONG beyond MIN_RANGE_M."""
    p, r = uint8_power(scan), scan.bin_ranges()
    return p, r, (p > STRONG) & (r[None, :] >= MIN_RANGE_M)


def first_strong(strong: np.ndarray, r: np.ndarray) -> np.ndarray:
    """Range (m) of each azimuth's first strong bin (NaN where none), from ``strong_returns``'
    mask and ranges."""
    return np.where(strong.any(1), r[np.argmax(strong, axis=1)], np.nan)


def finite_mean(values: list[float] | np.ndarray) -> float:
    """The mean of the finite values; NaN (without a warning) when there is none."""
    v = np.asarray(values, np.float64)
    v = v[np.isfinite(v)]
    return float(v.mean()) if v.size else float("nan")


def structure_statistics(scan: RadarScan) -> dict[str, float]:
    """Strong returns behind the first, peaks per azimuth, median range of strong returns,
    bright azimuth streaks, and the share of strong bins per range band (``RANGE_BANDS_M``),
    of one scan."""
    p, r, strong = strong_returns(scan)
    first = first_strong(strong, r)
    behind = strong & (r[None, :] > first[:, None] + 5.0)
    rising = (p[:, 1:-1] > p[:, :-2]) & (p[:, 1:-1] >= p[:, 2:]) & strong[:, 1:-1]
    bands = {}
    for lo, hi in pairwise(RANGE_BANDS_M):  # NaN for a band beyond the scan's reach
        band = (r >= lo) & (r < hi)
        bands[f"strong_share_{lo:g}_{hi:g}m"] = float(strong[:, band].mean()) if band.any() else float("nan")
    return {
        "strong_share": float(strong.mean()),
        "behind_first_share": float(behind.sum() / max(strong.sum(), 1)),
        "peaks_per_azimuth": float(rising.sum(1).mean()),
        "median_strong_range_m": float(np.median(np.broadcast_to(r, p.shape)[strong]))
        if strong.any()
        else float("nan"),
        "streaks": int(((p > STREAK_LEVEL).mean(1) > STREAK_SHARE).sum()),
        **bands,
    }
