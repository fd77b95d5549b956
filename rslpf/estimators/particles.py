"""Particle-set utilities: resampling, log-sum-exp, and Augmented MCL's likelihood averages.

Weights are normalised probabilities (N,) or log-weights; randomness comes from an explicit
``np.random.Generator``.
"""

from __future__ import annotations

import numpy as np

from ..errors import ConfigError

__all__ = ["RESAMPLERS", "logsumexp", "resample_indices", "LikelihoodAverages"]

RESAMPLERS = ("systematic", "stratified", "multinomial")


def logsumexp(a: np.ndarray) -> float:
    """log(sum(exp(a))) of a finite 1-D array (scipy's costs ~60 us of overhead here)."""
    top = float(a.max())
    return top + float(np.log(np.exp(a - top).sum()))


def resample_indices(weights: np.ndarray, method: str, rng: np.random.Generator, n: int | None = None) -> np.ndarray:
    """Indices (n,) drawn from normalised ``weights`` (N,): systematic (one uniform offset),
    stratified (one uniform per stratum) or multinomial."""
    count = weights.size if n is None else n
    if method == "multinomial":
        return rng.choice(weights.size, size=count, p=weights)
    if method == "systematic":
        u = (rng.random() + np.arange(count)) / count
    elif method == "stratified":
        u = (rng.random(count) + np.arange(count)) / count
    else:
        raise ConfigError(f"unknown resampler {method!r}; use one of {RESAMPLERS}")
    cdf = np.cumsum(weights)
    cdf[-1] = 1.0
    return np.minimum(np.searchsorted(cdf, u, side="right"), weights.size - 1)


class LikelihoodAverages:
    """Augmented MCL's short- and long-term averages (w_fast, w_slow) of a likelihood,
    kept as logarithms (the likelihoods span hundreds of orders of magnitude)."""

    def __init__(self, alpha_slow: float, alpha_fast: float) -> None:
        self.alpha_slow, self.alpha_fast = alpha_slow, alpha_fast
        self.log_slow: float | None = None
        self.log_fast: float | None = None

    def add(self, log_value: float) -> None:
        """Fold in one update's (log) mean likelihood."""
        if self.log_slow is None or self.log_fast is None:
            self.log_slow = self.log_fast = log_value
            return
        a_s, a_f = self.alpha_slow, self.alpha_fast
        self.log_slow = float(np.logaddexp(np.log1p(-a_s) + self.log_slow, np.log(a_s) + log_value))
        self.log_fast = float(np.logaddexp(np.log1p(-a_f) + self.log_fast, np.log(a_f) + log_value))

    @property
    def ratio(self) -> float:
        """w_fast / w_slow (1 before any update)."""
        if self.log_slow is None or self.log_fast is None:
            return 1.0
        return float(np.exp(self.log_fast - self.log_slow))

    def restart_fast(self) -> None:
        """Set w_fast to w_slow (after injecting particles: judge them afresh)."""
        self.log_fast = self.log_slow
