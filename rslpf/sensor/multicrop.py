"""One scan measured against several crops of the map, and the measurements combined.

RSL-Net's surface depends on where its map crop is centred: the crop decides which part of the
map the network sees and where the search space's edges lie. A true likelihood of the scan would
not depend on it. Measuring the scan against K crops centred at the prior position plus fixed
offsets, and combining their surfaces on the first crop's grid (each cell from the crops that
cover it), averages that dependence out: a test-time augmentation in translation, K network
passes per localisation. The heading grid is the prior heading's for every crop, so the rotation
probabilities combine cell by cell.

Rules: ``mean`` (the crops' densities averaged: a mixture) and ``product`` (their log-densities
averaged: a geometric mean, which keeps only what every crop agrees on), each renormalised.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
from scipy.special import logsumexp

from ..errors import ConfigError, ShapeError
from ..geometry import ring_offsets
from ..maps.raster import MapRaster
from ..radar.scan import CartesianImage, RadarScan
from .measurement import Measurement

__all__ = ["RULES", "crop_offsets", "combine_crops", "measure_crops", "measure_multicrop"]

RULES = ("mean", "product")


def crop_offsets(count: int, spacing_m: float) -> np.ndarray:
    """(count, 2) crop-centre offsets (m, east/north) from the prior: the prior itself first, then
    ``count - 1`` points evenly on a circle of radius ``spacing_m``, the first one east."""
    if count < 1 or not spacing_m > 0 or not np.isfinite(spacing_m):
        raise ConfigError(f"crop_offsets: need count >= 1 and a finite spacing > 0, got {count}, {spacing_m}")
    return np.vstack([np.zeros((1, 2)), ring_offsets(count - 1, spacing_m)])


def combine_crops(measurements: Sequence[Measurement], rule: str = "mean") -> Measurement:
    """One measurement on the grid of ``measurements[0]`` (its prior pose, search space and
    floor) from measurements of the same scan against crops centred elsewhere (same heading
    grid): each cell combines the crops that cover it by ``rule`` (``RULES``)."""
    if rule not in RULES:
        raise ConfigError(f"combine_crops: unknown rule {rule!r}; known: {', '.join(RULES)}")
    if not measurements:
        raise ShapeError("combine_crops: no measurements")
    ref = measurements[0]
    for m in measurements[1:]:
        if m.headings.shape != ref.headings.shape or not np.allclose(m.headings, ref.headings, atol=1e-9):
            raise ShapeError("combine_crops: the measurements' heading grids differ (priors of different headings)")
    gx, gy = np.meshgrid(ref.grid_x + ref.prior_pose[0], ref.grid_y + ref.prior_pose[1])
    cells = np.stack([gx, gy], axis=-1)
    resampled = [np.where(inside, val, -np.inf) for val, inside in (m.log_surface_at(cells) for m in measurements[1:])]
    stack = np.stack([ref.log_surface, *resampled])
    covered = np.isfinite(stack)
    count = covered.sum(0)
    if rule == "mean":
        combined = logsumexp(np.where(covered, stack, -np.inf), axis=0) - np.log(count)
    else:
        combined = np.where(covered, stack, 0.0).sum(0) / count
    combined = combined - logsumexp(combined) - np.log(ref.cell_area)
    probs = np.stack([m.rotation_probs for m in measurements])
    if rule == "mean":
        heading = probs.mean(0)
    else:
        heading = np.exp(np.log(np.maximum(probs, 1e-300)).mean(0))
    extras = {**ref.extras, "crops": len(measurements), "crop_rule": rule}
    return Measurement(
        ref.prior_pose.copy(),
        ref.grid_x.copy(),
        ref.grid_y.copy(),
        combined,
        ref.headings.copy(),
        heading / heading.sum(),
        ref.floor,
        extras,
    )


def measure_crops(
    sensor,
    radars: Sequence[RadarScan | CartesianImage],
    satellite_map: MapRaster,
    prior_poses: np.ndarray,
    offsets_m: np.ndarray,
    velocities: Sequence[np.ndarray | None] | None = None,
) -> list[list[Measurement]]:
    """``sensor.measure_batch`` of each radar against the crops at its prior plus each of
    ``offsets_m`` (K, 2) (m, east/north; the first usually (0, 0)), in one batch: per radar, its
    K measurements in the order of the offsets. The radar image is made once per radar."""
    offsets = np.asarray(offsets_m, np.float64)
    if offsets.ndim != 2 or offsets.shape[1] != 2 or offsets.shape[0] < 1:
        raise ShapeError(f"measure_multicrop: offsets_m must be (K, 2) with K >= 1, got {offsets.shape}")
    priors = np.asarray(prior_poses, np.float64)
    vels = [None] * len(radars) if velocities is None else list(velocities)
    res = sensor.config.resolution
    images = [CartesianImage(sensor.radar_image(r, v), res) for r, v in zip(radars, vels, strict=True)]
    k = offsets.shape[0]
    shifted = np.repeat(priors, k, axis=0)
    shifted[:, :2] += np.tile(offsets, (len(images), 1))
    meas = sensor.measure_batch([img for img in images for _ in range(k)], satellite_map, shifted)
    return [meas[i * k : (i + 1) * k] for i in range(len(images))]


def measure_multicrop(
    sensor,
    radars: Sequence[RadarScan | CartesianImage],
    satellite_map: MapRaster,
    prior_poses: np.ndarray,
    offsets_m: np.ndarray,
    velocities: Sequence[np.ndarray | None] | None = None,
    rule: str = "mean",
) -> list[Measurement]:
    """``measure_crops``, each radar's measurements combined by ``combine_crops`` on the first
    crop's grid: one measurement per radar, K network passes each."""
    groups = measure_crops(sensor, radars, satellite_map, prior_poses, offsets_m, velocities)
    return [combine_crops(group, rule) for group in groups]
