"""Heading re-scoring: h proposes, the correlation decides.

The paper takes the heading of h's largest alpha. Here h's few best headings become
candidates, the radar is rotated north-up by each candidate exactly (no soft mixing) and
passed through g, e_A, e_B and p, and each candidate's evidence is the log-partition of its
correlation logits, log sum_d exp(logit(theta_c, d)): the marginal likelihood of that heading
under the network's own (theta, d) volume restricted to the candidates. The estimate is the
candidate of greatest evidence and the surface is that candidate's.

alpha is rebuilt to match (``rescored_logits``): each candidate's logit becomes its evidence
and the headings around it keep h's logit differences to it, so the argmax of the new alpha
is the chosen candidate and estimators that use alpha as the rotation likelihood see the
correlation's verdict, shaped locally by h.

Candidates are chosen greedily (non-maximum suppression on h's logits): the best heading,
then the best at least ``spacing`` grid steps from those chosen, and so on, so that k
candidates cover k distinct hypotheses rather than one peak's shoulders. Cost: k passes of
g, e_A, e_B and p instead of one.
"""

from __future__ import annotations

import torch

from ..errors import ConfigError
from .rotation import RotationResult
from .warp import rotate_north_up_many

__all__ = ["heading_candidates", "candidate_inputs", "rescored_logits", "DEFAULT_HEADING_CANDIDATES"]

# h's 3 best headings, 3 grid steps apart: chosen on the validation worlds, within the CPU
# config's time budget (README, "Heading re-scoring"); what rslpf.export ships by default.
DEFAULT_HEADING_CANDIDATES = 3


def heading_candidates(logits: torch.Tensor, k: int, spacing: int = 3) -> torch.Tensor:
    """Grid indices (B, k) of k headings by greedy non-maximum suppression on ``logits`` (B, K):
    each next index is the best at least ``spacing`` steps from all chosen so far (the best
    not yet chosen, if none is that far). Ordered by decreasing logit among the picks."""
    if logits.ndim != 2:
        raise ConfigError(f"heading_candidates: expected logits (B, K), got {tuple(logits.shape)}")
    b, n = logits.shape
    if not 1 <= k <= n or spacing < 1:
        raise ConfigError(f"heading_candidates: need 1 <= k <= {n} headings and spacing >= 1, got k={k}, "
                          f"spacing={spacing}")
    position = torch.arange(n, device=logits.device)
    free = logits.clone()  # -inf where suppressed
    untaken = logits.clone()  # -inf where chosen
    picks = []
    for _ in range(k):
        exhausted = torch.isinf(free).all(1, keepdim=True)
        idx = torch.where(exhausted, untaken, free).argmax(1)
        picks.append(idx)
        near = (position[None] - idx[:, None]).abs() < spacing
        free = free.masked_fill(near, float("-inf"))
        untaken = untaken.scatter(1, idx[:, None], float("-inf"))
    return torch.stack(picks, 1)


def candidate_inputs(
    rot: RotationResult, radar: torch.Tensor, satellite: torch.Tensor, candidates: torch.Tensor
) -> tuple[torch.Tensor, torch.Tensor]:
    """The radar (B, 1, N, N) rotated north-up by each candidate heading and the crop repeated
    alongside: (B * k, 1, N, N) and (B * k, C, N, N), candidate-major within each sample."""
    headings = rot.headings.gather(1, candidates)
    rotated = rotate_north_up_many(radar, headings).flatten(0, 1)
    return rotated, satellite.repeat_interleave(candidates.shape[1], 0)


def rescored_logits(
    logits: torch.Tensor, candidates: torch.Tensor, evidence: torch.Tensor, spacing: int = 3
) -> torch.Tensor:
    """Heading logits (B, K) after re-scoring: the correlation sets each candidate's level,
    h the shape around it.

    Every heading j is referred to a candidate r(j): the first chosen within ``spacing`` steps
    (the one whose suppression window holds j), else h's best. Its new logit is
    evidence[r(j)] + logits[j] - logits[r(j)]. A candidate's logit is thus its evidence, and
    no heading outscores its reference candidate (each candidate tops its window, h's best
    tops the rest), so the argmax is the candidate of greatest evidence.
    """
    b, n = logits.shape
    position = torch.arange(n, device=logits.device)
    within = (position[None, :, None] - candidates[:, None, :]).abs() < spacing  # (B, K, k)
    ref = torch.where(within.any(-1), within.int().argmax(-1), torch.zeros_like(position)[None])  # (B, K)
    ref_heading = candidates.gather(1, ref)
    return evidence.to(logits.dtype).gather(1, ref) + logits - logits.gather(1, ref_heading)
