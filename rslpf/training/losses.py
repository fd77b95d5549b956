"""The losses of RSL-Net's three training stages, and the heading subsampling they share."""

from __future__ import annotations

import torch
import torch.nn.functional as F
from torch import nn

from ..geometry import wrap_angle
from ..net.rslnet import RSLNet

__all__ = ["StageLoss", "subsample_deltas"]


def subsample_deltas(
    true_delta: torch.Tensor, grid: torch.Tensor, k: int, gen: torch.Generator, neighbours: int = 2
) -> torch.Tensor:
    """(B, k) heading offsets from ``grid`` for training, sorted: the bin nearest each
    sample's true offset, up to ``neighbours`` bins on each side of it (the near misses h must
    learn to reject: with random bins alone it rarely sees them) and random others. The
    softmax over a subset still teaches h to score the true heading highest, at a fraction of
    the cost."""
    b, n = true_delta.shape[0], grid.numel()
    k = min(k, n)
    nearest = torch.argmin((grid[None, :] - true_delta[:, None]).abs(), dim=1)
    scores = torch.rand(b, n, generator=gen)
    near = (torch.arange(n)[None, :] - nearest[:, None]).abs()
    scores[near <= neighbours] = -0.5 - scores[near <= neighbours]  # neighbours next
    scores[torch.arange(b), nearest] = -2.0  # always chosen
    idx = torch.sort(torch.argsort(scores, dim=1)[:, :k], dim=1).values
    return grid[idx]


class StageLoss(nn.Module):
    """The loss of one training stage as a module, so that DDP can wrap it (its gradient
    hooks fire on what ``forward`` touches)."""

    def __init__(
        self, model: RSLNet, train_headings: int, gen: torch.Generator, rotation_nll_weight: float = 0.0
    ) -> None:
        super().__init__()
        self.model = model
        self.train_headings = train_headings
        self.gen = gen
        self.rotation_nll_weight = rotation_nll_weight

    def forward(self, stage: str, b: dict) -> torch.Tensor:
        m = self.model
        if stage == "generator":
            return F.l1_loss(m.generator(b["target_rotated"], b["satellite"]), b["target_shifted"])
        true_delta = wrap_angle(b["true_heading"] - b["prior_heading"])
        grid = m.rotation.default_deltas.cpu()
        deltas = subsample_deltas(true_delta.cpu(), grid, self.train_headings, self.gen).to(b["radar"].device)
        if stage == "rotation":
            rot = m.rotation(b["radar"], b["satellite"], b["prior_heading"], deltas)
            loss = F.l1_loss(rot.rotated, b["target_rotated"])
            if self.rotation_nll_weight > 0:
                true_bin = torch.argmin((deltas - true_delta.to(deltas.device)[:, None]).abs(), dim=1)
                loss = loss + self.rotation_nll_weight * F.cross_entropy(rot.logits, true_bin)
            return loss
        out = m(b["radar"], b["satellite"], b["prior_heading"], deltas)
        return F.l1_loss(out.offset_soft, b["offset"])
