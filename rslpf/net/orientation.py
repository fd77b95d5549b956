"""Heading from edge orientations: the radar's wall directions against the map's.

A radar sees walls, fences and kerbs as line segments; a map shows the same structure as
building outlines and road edges. Rotating an image by psi turns every gradient orientation by
psi, so the heading that best aligns the two images' histograms of gradient orientation (mod
pi, weighted by gradient magnitude) is an estimate of the radar's heading that needs no
training, and so does not overfit the training worlds the way the rotation selector h does
(``docs/results.md``, "Heading modes"). It is blind to a rotation by a multiple of the
street grid's period (pi / 2 in a grid city), far beyond the search range (+-22.5 deg).

``orientation_scores`` gives, for every candidate heading, the correlation (in [-1, 1]) of the
radar's histogram turned by that heading with the crop's; ``rslpf.net.rescore`` uses it in
place of h's logits in the ``orient`` heading modes. Angles are in the image's x-right, y-up
convention; headings are radians, counter-clockwise from east, like the rest of the package.
"""

from __future__ import annotations

import math

import torch
import torch.nn.functional as F

from ..errors import ShapeError
from ..geometry import wrap_angle
from .rotation import RotationResult
from .warp import rotate_north_up_many

__all__ = [
    "ORIENTATION_BINS",
    "ORIENTATION_LOGIT_SCALE",
    "orientation_histogram",
    "orientation_scores",
    "orientation_rotation",
]

ORIENTATION_BINS = 180  # 1 deg bins over [0, pi)
_BLUR_SIGMA_PX = 1.0  # against speckle, before the gradients
_SMOOTH_SIGMA_BINS = 1.5  # of the histogram, circularly
_MIN_GRADIENT = 1e-4  # gradient magnitude, images in [0, 1]: a step of one uint8 level makes about 0.4 / 255


def _gaussian_kernel(sigma: float, radius: int, device: torch.device, dtype: torch.dtype) -> torch.Tensor:
    x = torch.arange(-radius, radius + 1, device=device, dtype=dtype)
    k = torch.exp(-0.5 * (x / sigma) ** 2)
    return k / k.sum()


def _gradient_kernels(device: torch.device, dtype: torch.dtype) -> torch.Tensor:
    """(2, 1, 7, 7): d/dx (columns right) and d/dy (y up: rows run down) of a Gaussian of
    _BLUR_SIGMA_PX, for a cross-correlation (``F.conv2d``)."""
    g = _gaussian_kernel(_BLUR_SIGMA_PX, 3, device, dtype)
    x = torch.arange(-3, 4, device=device, dtype=dtype)
    dg = -x / _BLUR_SIGMA_PX**2 * g  # derivative of the Gaussian along +x
    d_dx = g[:, None] * dg[None, :]
    d_dy_down = dg[:, None] * g[None, :]
    return torch.stack([d_dx, -d_dy_down])[:, None]


def orientation_histogram(images: torch.Tensor) -> torch.Tensor:
    """Histograms (B, ORIENTATION_BINS) of gradient orientation mod pi of images (B, C, N, N),
    magnitude-weighted, one per channel, each smoothed, centred and scaled to unit norm, then
    summed over channels and scaled to unit norm again (a channel counts by its shape, not its
    contrast)."""
    if images.ndim != 4:
        raise ShapeError(f"orientation_histogram: expected images (B, C, N, N), got {tuple(images.shape)}")
    b, c, h, w = images.shape
    x = images.reshape(b * c, 1, h, w).float()
    # derivatives of a Gaussian (blur against speckle, then the gradient) in one valid
    # convolution: no padding, so that the image's border makes no edges of its own
    grad = F.conv2d(x, _gradient_kernels(x.device, x.dtype))
    gx, gy = grad[:, 0], grad[:, 1]
    weight = torch.hypot(gx, gy).flatten(1)
    weight = torch.where(weight > _MIN_GRADIENT, weight, torch.zeros_like(weight))  # not rounding noise
    angle = torch.remainder(torch.atan2(gy, gx), math.pi).flatten(1)
    position = angle / math.pi * ORIENTATION_BINS
    lower = torch.floor(position)
    frac = position - lower
    lower = lower.long() % ORIENTATION_BINS
    hist = torch.zeros(b * c, ORIENTATION_BINS, device=x.device, dtype=x.dtype)
    hist.scatter_add_(1, lower, weight * (1 - frac))
    hist.scatter_add_(1, (lower + 1) % ORIENTATION_BINS, weight * frac)
    radius = int(math.ceil(4 * _SMOOTH_SIGMA_BINS))
    k = _gaussian_kernel(_SMOOTH_SIGMA_BINS, radius, x.device, x.dtype)
    hist = F.conv1d(F.pad(hist[:, None], (radius, radius), mode="circular"), k.view(1, 1, -1))[:, 0]
    hist = hist - hist.mean(1, keepdim=True)
    hist = hist / hist.norm(dim=1, keepdim=True).clamp_min(1e-12)
    hist = hist.reshape(b, c, ORIENTATION_BINS).sum(1)
    return hist / hist.norm(dim=1, keepdim=True).clamp_min(1e-12)


