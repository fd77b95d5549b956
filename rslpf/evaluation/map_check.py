"""Is this the map of where the radar is? A test of the map against decoys of itself.

``Measurement.quality()`` alone cannot say: its level depends on the scene, the radar and the
map source (near 0.7 on simulated right maps and 0.07 on wrong ones, but 0.55 against 0.41 on
the real Oxford street, where a threshold chosen in simulation passes both). The map check
compares each trial's quality on the map as given with the same scan's quality, at the same
prior, on ``K`` decoys: the same map shifted by ``K`` offsets on a ring (a map of somewhere
else, with the same content, source and rendering). On the right map a trial's quality should
beat most of its decoys; on a wrong map the map as given is one more decoy, and its rank among
them is uniform. So the rank needs no threshold fitted to a domain:

- per trial: the share of its decoys whose quality is below the claimed map's (ties count
  half; decoys whose crop leaves the map are left out);
- per scan: the mean rank of its trials (trials of one scan share the scan, so they are not
  independent of each other);
- the verdict: a one-sided Wilcoxon signed-rank test of the scans' mean ranks against 0.5 (no
  better than a map of elsewhere), and the size of the effect: the map is *confirmed* when
  p < ``ALPHA`` (0.01) and the mean rank is at least ``MIN_RANK`` (0.75: the map beats its
  decoys in three comparisons of four). Scans of one drive share a place and a map
  registration, so the p-value treats them as more independent than they are; the rank
  criterion was added on simulated validation worlds (``benchmarks/map_check.py``), where a
  wrong map in a denser part of a world than its decoys' beat them with rank 0.64 at p = 0.001.
  It is a screen, not a proof.
"""

from __future__ import annotations

import time

import numpy as np

from ..errors import ConfigError
from ..geometry import ring_offsets
from .perframe import measure_trials, trial_batches

__all__ = ["ALPHA", "MIN_RANK", "check_map", "decoy_offsets", "decoy_qualities", "qualities", "rank_test"]

#: The test's level: the map is confirmed when the scans beat its decoys at p < ALPHA ...
ALPHA = 0.01
#: ... and its mean rank among them is at least MIN_RANK.
MIN_RANK = 0.75


def decoy_offsets(count: int = 8, radius_m: float = 250.0) -> np.ndarray:
    """(count, 2) map shifts (m, east and north) evenly on a circle of ``radius_m``, the first
    due east: at 250 m no decoy's crop (166 m across for the cpu network) overlaps the true place."""
    if count < 1 or not radius_m > 0:
        raise ConfigError(f"decoy_offsets: need count >= 1 and radius_m > 0, got {count}, {radius_m}")
    return ring_offsets(count, radius_m)


def qualities(sensor, scans: list, satellite_map, priors: np.ndarray, velocities: list | None = None) -> np.ndarray:
    """``quality()`` of each scan measured at its prior (N, 3) on ``satellite_map``, in one batch:
    (N,), NaN where the crop leaves the map (those measured one by one, so only they are lost)."""
    velocities = velocities if velocities is not None else [None] * len(scans)
    meas = measure_trials(
        lambda s, p, v: sensor.measure_batch(s, satellite_map, p, v),
        lambda s, p, v: sensor.measure(s, satellite_map, p, v),
        scans,
        np.asarray(priors),
        velocities,
    )
    return np.array([np.nan if m is None else m.quality() for m in meas])


def check_map(
    sensor,
    scans: list,
    satellite_map,
    priors: np.ndarray,
    velocities: list | None = None,
    count: int = 8,
    radius_m: float = 250.0,
) -> dict:
    """The map check for your own scans: is ``satellite_map`` the map of where they were taken?
    Each scan (a ``RadarScan`` or Cartesian image) is measured at its prior pose (N, 3; world
    metres and radians, e.g. your estimator's prediction) on the map and on ``count`` decoys
    ``radius_m`` metres away; ``rank_test``'s figures, each scan its own group (scans from one
    stretch of road are not independent: see the module's note). Costs ``count + 1``
    localisations per scan."""
    priors = np.asarray(priors, float).reshape(-1, 3)
    claimed = qualities(sensor, scans, satellite_map, priors, velocities)
    offsets = decoy_offsets(count, radius_m)
    decoys = np.column_stack(
        [
            qualities(sensor, scans, satellite_map.shifted(float(dx), float(dy)), priors, velocities)
            for dx, dy in offsets
        ]
    )
    return dict(rank_test(claimed, decoys, np.arange(len(scans))), radius_m=float(radius_m))


