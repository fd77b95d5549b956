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

The embedding volume goes one step further, without another pass of g: the chosen pass's
e_B is rotated by every heading offset of the grid and correlated with its e_A (one FFT
correlation per heading), which gives logits over the whole (theta, d) volume; each heading's
evidence is its log-partition, alpha is their softmax and the surface is the best heading's
slice. It relies on e_B being close to rotation-equivariant and on e_A depending mostly on
the crop; benchmarks/heading_search.py measures how well it ranks headings.

:class:`HeadingMode` names a combination: ``argmax`` (the paper), ``top3`` (re-scoring),
``top3+volume``, ``argmax+volume``; ``orient``, ``orientK`` and their ``+volume`` take the
headings from the edge orientations (``rslpf.net.orientation``) instead of h.
"""

from __future__ import annotations

import re
from dataclasses import dataclass

import torch

from ..errors import ConfigError
from ..geometry import wrap_angle
from .rotation import RotationResult
from .warp import rotate_north_up_many

__all__ = [
    "HeadingMode",
    "PROPOSERS",
    "HEADING_MODE_HELP",
    "DEFAULT_HEADING_MODE",
    "heading_candidates",
    "candidate_inputs",
    "rescored_logits",
    "relative_headings",
]


#: Who proposes the headings: the rotation selector h, or the edge orientations
#: (``rslpf.net.orientation``; no network).
PROPOSERS = ("h", "orientation")


@dataclass(frozen=True)
class HeadingMode:
    """How RSL-Net picks its heading: ``candidates`` = 0 takes the proposer's best heading
    (h's argmax of alpha: the paper), k >= 2 re-scores its k best, ``spacing`` grid steps
    apart, by the correlation; ``volume`` then refines over the whole grid by rotating the
    chosen e_B. ``proposer`` "h" is the rotation selector, "orientation" the agreement of the
    radar's and the map's edge orientations (h is not run). Spelled ``argmax``, ``top3``,
    ``argmax+volume``, ``top3+volume``, ``orient``, ``orient3+volume``, ... (``key``)."""

    candidates: int = 0
    volume: bool = False
    spacing: int = 3
    proposer: str = "h"
    volume_window: int = 0

    def __post_init__(self) -> None:
        if self.candidates < 0 or self.candidates == 1 or self.spacing < 1 or self.proposer not in PROPOSERS:
            raise ConfigError(
                f"HeadingMode: candidates must be 0 or >= 2, spacing >= 1 and proposer one of {PROPOSERS}, got {self}"
            )
        if self.volume_window < 0 or (self.volume_window and not self.volume):
            raise ConfigError(f"HeadingMode: volume_window must be >= 0 and only with volume, got {self}")

    @staticmethod
    def parse(spec: HeadingMode | str | int) -> HeadingMode:
        """A mode from its key (``argmax``, ``top3``, ``top3+volume``, ``orient+volume``, ...),
        an int k (legacy ``heading_candidates``: 0 or k >= 2), or a mode (returned as is)."""
        if isinstance(spec, HeadingMode):
            return spec
        if isinstance(spec, int) or (isinstance(spec, str) and spec.isdigit()):
            return HeadingMode(int(spec))
        match = re.fullmatch(r"(argmax|top(\d+)|orient(\d*))(\+volume(\d*))?", str(spec).strip())
        if not match:
            raise ConfigError(
                f"unknown heading mode {spec!r}; expected argmax, topK, orient or orientK, each optionally "
                "+volume or +volumeW"
            )
        proposer = "orientation" if match.group(1).startswith("orient") else "h"
        k = int(match.group(2) or match.group(3) or 0)
        window = int(match.group(5) or 0)
        return HeadingMode(k, volume=bool(match.group(4)), proposer=proposer, volume_window=window)

    @property
    def key(self) -> str:
        if self.proposer == "orientation":
            base = f"orient{self.candidates or ''}"
        else:
            base = f"top{self.candidates}" if self.candidates else "argmax"
        return base + (f"+volume{self.volume_window or ''}" if self.volume else "")

    def describe(self) -> str:
        """A human-readable name (tables, logs)."""
        if self.proposer == "orientation":
            base = (
                f"the {self.candidates} best edge-orientation headings re-scored"
                if self.candidates
                else "the edge orientations' best heading"
            )
        else:
            base = f"h's {self.candidates} best headings re-scored" if self.candidates else "argmax alpha (paper)"
        if not self.volume:
            return base
        return base + (
            f" + embedding volume within {self.volume_window} steps" if self.volume_window else " + embedding volume"
        )

    @property
    def passes(self) -> int:
        """Passes of g, e_A, e_B and p per localisation."""
        return max(self.candidates, 1)

    def volume_headings(self, num_headings: int) -> int:
        """Grid headings the embedding volume correlates, of ``num_headings`` (0 without it)."""
        if not self.volume:
            return 0
        return num_headings if not self.volume_window else min(2 * self.volume_window + 1, num_headings)


# The edge orientations' best heading, refined by the embedding volume within 6 grid steps:
# chosen on validation worlds (docs/results.md, "Headings from edge orientations"), as accurate
# as h's 3 best re-scored with the whole volume (top3+volume, the default before) at well under
# half its time; what rslpf.export ships by default.
DEFAULT_HEADING_MODE = HeadingMode(0, volume=True, proposer="orientation", volume_window=6)


HEADING_MODE_HELP = (
    "heading mode: argmax (the paper's argmax of alpha), topK (re-score h's K best by the "
    "correlation), orient / orientK (the same from the radar's and the map's edge orientations, "
    "without h), +volume (then search every heading in the embedding volume; +volumeW: within W grid "
    "steps of the pass's heading), e.g. top3+volume; "
    "default: the weights'"
)


def relative_headings(headings: torch.Tensor, reference: torch.Tensor) -> torch.Tensor:
    """wrap(headings (B, K) - reference (B,)) in (-pi, pi], radians."""
    return wrap_angle(headings - reference[:, None])


def heading_candidates(logits: torch.Tensor, k: int, spacing: int = 3) -> torch.Tensor:
    """Grid indices (B, k) of k headings by greedy non-maximum suppression on ``logits`` (B, K):
    each next index is the best at least ``spacing`` steps from all chosen so far (the best
    not yet chosen, if none is that far). Ordered by decreasing logit among the picks."""
    if logits.ndim != 2:
        raise ConfigError(f"heading_candidates: expected logits (B, K), got {tuple(logits.shape)}")
    b, n = logits.shape
    if not 1 <= k <= n or spacing < 1:
        raise ConfigError(
            f"heading_candidates: need 1 <= k <= {n} headings and spacing >= 1, got k={k}, spacing={spacing}"
        )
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
