"""RSL-Net assembled: h (rotation selector), g (generator), e_A, e_B (U-Nets), p (correlation).

    rotated   = h({I_R rotated north-up for theta0 + delta_k}, I_S)   (alpha-weighted sum)
    synthetic = g(rotated, I_S)                                        (crop pose)
    surface   = p(e_A(synthetic), e_B(rotated))                        (offsets d of the vehicle)

``heading_mode`` (``rslpf.net.rescore.HeadingMode``) changes how the heading is picked: with
``top3`` h only proposes and its 3 best headings are re-scored by the correlation, the output
being the best candidate's; ``+volume`` then rotates that pass's e_B over the whole heading grid
and takes the heading of greatest evidence.

Inputs: the forward-up Cartesian radar image (B, 1, N, N) and the north-up satellite crop
(B, C, N, N), both at the config's size and resolution, and the prior heading theta0 (B,).
The surface is over d = p_true - p_prior (metres, east/north); its index map is in
``rslpf.net.correlation``. No device is hard-coded: move the module with ``.to(device)``.

On CPU, ``net.to(memory_format=torch.channels_last)`` with channels-last inputs made g and
the U-Nets ~15-20% faster (the whole pass ~5%) in benchmarks/speed_net.py; outputs agree to
1e-4. Per-stage timings of the shipped configs are in the config module's docstring.
"""

from __future__ import annotations

from dataclasses import dataclass, replace

import torch
from torch import nn

from ..errors import ShapeError
from .config import NetConfig
from .correlation import Correlation, correlation_volume
from .generator import Generator
from .layers import count_parameters
from .orientation import orientation_rotation
from .rescore import HeadingMode, candidate_inputs, heading_candidates, relative_headings, rescored_logits
from .rotation import RotationResult, RotationSelector
from .unet import UNet
from .warp import warp_se2

__all__ = ["RSLNet", "RSLNetOutput"]


@dataclass
class RSLNetOutput:
    """One forward pass. Angles in radians, offsets in metres (east, north).

    alpha (B, K) heading probabilities; deltas (B, K) heading offsets from the prior;
    headings (B, K) = wrap(theta0 + delta); heading (B,) the argmax heading; rotated
    (B, 1, N, N) the soft-selected north-up radar image; synthetic (B, 1, N, N) g's output
    in the crop's pose; emb_a, emb_b (B, C_e, N, N); surface (B, S, S) log-probabilities per
    cell (rows south, columns east; cell area resolution**2 m^2); offset_soft (B, 2)
    soft-argmax and offset_argmax (B, 2) argmax of d; offsets_east (S,) and offsets_north
    (S,) the surface's metric axes; resolution m/px. With heading re-scoring, alpha is the softmax
    of ``rslpf.net.rescore.rescored_logits``, ``candidates`` (B, k) are their
    grid indices and ``candidate_evidence`` (B, k) their log-evidence; otherwise both None.
    With the embedding volume, alpha is the softmax of ``heading_evidence`` (B, K), each
    heading's log-partition in the volume; rotated and emb_b are the pass's, turned to
    ``heading``; emb_a and synthetic stay the pass's.
    """

    alpha: torch.Tensor
    deltas: torch.Tensor
    headings: torch.Tensor
    heading: torch.Tensor
    rotated: torch.Tensor
    synthetic: torch.Tensor
    emb_a: torch.Tensor
    emb_b: torch.Tensor
    surface: torch.Tensor
    offset_soft: torch.Tensor
    offset_argmax: torch.Tensor
    offsets_east: torch.Tensor
    offsets_north: torch.Tensor
    resolution: float
    candidates: torch.Tensor | None = None
    candidate_evidence: torch.Tensor | None = None
    heading_evidence: torch.Tensor | None = None


