"""What every learned comparison method of the paper's Table I shares.

A ``Baseline`` is an ``nn.Module`` with

- ``stages``: its training stages in order (e.g. ``("rotation", "generator", "regression")``);
- ``loss(batch, stage, gen)``: the scalar training loss of one stage on a batch of
  ``rslpf.data.pairs.PairDataset`` items (radar (B, 1, N, N) forward up, satellite
  (B, C, N, N) north-up, prior_heading (B,), true_heading (B,), offset (B, 2) metres
  east/north, target_rotated, target_shifted);
- ``predict(radar, satellite, prior_heading)``: ``BaselinePrediction(offset (B, 2) metres
  east/north = d = p_true - p_prior, heading (B,) radians)``, as RSL-Net's output.

Methods built on RSL-Net's own modules name them in ``rslnet_modules`` (baseline attribute ->
RSLNet attribute); ``from_rslnet`` copies them from a trained RSLNet and records them in
``BaselineConfig.pretrained``; a pretrained module is frozen (``freeze_pretrained``) and the
stages that would train it are skipped.
"""

from __future__ import annotations

import dataclasses
import math
from contextlib import nullcontext
from dataclasses import dataclass, field
from typing import Any, ClassVar, NamedTuple

import torch
import torch.nn.functional as F
from torch import nn

from ..errors import ConfigError
from ..geometry import wrap_angle
from ..net.config import NetConfig, get_config
from ..net.layers import conv_norm_act, count_parameters
from ..net.rotation import RotationSelector
from ..net.rslnet import RSLNet
from ..training.losses import subsample_deltas

__all__ = [
    "BaselineConfig",
    "BaselinePrediction",
    "Baseline",
    "RegressionHead",
    "heading_offset",
    "train_deltas",
    "rotation_stage_loss",
    "generator_stage_loss",
    "from_rslnet",
    "frozen_context",
]


def _check(cond: bool, message: str) -> None:
    if not cond:
        raise ConfigError(f"BaselineConfig: {message}")


@dataclass(frozen=True)
class BaselineConfig:
    """One comparison method's architecture and loss settings (JSON-serialisable).

    ``net`` gives the image geometry (size, m/px, satellite channels, heading grid) and the
    RSL-Net module widths the method reuses. Pose losses are L1 in units of
    ``offset_scale_m`` (metres) and ``heading_scale_rad`` (radians), the prior's error range,
    so translation and heading terms weigh alike.
    """

    method: str
    net: NetConfig = field(default_factory=lambda: get_config("cpu"))
    # CNN + fully connected heads (direct_regression, rs_regression, rs_stn)
    head_base_channels: int = 16
    head_max_channels: int = 128
    head_num_down: int = 5
    head_fc_width: int = 256
    offset_scale_m: float = 21.66
    heading_scale_rad: float = math.pi / 8
    stn_pyramid_levels: int = 4  # L1 of the registered radar at 1, 1/2, ... resolution
    # heading grid subsampling in training (as rslpf.train)
    train_headings: int = 11
    # conditional GAN (pix2pix, hnets)
    gan_l1_weight: float = 100.0
    disc_base_channels: int = 32
    disc_num_layers: int = 3
    # rotation-equivariant generator (hnets): C_N fields; 0 = widths / sqrt(N)
    group_order: int = 4
    equivariant_base_fields: int = 0
    equivariant_max_fields: int = 0
    # modules taken from a trained RSL-Net
    pretrained: tuple[str, ...] = ()
    freeze_pretrained: bool = True

    def __post_init__(self) -> None:
        self.validate()

    def validate(self) -> None:
        ints = (
            "head_base_channels",
            "head_max_channels",
            "head_num_down",
            "head_fc_width",
            "stn_pyramid_levels",
            "train_headings",
            "disc_base_channels",
            "disc_num_layers",
            "group_order",
        )
        for name in ints:
            v = getattr(self, name)
            _check(
                isinstance(v, int) and not isinstance(v, bool) and v >= 1, f"{name} must be an integer >= 1, got {v!r}"
            )
        for name in ("equivariant_base_fields", "equivariant_max_fields"):
            v = getattr(self, name)
            _check(isinstance(v, int) and v >= 0, f"{name} must be an integer >= 0, got {v!r}")
        for name in ("offset_scale_m", "heading_scale_rad", "gan_l1_weight"):
            v = getattr(self, name)
            _check(math.isfinite(v) and v > 0, f"{name} must be positive, got {v!r}")
        _check(self.head_max_channels >= self.head_base_channels, "head_max_channels < head_base_channels")
        _check(isinstance(self.net, NetConfig), f"net must be a NetConfig, got {type(self.net).__name__}")

    @property
    def image_size(self) -> int:
        return self.net.image_size

    def to_dict(self) -> dict[str, Any]:
        """Plain, JSON-serialisable dict (``net`` as ``NetConfig.to_dict``)."""
        out = dataclasses.asdict(self)
        out["net"] = self.net.to_dict()
        out["pretrained"] = list(self.pretrained)
        return out

    @classmethod
    def from_dict(cls, data: dict[str, Any]) -> BaselineConfig:
        """Inverse of ``to_dict``; unknown keys raise ConfigError."""
        if not isinstance(data, dict):
            raise ConfigError(f"BaselineConfig.from_dict: expected a dict, got {type(data).__name__}")
        known = {f.name for f in dataclasses.fields(cls)}
        unknown = set(data) - known
        if unknown:
            raise ConfigError(f"BaselineConfig.from_dict: unknown keys {sorted(unknown)}")
        kw = dict(data)
        if "net" in kw:
            kw["net"] = NetConfig.from_dict(kw["net"])
        if "pretrained" in kw:
            kw["pretrained"] = tuple(kw["pretrained"])
        try:
            return cls(**kw)
        except TypeError as exc:
            raise ConfigError(f"BaselineConfig.from_dict: {exc}") from exc

    def replace(self, **changes: Any) -> BaselineConfig:
        return dataclasses.replace(self, **changes)


