"""GNSS fixes as likelihoods and priors for the estimators.

A fix is a position (x, y) in the world frame (metres, east/north) with a reported 1-sigma
horizontal accuracy per axis; outages are NaN. GNSS gives no heading; its course over ground
(``rslpf.data.drive.course_over_ground``) can serve as a weak heading prior.
"""

from __future__ import annotations

import numpy as np

from .errors import ShapeError

__all__ = ["valid_fix", "gnss_log_likelihood"]


def valid_fix(xy: np.ndarray | None, sigma: float | None) -> bool:
    """True when ``xy`` (2,) and ``sigma`` are finite and sigma is positive."""
    if xy is None or sigma is None:
        return False
    p = np.asarray(xy, dtype=np.float64)
    if p.shape != (2,):
        raise ShapeError(f"GNSS fix: expected shape (2,), got {p.shape}")
    return bool(np.all(np.isfinite(p)) and np.isfinite(sigma) and sigma > 0)


def gnss_log_likelihood(xy: np.ndarray, fix: np.ndarray, sigma: float) -> np.ndarray:
    """log N(xy; fix, sigma^2 I) per m^2 for world points (N, 2): an isotropic Gaussian."""
    p = np.asarray(xy, dtype=np.float64)
    d2 = ((p - np.asarray(fix, dtype=np.float64)[None, :]) ** 2).sum(-1)
    return -0.5 * d2 / sigma**2 - np.log(2.0 * np.pi * sigma**2)