class RSLNet(nn.Module):
    """The full network; ``forward(radar, satellite, prior_heading, deltas=None)``."""

    def __init__(self, config: NetConfig) -> None:
        super().__init__()
        self.config = config
        self.rotation = RotationSelector(config)
        self.generator = Generator(config)
        self.embed_a = UNet(config, in_channels=1)
        self.embed_b = UNet(config, in_channels=1)
        self.correlation = Correlation(config)

    def _check(self, radar: torch.Tensor, satellite: torch.Tensor) -> None:
        n, c = self.config.image_size, self.config.satellite_channels
        b = radar.shape[0] if radar.ndim == 4 else -1
        if radar.shape != (b, 1, n, n) or satellite.shape != (b, c, n, n):
            raise ShapeError(
                f"RSLNet ({self.config.name}): expected radar (B, 1, {n}, {n}) and satellite "
                f"(B, {c}, {n}, {n}), got {tuple(radar.shape)} and {tuple(satellite.shape)}"
            )

    def forward(
        self,
        radar: torch.Tensor,
        satellite: torch.Tensor,
        prior_heading: torch.Tensor,
        deltas: torch.Tensor | None = None,
        heading_mode: HeadingMode | str = "argmax",
    ) -> RSLNetOutput:
        """Localise: radar (B, 1, N, N) forward up, satellite (B, C, N, N) north-up,
        prior_heading (B,) radians; ``deltas`` (K,) or (B, K) overrides the heading grid
        (e.g. a subsampled set during training). ``heading_mode`` (a ``HeadingMode`` or its
        key: ``argmax``, ``top3``, ``top3+volume``, ...) picks how the heading is chosen."""
        self._check(radar, satellite)
        mode = HeadingMode.parse(heading_mode)
        if mode.proposer == "orientation":
            rot = self._orientation(radar, satellite, prior_heading, deltas)
        else:
            rot = self.rotation(radar, satellite, prior_heading, deltas)
        if mode.candidates >= 2:
            out = self._rescored(rot, radar, satellite, mode.candidates, mode.spacing)
        else:
            out = self._single(rot, satellite)
        return self._volume_refined(out, mode.volume_window) if mode.volume else out

    def _orientation(
        self, radar: torch.Tensor, satellite: torch.Tensor, prior_heading: torch.Tensor, deltas: torch.Tensor | None
    ) -> RotationResult:
        """The headings proposed by the edge orientations (``rslpf.net.orientation``), on h's
        grid, in the form h gives them: h itself does not run."""
        d, headings = self.rotation.grid(radar, prior_heading, deltas)
        return orientation_rotation(radar, satellite, headings, d)

    def _single(self, rot: RotationResult, satellite: torch.Tensor) -> RSLNetOutput:
        """The paper's pass: g, e_A, e_B and p on the alpha-weighted north-up radar."""
        synthetic = self.generator(rot.rotated, satellite)
        emb_a = self.embed_a(synthetic)
        emb_b = self.embed_b(rot.rotated)
        corr = self.correlation(emb_a, emb_b)
        return RSLNetOutput(
            alpha=rot.alpha,
            deltas=rot.deltas,
            headings=rot.headings,
            heading=rot.heading,
            rotated=rot.rotated,
            synthetic=synthetic,
            emb_a=emb_a,
            emb_b=emb_b,
            surface=corr.surface,
            offset_soft=corr.offset_soft,
            offset_argmax=corr.offset_argmax,
            offsets_east=corr.offsets_east,
            offsets_north=corr.offsets_north,
            resolution=float(self.config.resolution),
        )

    def _rescored(
        self, rot: RotationResult, radar: torch.Tensor, satellite: torch.Tensor, k: int, spacing: int
    ) -> RSLNetOutput:
        """g, e_A, e_B and p on each of h's k candidate headings; the best evidence wins."""
        b, k = radar.shape[0], min(k, rot.logits.shape[1])
        candidates = heading_candidates(rot.logits, k, spacing)
        rotated, sat = candidate_inputs(rot, radar, satellite, candidates)
        synthetic = self.generator(rotated, sat)
        emb_a, emb_b = self.embed_a(synthetic), self.embed_b(rotated)
        corr = self.correlation(emb_a, emb_b)
        evidence = torch.logsumexp(corr.logits.flatten(1), 1).reshape(b, k)
        best = evidence.argmax(1)
        pick = best + k * torch.arange(b, device=best.device)
        alpha = torch.softmax(rescored_logits(rot.logits, candidates, evidence, spacing), 1)
        return RSLNetOutput(
            alpha=alpha,
            deltas=rot.deltas,
            headings=rot.headings,
            heading=rot.headings.gather(1, candidates.gather(1, best[:, None])).squeeze(1),
            rotated=rotated[pick],
            synthetic=synthetic[pick],
            emb_a=emb_a[pick],
            emb_b=emb_b[pick],
            surface=corr.surface[pick],
            offset_soft=corr.offset_soft[pick],
            offset_argmax=corr.offset_argmax[pick],
            offsets_east=corr.offsets_east,
            offsets_north=corr.offsets_north,
            resolution=float(self.config.resolution),
            candidates=candidates,
            candidate_evidence=evidence,
        )

    def _volume_refined(self, out: RSLNetOutput, window: int = 0) -> RSLNetOutput:
        """The pass's e_B rotated to every grid heading (``window`` > 0: to the 2 window + 1
        around the pass's heading) and correlated with its e_A: the heading of greatest
        log-partition wins, alpha becomes the softmax of the log-partitions. A heading outside
        the window, where the volume was not searched, takes the window's lowest log-partition:
        no better than the worst heading looked at."""
        b, k = out.headings.shape
        rows = torch.arange(b, device=out.headings.device)
        rel = relative_headings(out.headings, out.heading)  # (B, K) turn from the pass's heading
        if not window or 2 * window + 1 >= k:
            logits = correlation_volume(self.correlation, out.emb_a, out.emb_b, rel)  # (B, K, S, S)
            evidence = torch.logsumexp(logits.flatten(2), 2)
            best = evidence.argmax(1)
            best_logits = logits[rows, best]
        else:
            centre = rel.abs().argmin(1)  # the pass's own heading
            start = (centre - window).clamp(0, k - (2 * window + 1))
            inside = start[:, None] + torch.arange(2 * window + 1, device=start.device)[None]  # (B, W')
            part = correlation_volume(self.correlation, out.emb_a, out.emb_b, rel.gather(1, inside))
            near = torch.logsumexp(part.flatten(2), 2)  # (B, W')
            evidence = near.min(1, keepdim=True).values.expand(b, k).scatter(1, inside, near)
            best_inside = near.argmax(1)
            best = inside.gather(1, best_inside[:, None])[:, 0]
            best_logits = part[rows, best_inside]
        corr = self.correlation.result(best_logits)
        turn = rel[rows, best]
        return replace(
            out,
            alpha=torch.softmax(evidence, 1),
            heading=out.headings[rows, best],
            rotated=warp_se2(out.rotated, turn.to(out.rotated.dtype)),
            emb_b=warp_se2(out.emb_b, turn.to(out.emb_b.dtype)),
            surface=corr.surface,
            offset_soft=corr.offset_soft,
            offset_argmax=corr.offset_argmax,
            heading_evidence=evidence,
        )

    def parameter_counts(self) -> dict[str, int]:
        """Trainable parameters per module and in total."""
        counts = {
            "rotation_selector": count_parameters(self.rotation),
            "generator": count_parameters(self.generator),
            "embed_a": count_parameters(self.embed_a),
            "embed_b": count_parameters(self.embed_b),
            "correlation": count_parameters(self.correlation),
        }
        counts["total"] = sum(counts.values())
        return counts
