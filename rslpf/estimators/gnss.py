"""GNSS fixes as likelihoods and priors for the estimators.

A fix is a position (x, y) in the world frame (metres, east/north) with a reported 1-sigma
horizontal accuracy per axis; outages are NaN. GNSS gives no heading; its course over ground
(``rslpf.data.drive.course_over_ground``) can serve as a weak heading prior.
"""

from __future__ import annotations

import numpy as np

from ..errors import ShapeError

__all__ = ["valid_fix", "gnss_log_likelihood"]


def valid_fix(xy: np.ndarray | None, sigma: float | None) -> bool:
    """True when ``xy`` (2,) and ``sigma`` are finite and sigma is positive."""
    if xy is None or sigma is None:
        return False
    p = np.asarray(xy, dtype=np.float64)
    if p.shape != (2,):
        raise ShapeError(f"GNSS fix: expected shape (2,), got {p.shape}")
    return bool(np.all(np.isfinite(p)) and np.isfinite(sigma) and sigma > 0)


def gnss_log_likelihood(
    xy: np.ndarray, fix: np.ndarray, sigma: float, outlier_weight: float = 0.0, outlier_scale: float = 10.0
) -> np.ndarray:
    """log p(fix | xy) per m^2 for world points (N, 2): an isotropic Gaussian of ``sigma``,
    mixed with weight ``outlier_weight`` with one ``outlier_scale`` times wider (multipath
    fixes many sigmas off then barely pull the estimate)."""
    p = np.asarray(xy, dtype=np.float64)
    d2 = ((p - np.asarray(fix, dtype=np.float64)[None, :]) ** 2).sum(-1)
    core = -0.5 * d2 / sigma**2 - np.log(2.0 * np.pi * sigma**2)
    if outlier_weight <= 0:
        return core
    wide = outlier_scale * sigma
    tail = -0.5 * d2 / wide**2 - np.log(2.0 * np.pi * wide**2)
    return np.logaddexp(np.log1p(-outlier_weight) + core, np.log(outlier_weight) + tail)