def decoy_qualities(
    drive, sensor, frames: np.ndarray, priors: np.ndarray, offsets: np.ndarray, batch_size: int = 4
) -> tuple[np.ndarray, float]:
    """Each trial's ``quality()`` on the drive's map shifted by each offset: (T, K), NaN where
    the decoy's crop leaves the map; and the milliseconds per localisation. ``frames`` (T,) and
    ``priors`` (T, 3) are the evaluation's trials; each scan is read once per batch."""
    offsets = np.asarray(offsets, float).reshape(-1, 2)
    maps = [drive.satellite.shifted(float(dx), float(dy)) for dx, dy in offsets]
    out = np.full((frames.size, len(maps)), np.nan)
    seconds, calls = 0.0, 0
    for idx, scans, vels, _ in trial_batches(drive, frames, batch_size, f"map check {drive.name}"):
        for j, decoy in enumerate(maps):
            t0 = time.perf_counter()
            out[idx, j] = qualities(sensor, scans, decoy, priors[idx], vels)
            seconds += time.perf_counter() - t0
            calls += idx.size
    return out, 1e3 * seconds / max(calls, 1)


def rank_test(
    claimed: np.ndarray, decoys: np.ndarray, scans: np.ndarray, alpha: float = ALPHA, min_rank: float = MIN_RANK
) -> dict:
    """The map check's figures from the trials' qualities: ``claimed`` (T,) on the map as given,
    ``decoys`` (T, K) on its decoys (NaN: none there), ``scans`` (T,) each trial's scan (frame).

    Returns the mean rank over trials and per scan, the decoys' and the map's mean quality, the
    Wilcoxon p-value over scans and ``confirmed`` (p < alpha and mean rank >= min_rank)."""
    from scipy.stats import wilcoxon

    claimed = np.asarray(claimed, float)
    decoys = np.asarray(decoys, float)
    scans = np.asarray(scans)
    if decoys.ndim != 2 or decoys.shape[0] != claimed.shape[0] or scans.shape != claimed.shape:
        raise ConfigError(
            f"rank_test: need claimed (T,), decoys (T, K), scans (T,); got {claimed.shape}, {decoys.shape}, "
            f"{scans.shape}"
        )
    valid = np.isfinite(decoys)
    below = np.where(valid, (decoys < claimed[:, None]) + 0.5 * (decoys == claimed[:, None]), 0.0).sum(1)
    usable = valid.sum(1)
    keep = np.isfinite(claimed) & (usable > 0)
    rank = np.full(claimed.shape, np.nan)
    rank[keep] = below[keep] / usable[keep]
    ids = list(dict.fromkeys(scans[keep].tolist()))
    scan_ranks = np.array([rank[keep & (scans == s)].mean() for s in ids])
    diffs = scan_ranks - 0.5
    if diffs.size and np.any(diffs != 0):
        p = float(wilcoxon(diffs, alternative="greater", zero_method="zsplit").pvalue)
    else:  # no scan, or every scan exactly at chance: no evidence for the map
        p = 1.0
    rank_mean = float(rank[keep].mean()) if keep.any() else float("nan")
    return dict(
        decoys=int(decoys.shape[1]),
        trials=int(keep.sum()),
        decoys_used=float(usable[keep].mean()) if keep.any() else 0.0,
        scans=len(ids),
        rank_mean=rank_mean,
        scan_ranks=[round(float(r), 4) for r in scan_ranks],
        quality_map=float(np.nanmean(claimed[keep])) if keep.any() else float("nan"),
        quality_decoys=float(np.nanmean(decoys[keep])) if keep.any() else float("nan"),
        p_value=p,
        alpha=float(alpha),
        min_rank=float(min_rank),
        confirmed=bool(p < alpha and rank_mean >= min_rank),
    )
