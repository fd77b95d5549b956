"""The correlation p of RSL-Net: every (dx, dy) shift at once by FFT, softmax, soft-argmax.

Inputs: e_A = e_A(synthetic), in the crop frame (centred on the prior position p_prior), and
e_B = e_B(rotated radar), north-up and centred on the vehicle's true position p_true; both
(B, C, N, N) on the same pixel grid (resolution ``res`` m/px, centre c = (N - 1) / 2).

With d = p_true - p_prior (metres, east/north), the content at radar pixel u sits at crop
pixel u + s with s = (s_row, s_col) = (-d_y / res, d_x / res) (rows run south). So the
surface is the linear (not circular) cross-correlation

    surface[i, j] = sum_{c, u} e_A[c, u + s] * e_B[c, u],   s = (i - m, j - m),

for i, j in 0 .. 2m (S = 2m + 1, m = the search radius in px), and

    d_x = (j - m) * res   (east),     d_y = -(i - m) * res   (north).

The surface is therefore laid out like the crop itself: row i runs south, column j runs
east, and its centre cell (m, m) is d = 0 (the prior). It is computed by FFT on a grid of
side L >= N + m (zero padding), so no shift with |s_row|, |s_col| <= m wraps around: a
circular lag s aliases only with s +- L, which lies outside the support |lag| <= N - 1 of
the linear correlation. With ``zero_mean`` each embedding first loses its spatial mean.
Correlations are divided by |e_A| |e_B| (per sample, over C, H, W)
so they lie in [-1, 1], then by the temperature before a log-softmax over the S x S cells.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import torch
from torch import nn

from ..errors import ShapeError
from .config import NetConfig
from .warp import warp_se2

__all__ = ["Correlation", "CorrelationResult", "correlation_volume", "fast_fft_size", "offset_axes"]


def fast_fft_size(n: int) -> int:
    """The smallest integer >= n whose only prime factors are 2, 3 and 5."""
    m = max(int(n), 1)
    while True:
        r = m
        for p in (2, 3, 5):
            while r % p == 0:
                r //= p
        if r == 1:
            return m
        m += 1


def offset_axes(
    radius_px: int, resolution: float, device: torch.device | None = None
) -> tuple[torch.Tensor, torch.Tensor]:
    """Metric axes of the surface: ``east`` (S,) = (j - m) * res for columns j and
    ``north`` (S,) = -(i - m) * res for rows i, metres."""
    k = torch.arange(-radius_px, radius_px + 1, dtype=torch.float32, device=device) * resolution
    return k, -k


@dataclass
class CorrelationResult:
    """``surface`` (B, S, S) log-probabilities per cell (log_softmax; rows south, columns
    east), ``logits`` (B, S, S) before the softmax, ``offset_soft`` (B, 2) and
    ``offset_argmax`` (B, 2) offsets d = (east, north) in metres, and the axes
    ``offsets_east`` (S,), ``offsets_north`` (S,) in metres."""

    surface: torch.Tensor
    logits: torch.Tensor
    offset_soft: torch.Tensor
    offset_argmax: torch.Tensor
    offsets_east: torch.Tensor
    offsets_north: torch.Tensor


class Correlation(nn.Module):
    """p: (e_A (B, C, N, N) crop frame, e_B (B, C, N, N) radar frame) -> CorrelationResult."""

    def __init__(self, config: NetConfig) -> None:
        super().__init__()
        self.radius_px = config.search_radius_px
        self.resolution = float(config.resolution)
        self.zero_mean = config.correlation.zero_mean
        log_t = torch.tensor(math.log(config.correlation.temperature))
        if config.correlation.learn_temperature:
            self.log_temperature = nn.Parameter(log_t)
        else:
            self.register_buffer("log_temperature", log_t)

    @property
    def temperature(self) -> torch.Tensor:
        return self.log_temperature.exp()

    def correlate(self, emb_a: torch.Tensor, emb_b: torch.Tensor) -> torch.Tensor:
        """Normalised linear cross-correlation (B, S, S) in [-1, 1], indexed as in the
        module docstring."""
        if emb_a.shape != emb_b.shape or emb_a.ndim != 4 or emb_a.shape[-1] != emb_a.shape[-2]:
            raise ShapeError(
                f"Correlation: expected two equal square (B, C, N, N) embeddings, "
                f"got {tuple(emb_a.shape)} and {tuple(emb_b.shape)}"
            )
        n, m = emb_a.shape[-1], self.radius_px
        if m > n - 1:
            raise ShapeError(f"Correlation: search radius {m} px exceeds image size {n} - 1")
        a, b = emb_a.float(), emb_b.float()
        if self.zero_mean:
            a = a - a.mean(dim=(-2, -1), keepdim=True)
            b = b - b.mean(dim=(-2, -1), keepdim=True)
        size = fast_fft_size(n + m)
        fa = torch.fft.rfft2(a, s=(size, size))
        fb = torch.fft.rfft2(b, s=(size, size))
        circ = torch.fft.irfft2((fa * fb.conj()).sum(1), s=(size, size))  # (B, L, L)
        idx = torch.remainder(torch.arange(-m, m + 1, device=a.device), size)
        corr = circ.index_select(-2, idx).index_select(-1, idx)
        norm = a.flatten(1).norm(dim=1) * b.flatten(1).norm(dim=1)
        return corr / norm.clamp_min(1e-12)[:, None, None]

    def forward(self, emb_a: torch.Tensor, emb_b: torch.Tensor) -> CorrelationResult:
        """Surface, soft-argmax and argmax offsets of e_B's content relative to e_A's centre."""
        return self.result(self.correlate(emb_a, emb_b) / self.temperature)

    def result(self, logits: torch.Tensor) -> CorrelationResult:
        """Surface, soft-argmax and argmax offsets from logits (B, S, S) (correlation over
        temperature, indexed as in the module docstring)."""
        b, s, _ = logits.shape
        surface = torch.log_softmax(logits.reshape(b, -1), dim=1).reshape(b, s, s)
        east, north = offset_axes(self.radius_px, self.resolution, logits.device)
        prob = surface.exp()
        soft = torch.stack([(prob.sum(1) * east).sum(1), (prob.sum(2) * north).sum(1)], -1)
        flat = logits.reshape(b, -1).argmax(dim=1)
        hard = torch.stack([east[flat % s], north[flat // s]], -1)
        return CorrelationResult(surface, logits, soft, hard, east, north)


def correlation_volume(
    correlation: Correlation, emb_a: torch.Tensor, emb_b: torch.Tensor, deltas: torch.Tensor
) -> torch.Tensor:
    """Logits (B, K, S, S) over (heading offset, d_y, d_x): ``emb_b`` (B, C, N, N), north-up for
    the prior heading, rotated counter-clockwise by each of ``deltas`` (B, K) radians and
    correlated with ``emb_a`` (crop pose); cell (k, i, j) is delta_k and the offset of
    ``rslpf.net.correlation`` (row i south, column j east), divided by the temperature."""
    b, k = deltas.shape
    rotated = warp_se2(emb_b.repeat_interleave(k, 0), deltas.reshape(-1).to(emb_b.dtype))
    corr = correlation.correlate(emb_a.repeat_interleave(k, 0), rotated)
    return (corr / correlation.temperature).reshape(b, k, *corr.shape[-2:])