class BaselinePrediction(NamedTuple):
    """``offset`` (B, 2) d = p_true - p_prior in metres (east, north); ``heading`` (B,) rad."""

    offset: torch.Tensor
    heading: torch.Tensor


def heading_offset(batch: dict) -> torch.Tensor:
    """The true heading offset delta = wrap(theta_true - theta_prior) (B,) radians."""
    return wrap_angle(batch["true_heading"] - batch["prior_heading"])


def train_deltas(grid: torch.Tensor, batch: dict, k: int, gen: torch.Generator) -> torch.Tensor:
    """(B, k) heading offsets from ``grid`` (K,) radians for a training pass: the bin of the
    true offset and k - 1 random others (``rslpf.training.losses.subsample_deltas``)."""

    d = subsample_deltas(heading_offset(batch).cpu().float(), grid.cpu(), k, gen)
    return d.to(batch["radar"].device)


def frozen_context(*modules: nn.Module):
    """``torch.no_grad()`` when none of ``modules`` has a trainable parameter (saves the
    graph of frozen pretrained modules), else a no-op context."""
    trainable = any(p.requires_grad for m in modules for p in m.parameters())
    return nullcontext() if trainable else torch.no_grad()


def rotation_stage_loss(rotation: RotationSelector, batch: dict, k: int, gen: torch.Generator) -> torch.Tensor:
    """RSL-Net's stage 1: L1 between h's alpha-weighted image and the truly rotated radar."""
    rot = rotation(
        batch["radar"], batch["satellite"], batch["prior_heading"], train_deltas(rotation.default_deltas, batch, k, gen)
    )
    return F.l1_loss(rot.rotated, batch["target_rotated"])


def generator_stage_loss(generator: nn.Module, batch: dict) -> torch.Tensor:
    """RSL-Net's stage 2: g fed the true north-up radar, L1 against it in the crop's pose."""
    return F.l1_loss(generator(batch["target_rotated"], batch["satellite"]), batch["target_shifted"])


class RegressionHead(nn.Module):
    """CNN + fully connected head: (B, in_channels, N, N) -> (B, outputs).

    ``head_num_down`` stride-2 3 x 3 convolutions (channels doubling from
    ``head_base_channels`` to ``head_max_channels``), then the whole feature map flattened
    (position is what is regressed, so no global pooling) into an FC layer of
    ``head_fc_width`` and a linear output layer initialised to zero: training starts from
    "the prior is right".
    """

    def __init__(self, config: BaselineConfig, in_channels: int, outputs: int) -> None:
        super().__init__()
        net = config.net
        chans = [min(config.head_base_channels * 2**i, config.head_max_channels) for i in range(config.head_num_down)]
        self.features = nn.Sequential(
            *[
                conv_norm_act(c_in, c_out, 3, 2, net.norm, net.norm_groups)
                for c_in, c_out in zip([in_channels] + chans[:-1], chans, strict=True)
            ]
        )
        side = net.image_size
        for _ in range(config.head_num_down):
            side = (side + 1) // 2
        self.in_channels = in_channels
        self.fc = nn.Sequential(
            nn.Flatten(), nn.Linear(chans[-1] * side * side, config.head_fc_width), nn.ReLU(inplace=True)
        )
        self.out = nn.Linear(config.head_fc_width, outputs)
        nn.init.zeros_(self.out.weight)
        nn.init.zeros_(self.out.bias)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return self.out(self.fc(self.features(x)))


