"""A GNSS receiver's fixes along a trajectory: noise, wandering bias, outages, multipath.

Errors per axis (east, north): white noise, plus a first-order Gauss-Markov bias (the slowly
wandering offset of an uncorrected receiver), plus multipath jumps of several metres lasting
seconds. Outages are NaN runs. Outages and multipath are far more frequent in urban canyons,
measured from the world's buildings as the share of the sky's directions they block. The
reported sigma follows the conditions a receiver can see (fewer satellites in a canyon) but
not multipath, so it is optimistic exactly when the fix is worst.
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np

from .types import Building

__all__ = ["GnssConfig", "GnssTrack", "canyon_index", "simulate_gnss"]


@dataclass(frozen=True)
class GnssConfig:
    """GNSS error model. Metres (per axis), seconds, events per second."""

    white_sigma: float = 1.0
    bias_sigma: float = 1.5
    bias_tau_s: float = 40.0
    outage_rate_open: float = 1.0 / 1200.0
    outage_rate_canyon: float = 1.0 / 60.0  # at canyon index 1 (rate interpolates)
    outage_mean_s: float = 6.0
    outage_max_s: float = 30.0
    multipath_rate_open: float = 1.0 / 900.0
    multipath_rate_canyon: float = 1.0 / 25.0
    multipath_jump_m: tuple[float, float] = (3.0, 12.0)
    multipath_duration_s: tuple[float, float] = (2.0, 10.0)
    canyon_sigma_gain: float = 1.0  # reported and true noise grow by (1 + gain * canyon)
    reported_jitter: float = 0.1  # log-normal jitter of the reported sigma


@dataclass(frozen=True)
class GnssTrack:
    """Fixes ``xy`` (F, 2) m (NaN in outages), reported 1-sigma per axis ``sigma`` (F,) m
    (NaN in outages), the true ``error`` (F, 2) m, ``multipath`` (F,) bool, ``canyon`` (F,)
    index in [0, 1]."""

    xy: np.ndarray
    sigma: np.ndarray
    error: np.ndarray
    multipath: np.ndarray
    canyon: np.ndarray


def canyon_index(
    xy: np.ndarray,
    buildings: tuple[Building, ...],
    cell: float = 2.0,
    directions: int = 16,
    max_range: float = 80.0,
    mask_deg: float = 25.0,
    antenna_height: float = 2.0,
) -> np.ndarray:
    """(F,) share of horizontal directions in which buildings rise above ``mask_deg`` of
    elevation seen from each point (F, 2): 0 in the open, ~0.7 in a street of tall buildings."""
    xy = np.asarray(xy, dtype=np.float64)
    if len(buildings) == 0 or len(xy) == 0:
        return np.zeros(len(xy))
    lo = xy.min(0) - max_range - cell
    hi = xy.max(0) + max_range + cell
    w, h = (np.ceil((hi - lo) / cell).astype(int) + 1).tolist()
    heights = np.zeros((h, w), np.float32)
    for b in sorted(buildings, key=lambda b: b.height):
        poly = np.round((np.asarray(b.footprint) - lo) / cell * 16).astype(np.int32)
        cv2.fillPoly(heights, [poly.reshape(-1, 1, 2)], float(b.height), shift=4)
    dist = np.arange(cell, max_range + 1e-9, cell)
    ang = np.arange(directions) * 2 * np.pi / directions
    ray = np.stack([np.cos(ang), np.sin(ang)], -1)[:, None, :] * dist[None, :, None]  # (D, R, 2)
    pts = (xy[:, None, None, :] + ray[None] - lo) / cell
    col = np.clip(np.round(pts[..., 0]).astype(int), 0, w - 1)
    row = np.clip(np.round(pts[..., 1]).astype(int), 0, h - 1)
    elev = np.arctan2(heights[row, col] - antenna_height, dist[None, None, :])
    blocked = elev.max(-1) > np.radians(mask_deg)
    return blocked.mean(-1)


def _events(
    n: int, dt: float, rate: np.ndarray, duration: np.ndarray, rng: np.random.Generator
) -> list[tuple[int, int]]:
    """Non-overlapping (start, stop) frame ranges of events starting with ``rate`` (F,) per
    second and lasting ``duration`` (F,) seconds when started at that frame."""
    starts = rng.random(n) < 1.0 - np.exp(-rate * dt)
    out, busy_until = [], -1
    for i in np.flatnonzero(starts):
        if i <= busy_until:
            continue
        stop = min(n, i + max(1, int(round(duration[i] / dt))))
        out.append((int(i), stop))
        busy_until = stop
    return out


def simulate_gnss(
    true_xy: np.ndarray,
    dt: float,
    canyon: np.ndarray,
    rng: np.random.Generator,
    config: GnssConfig = GnssConfig(),
    overhead: np.ndarray | None = None,
) -> GnssTrack:
    """Fixes at every frame of a track ``true_xy`` (F, 2) m sampled every ``dt`` seconds.

    ``overhead`` (F,) bool marks frames under a bridge: no fix there, nor for the 1-4 s the
    receiver takes to reacquire after it."""
    true_xy = np.asarray(true_xy, dtype=np.float64)
    n = len(true_xy)
    canyon = np.asarray(canyon, dtype=np.float64)
    gain = 1.0 + config.canyon_sigma_gain * canyon
    white = config.white_sigma * gain[:, None] * rng.standard_normal((n, 2))
    phi = np.exp(-dt / config.bias_tau_s)
    drive_noise = config.bias_sigma * np.sqrt(1.0 - phi**2) * rng.standard_normal((n, 2))
    bias = np.empty((n, 2))
    bias[0] = config.bias_sigma * rng.standard_normal(2)
    for i in range(1, n):
        bias[i] = phi * bias[i - 1] + drive_noise[i]
    # multipath: a jump to a fixed offset, ramping in and out over about a second.
    mp = np.zeros((n, 2))
    mp_flag = np.zeros(n, bool)
    mp_rate = config.multipath_rate_open + (config.multipath_rate_canyon - config.multipath_rate_open) * canyon
    mp_len = rng.uniform(*config.multipath_duration_s, size=n)
    for start, stop in _events(n, dt, mp_rate, mp_len, rng):
        size = rng.uniform(*config.multipath_jump_m)
        ang = rng.uniform(-np.pi, np.pi)
        k = np.arange(stop - start)
        ramp = np.minimum(1.0, np.minimum(k + 1, stop - start - k) * dt)
        mp[start:stop] = size * ramp[:, None] * np.array([np.cos(ang), np.sin(ang)])
        mp_flag[start:stop] = True
    error = white + bias * gain[:, None] + mp
    honest = np.hypot(config.white_sigma, config.bias_sigma) * gain
    sigma = honest * np.exp(config.reported_jitter * rng.standard_normal(n))
    fixes = true_xy + error
    out_rate = config.outage_rate_open + (config.outage_rate_canyon - config.outage_rate_open) * canyon
    out_len = np.minimum(rng.exponential(config.outage_mean_s, size=n), config.outage_max_s)
    lost = np.zeros(n, bool)
    for start, stop in _events(n, dt, out_rate, out_len, rng):
        lost[start:stop] = True
    if overhead is not None and np.any(overhead):
        under = np.flatnonzero(np.asarray(overhead, bool))
        ends = under[np.append(np.diff(under) > 1, True)]
        for i, reacquire in zip(ends, rng.uniform(1.0, 4.0, size=len(ends)), strict=True):
            lost[i : i + 1 + int(round(reacquire / dt))] = True
        lost[under] = True
    fixes[lost] = np.nan
    sigma[lost] = np.nan
    return GnssTrack(fixes, sigma, error, mp_flag, canyon)