def orientation_scores(radar: torch.Tensor, satellite: torch.Tensor, headings: torch.Tensor) -> torch.Tensor:
    """Orientation agreement (B, K) in [-1, 1] of a forward-up radar image (B, 1, N, N) turned
    north-up by each heading (B, K) radians with the north-up crop (B, C, N, N)."""
    if radar.ndim != 4 or radar.shape[1] != 1 or satellite.ndim != 4 or headings.ndim != 2:
        raise ShapeError(
            "orientation_scores: expected radar (B, 1, N, N), satellite (B, C, N, N), headings (B, K); got "
            f"{tuple(radar.shape)}, {tuple(satellite.shape)}, {tuple(headings.shape)}"
        )
    if not radar.shape[0] == satellite.shape[0] == headings.shape[0]:
        raise ShapeError(
            f"orientation_scores: batch sizes {radar.shape[0]}, {satellite.shape[0]}, {headings.shape[0]} differ"
        )
    h_radar, h_map = orientation_histogram(radar), orientation_histogram(satellite)
    # c(s) = sum_phi h_radar(phi - s) h_map(phi) for every whole-bin shift s (circular correlation)
    corr = torch.fft.irfft(torch.conj(torch.fft.rfft(h_radar)) * torch.fft.rfft(h_map), n=ORIENTATION_BINS)
    # turning the radar north-up rotates it counter-clockwise by heading - pi/2
    shift = torch.remainder((headings.to(corr.dtype) - math.pi / 2) / math.pi * ORIENTATION_BINS, ORIENTATION_BINS)
    lower = torch.floor(shift)
    frac = shift - lower
    lower = lower.long() % ORIENTATION_BINS
    return corr.gather(1, lower) * (1 - frac) + corr.gather(1, (lower + 1) % ORIENTATION_BINS) * frac


#: Orientation agreement -> heading logit. Only the order of the scores picks candidates; the
#: scale shapes alpha where the mode keeps it (no +volume), and the sensor's calibrated heading
#: temperature rescales it again.
ORIENTATION_LOGIT_SCALE = 30.0


def orientation_rotation(
    radar: torch.Tensor, satellite: torch.Tensor, headings: torch.Tensor, deltas: torch.Tensor
) -> RotationResult:
    """What the rotation selector returns (``rslpf.net.rotation.RotationResult``), from the edge
    orientations instead of h: logits = ORIENTATION_LOGIT_SCALE x ``orientation_scores`` over
    ``headings`` (B, K) (= prior + ``deltas`` (B, K)), and the radar turned north-up exactly by
    the best heading (no soft mixing)."""
    logits = ORIENTATION_LOGIT_SCALE * orientation_scores(radar, satellite, headings).to(radar.dtype)
    index = logits.argmax(1)
    heading = headings.gather(1, index[:, None])
    rotated = rotate_north_up_many(radar, heading)[:, 0]
    return RotationResult(
        alpha=torch.softmax(logits, 1),
        logits=logits,
        deltas=deltas,
        headings=wrap_angle(headings),
        rotated=rotated,
        heading=wrap_angle(heading[:, 0]),
        index=index,
    )