class Baseline(nn.Module):
    """Base class of the learned comparison methods (see the module docstring)."""

    method: ClassVar[str] = ""
    stages: ClassVar[tuple[str, ...]] = ()
    #: baseline attribute path -> RSLNet attribute, for ``from_rslnet``
    rslnet_modules: ClassVar[dict[str, str]] = {}
    #: modules needed in training only (not exported), e.g. a discriminator
    training_only: ClassVar[tuple[str, ...]] = ()
    #: stage -> baseline modules it trains; a stage all of whose modules are pretrained and
    #: frozen is skipped
    stage_modules: ClassVar[dict[str, tuple[str, ...]]] = {}
    #: relative share of a total step/time budget per stage
    stage_weights: ClassVar[dict[str, float]] = {}

    def __init__(self, config: BaselineConfig) -> None:
        super().__init__()
        if config.method != self.method:
            raise ConfigError(f"{type(self).__name__} needs method {self.method!r}, got {config.method!r}")
        self.config = config

    # -- training interface -------------------------------------------------------------------
    def frozen(self) -> set[str]:
        """Modules that stay fixed in every stage (pretrained and frozen)."""
        return set(self.config.pretrained) if self.config.freeze_pretrained else set()

    def active_stages(self) -> tuple[str, ...]:
        """The stages left to train: those with at least one module not frozen."""
        frozen = self.frozen()
        return tuple(s for s in self.stages if not set(self.stage_modules[s]) <= frozen)

    def stage_parameters(self, stage: str) -> list[nn.Parameter]:
        """The parameters one stage trains (frozen pretrained modules excluded)."""
        if stage not in self.stages:
            raise ConfigError(f"{self.method}: unknown stage {stage!r}; stages are {self.stages}")
        frozen = self.frozen()
        mods = [self.get_submodule(name) for name in self.stage_modules[stage] if name not in frozen]
        return [p for m in mods for p in m.parameters()]

    def make_optimizer(self, stage: str, lr: float, weight_decay: float) -> torch.optim.Optimizer:
        """AdamW over ``stage_parameters(stage)``; every other parameter gets requires_grad False."""
        for p in self.parameters():
            p.requires_grad_(False)
        params = self.stage_parameters(stage)
        for p in params:
            p.requires_grad_(True)
        return torch.optim.AdamW(params, lr=lr, weight_decay=weight_decay)

    def loss(self, batch: dict, stage: str | None = None, gen: torch.Generator | None = None) -> torch.Tensor:
        """Scalar loss of ``stage`` (default: the last) on a batch of PairDataset items."""
        raise NotImplementedError

    def predict(self, radar: torch.Tensor, satellite: torch.Tensor, prior_heading: torch.Tensor) -> BaselinePrediction:
        """Offset d (B, 2) metres east/north and heading (B,) radians for forward-up radar
        (B, 1, N, N), north-up crops (B, C, N, N) and prior headings (B,)."""
        raise NotImplementedError

    def _stage(self, stage: str | None) -> str:
        stage = self.stages[-1] if stage is None else stage
        if stage not in self.stages:
            raise ConfigError(f"{self.method}: unknown stage {stage!r}; stages are {self.stages}")
        return stage

    @staticmethod
    def _gen(gen: torch.Generator | None) -> torch.Generator:
        return torch.Generator().manual_seed(0) if gen is None else gen

    # -- export ----------------------------------------------------------------------------------
    def inference_state_dict(self) -> dict[str, torch.Tensor]:
        """State dict without the training-only modules."""
        drop = tuple(f"{name}." for name in self.training_only)
        return {k: v for k, v in self.state_dict().items() if not k.startswith(drop)}

    def parameter_counts(self) -> dict[str, int]:
        """Parameters per top-level module, ``inference`` (what is shipped) and ``total``."""
        counts = {name: sum(p.numel() for p in m.parameters()) for name, m in self.named_children()}
        counts["inference"] = sum(n for k, n in counts.items() if k not in self.training_only)
        counts["total"] = sum(p.numel() for p in self.parameters())
        return counts

    def trainable_parameter_count(self) -> int:
        return count_parameters(self)


def from_rslnet(model: Baseline, rslnet: RSLNet, freeze: bool = True) -> Baseline:
    """Copy ``model.rslnet_modules`` from a trained RSLNet into ``model`` (in place) and record
    them in its config as pretrained (frozen when ``freeze``). The RSLNet's configuration
    must equal the baseline's ``net`` (ConfigError otherwise)."""
    if not model.rslnet_modules:
        raise ConfigError(f"{model.method} takes no modules from RSL-Net (nothing to initialise)")
    mine, theirs = dict(model.config.net.to_dict()), dict(rslnet.config.to_dict())
    mine.pop("name"), theirs.pop("name")
    if mine != theirs:
        diff = sorted(k for k in mine if mine[k] != theirs.get(k))
        raise ConfigError(f"{model.method}: the RSL-Net's net config differs from the baseline's in {diff}")
    for dst, src in model.rslnet_modules.items():
        try:
            model.get_submodule(dst).load_state_dict(rslnet.get_submodule(src).state_dict())
        except RuntimeError as exc:
            raise ConfigError(f"{model.method}: RSL-Net module {src!r} does not fit {dst!r}: {exc}") from exc
    model.config = model.config.replace(pretrained=tuple(model.rslnet_modules), freeze_pretrained=freeze)
    return model
