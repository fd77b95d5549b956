"""RSL-Net configurations: frozen, validated, JSON-serialisable dataclasses.

Two named configurations ship with rslpf (``get_config(name)``):

- ``paper``: the paper's setup, 256 x 256 images at 0.8665 m/px, a heading search of
  [-pi/8, pi/8] at 1 degree and an (x, y) search of [-128, 128] px (110.9 m). The paper
  gives no layer widths; we take 64 base channels as in the pix2pix/CycleGAN ResNet
  generator lineage it builds on (CycleGAN's bottleneck width 256 for h and g, pix2pix's
  U-Net cap of 512 for e_A and e_B).
- ``cpu``: a reduced network chosen by measurement (benchmarks/speed_net.py) so that one
  full localisation (all 45 headings, batch 1, 2 threads, torch.inference_mode) stays well
  under 150 ms on a 2-core CPU: 128 px at 1.3 m/px (166 m field of view, search +-83 m),
  narrow layers and a rotation selector that scores headings on a 96 px downsampled pair.

Both configs use bilinear + conv up-sampling, standardised module inputs, a skip-connected
generator and a zero-mean correlation: the first shipped (v1) weights, without them, showed
checkerboard embeddings, a blurred generator and surfaces pulled to the prior.

Measured with the v3 layers (benchmarks/speed.py, 2 threads, batch 1, min of 5; ms): h over
45 headings 22.6, g 19.3, e_A + e_B 9.3, p 0.5, whole pass 54.6 (the v1 layers: 36.5-41; each
3 x 3 convolution after a bilinear x2 costs more than a 4 x 4 transposed one of the same width).
Levers: the selector's input size (64/96/128 px: 8/17/23 ms), g's width (16 -> 32 base:
+8 ms), U-Net width (16 -> 32: +5 ms), 160 px at 1.1 m/px (+11 ms at base 16); GroupNorm
costs ~nothing against no norm, InstanceNorm +25%.
"""

from __future__ import annotations

import dataclasses
import json
import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from ..errors import ConfigError, RslpfError
from ..maps.osm import OSM_CHANNELS

__all__ = [
    "MAP_KINDS",
    "NORMS",
    "RotationSelectorConfig",
    "GeneratorConfig",
    "EmbeddingConfig",
    "CorrelationConfig",
    "NetConfig",
    "get_config",
    "resolve_net_config",
    "CONFIG_NAMES",
]

MAP_KINDS = ("imagery", "osm")
NORMS = ("group", "instance", "batch", "none")
UPSAMPLERS = ("transpose", "resize")
OUTPUT_ACTIVATIONS = ("sigmoid", "clamp")
EMBEDDING_ACTIVATIONS = ("identity", "tanh", "sigmoid")


def _require(cond: bool, where: str, message: str) -> None:
    if not cond:
        raise ConfigError(f"{where}: {message}")


def _positive_int(value: Any, where: str, name: str, minimum: int = 1) -> None:
    _require(
        isinstance(value, int) and not isinstance(value, bool) and value >= minimum,
        where,
        f"{name} must be an integer >= {minimum}, got {value!r}",
    )


@dataclass(frozen=True)
class RotationSelectorConfig:
    """The rotation selector h: ``num_down`` stride-2 convolutions, ``num_res_blocks`` ResNet
    blocks, then one score per heading.

    ``input_size`` is the side (px) of the downsampled radar/satellite pair h scores
    (0: the full image size); the alpha-weighted sum of rotated images is always formed at
    full size. Channels double per down-convolution from ``base_channels`` up to
    ``max_channels``.
    """

    input_size: int = 0
    base_channels: int = 64
    max_channels: int = 256
    num_down: int = 5
    num_res_blocks: int = 6

    def validate(self, where: str = "RotationSelectorConfig") -> None:
        _positive_int(self.input_size, where, "input_size", minimum=0)
        _positive_int(self.base_channels, where, "base_channels")
        _positive_int(self.max_channels, where, "max_channels")
        _positive_int(self.num_down, where, "num_down", minimum=0)
        _positive_int(self.num_res_blocks, where, "num_res_blocks", minimum=0)
        _require(self.max_channels >= self.base_channels, where, "max_channels < base_channels")
        _require(
            self.input_size == 0 or self.input_size >= 8,
            where,
            f"input_size must be 0 (full size) or >= 8 px, got {self.input_size}",
        )


@dataclass(frozen=True)
class GeneratorConfig:
    """The generator g: encoder-decoder with ``num_down`` stride-2 down-convolutions,
    ``num_res_blocks`` ResNet blocks and as many up-convolutions; output in [0, 1].

    ``skip_connections`` adds each encoder level to the decoder level of the same size (the
    pose-guided generator the paper builds on, Ma et al. 2017, has skips too; adding rather than
    concatenating keeps the widths and the cost): without them every detail of the synthetic
    image must pass the bottleneck (8 x 8 px at 128 px in, four down-convolutions)."""

    base_channels: int = 64
    max_channels: int = 256
    num_down: int = 4
    num_res_blocks: int = 9
    stem_kernel: int = 7
    output_activation: str = "sigmoid"
    skip_connections: bool = False

    def validate(self, where: str = "GeneratorConfig") -> None:
        _positive_int(self.base_channels, where, "base_channels")
        _positive_int(self.max_channels, where, "max_channels")
        _positive_int(self.num_down, where, "num_down", minimum=0)
        _positive_int(self.num_res_blocks, where, "num_res_blocks", minimum=0)
        _positive_int(self.stem_kernel, where, "stem_kernel")
        _require(isinstance(self.skip_connections, bool), where, "skip_connections must be a bool")
        _require(self.stem_kernel % 2 == 1, where, f"stem_kernel must be odd, got {self.stem_kernel}")
        _require(self.max_channels >= self.base_channels, where, "max_channels < base_channels")
        _require(
            self.output_activation in OUTPUT_ACTIVATIONS,
            where,
            f"output_activation must be one of {OUTPUT_ACTIVATIONS}, got {self.output_activation!r}",
        )


@dataclass(frozen=True)
class EmbeddingConfig:
    """The embeddings e_A, e_B: U-Nets with ``num_levels`` down- and up-convolutions and skip
    connections (same architecture, separate weights)."""

    base_channels: int = 64
    max_channels: int = 512
    num_levels: int = 6
    out_channels: int = 1
    output_activation: str = "identity"

    def validate(self, where: str = "EmbeddingConfig") -> None:
        _positive_int(self.base_channels, where, "base_channels")
        _positive_int(self.max_channels, where, "max_channels")
        _positive_int(self.num_levels, where, "num_levels")
        _positive_int(self.out_channels, where, "out_channels")
        _require(self.max_channels >= self.base_channels, where, "max_channels < base_channels")
        _require(
            self.output_activation in EMBEDDING_ACTIVATIONS,
            where,
            f"output_activation must be one of {EMBEDDING_ACTIVATIONS}, got {self.output_activation!r}",
        )


@dataclass(frozen=True)
class CorrelationConfig:
    """The correlation p: search over offsets |dx|, |dy| <= ``search_radius_m`` (metres,
    rounded to whole pixels) and a softmax at ``temperature`` (on correlations normalised
    to [-1, 1]); the temperature is a learned parameter when ``learn_temperature``.

    ``zero_mean`` removes each embedding's spatial mean (per sample and channel) before
    correlating: without it a constant offset in the embeddings adds the overlap area, a
    tent peaked at the prior, to every surface."""

    search_radius_m: float = 128 * 0.8665
    temperature: float = 0.05
    learn_temperature: bool = True
    zero_mean: bool = False

    def validate(self, where: str = "CorrelationConfig") -> None:
        _require(
            math.isfinite(self.search_radius_m) and self.search_radius_m > 0,
            where,
            f"search_radius_m must be positive, got {self.search_radius_m!r}",
        )
        _require(
            math.isfinite(self.temperature) and self.temperature > 0,
            where,
            f"temperature must be positive, got {self.temperature!r}",
        )
        _require(isinstance(self.learn_temperature, bool), where, "learn_temperature must be a bool")
        _require(isinstance(self.zero_mean, bool), where, "zero_mean must be a bool")


@dataclass(frozen=True)
class NetConfig:
    """The whole RSL-Net: image geometry, heading grid and the four modules.

    ``image_size`` (px) and ``resolution`` (m/px) are shared by the radar image (forward up)
    and the satellite crop (north-up). The heading grid is delta = k * heading_step_rad for
    |delta| <= heading_range_rad, centred on the prior (default 45 headings at 1 degree).

    ``upsample`` is how g and the U-Nets double their maps: "transpose" (4 x 4 stride-2
    transposed convolutions, pix2pix) or "resize" (bilinear x2 then a 3 x 3 convolution, which
    cannot print the transposed convolution's checkerboard into images and embeddings).
    ``standardise_inputs`` scales each module's input image to zero mean and unit variance
    per sample and channel: a radar image is mostly near-black (median ~0.02 on [0, 1]), and
    its gain varies. ``map_kind`` and ``map_channels`` name the map input the weights were
    trained on (a map of another kind, or with other channels, is refused at the door). The
    dataclass defaults reproduce the first shipped checkpoints.
    """

    name: str = "custom"
    image_size: int = 256
    resolution: float = 0.8665
    satellite_channels: int = 3
    map_kind: str = "imagery"  # the kind of map the weights take ("imagery", "osm"; rslpf.maps)
    map_channels: tuple[str, ...] = ()  # what each map channel holds; () for unnamed imagery bands
    heading_range_rad: float = math.pi / 8
    heading_step_rad: float = math.pi / 180
    norm: str = "group"
    norm_groups: int = 8
    upsample: str = "transpose"
    standardise_inputs: bool = False
    rotation: RotationSelectorConfig = field(default_factory=RotationSelectorConfig)
    generator: GeneratorConfig = field(default_factory=GeneratorConfig)
    embedding: EmbeddingConfig = field(default_factory=EmbeddingConfig)
    correlation: CorrelationConfig = field(default_factory=CorrelationConfig)

    def __post_init__(self) -> None:
        self.validate()

    def validate(self) -> None:
        where = f"NetConfig {self.name!r}"
        _positive_int(self.image_size, where, "image_size", minimum=8)
        _require(
            math.isfinite(self.resolution) and self.resolution > 0,
            where,
            f"resolution must be positive (m/px), got {self.resolution!r}",
        )
        _positive_int(self.satellite_channels, where, "satellite_channels")
        _require(self.map_kind in MAP_KINDS, where, f"map_kind must be one of {MAP_KINDS}, got {self.map_kind!r}")
        _require(
            not self.map_channels or len(self.map_channels) == self.satellite_channels,
            where,
            f"map_channels {self.map_channels} must name satellite_channels = {self.satellite_channels} channels",
        )
        _require(
            0 <= self.heading_range_rad < math.pi,
            where,
            f"heading_range_rad must be in [0, pi), got {self.heading_range_rad!r}",
        )
        _require(self.heading_step_rad > 0, where, f"heading_step_rad must be positive, got {self.heading_step_rad!r}")
        _require(self.norm in NORMS, where, f"norm must be one of {NORMS}, got {self.norm!r}")
        _positive_int(self.norm_groups, where, "norm_groups")
        _require(self.upsample in UPSAMPLERS, where, f"upsample must be one of {UPSAMPLERS}, got {self.upsample!r}")
        _require(isinstance(self.standardise_inputs, bool), where, "standardise_inputs must be a bool")
        self.rotation.validate(f"{where}.rotation")
        self.generator.validate(f"{where}.generator")
        self.embedding.validate(f"{where}.embedding")
        self.correlation.validate(f"{where}.correlation")
        _require(
            self.rotation.input_size <= self.image_size,
            where,
            f"rotation.input_size {self.rotation.input_size} > image_size {self.image_size}",
        )
        bottleneck = -(-self.image_size // 2**self.generator.num_down)
        _require(
            bottleneck >= 2,
            where,
            f"image_size {self.image_size} leaves a {bottleneck} px generator bottleneck "
            f"after {self.generator.num_down} down-convolutions (need >= 2)",
        )
        r = self.search_radius_px
        _require(
            1 <= r <= self.image_size - 1,
            where,
            f"search radius {self.correlation.search_radius_m} m = {r} px must be within "
            f"[1, image_size - 1 = {self.image_size - 1}] px",
        )

    @property
    def num_headings(self) -> int:
        """Size K of the default heading grid (odd: it contains delta = 0)."""
        return 2 * int(math.floor(self.heading_range_rad / self.heading_step_rad + 1e-9)) + 1

    @property
    def search_radius_px(self) -> int:
        """The (x, y) search radius in whole pixels; the surface is (2 r + 1) x (2 r + 1)."""
        return int(round(self.correlation.search_radius_m / self.resolution))

    @property
    def rotation_input_size(self) -> int:
        """Side (px) of the pair the rotation selector scores."""
        return self.rotation.input_size or self.image_size

    def to_dict(self) -> dict[str, Any]:
        """Plain, JSON-serialisable dict (nested dicts for the modules)."""
        return dataclasses.asdict(self)

    @classmethod
    def from_dict(cls, data: dict[str, Any]) -> NetConfig:
        """Inverse of ``to_dict``; unknown keys raise ConfigError."""
        if not isinstance(data, dict):
            raise ConfigError(f"NetConfig.from_dict: expected a dict, got {type(data).__name__}")
        subs = {
            "rotation": RotationSelectorConfig,
            "generator": GeneratorConfig,
            "embedding": EmbeddingConfig,
            "correlation": CorrelationConfig,
        }
        known = {f.name for f in dataclasses.fields(cls)}
        unknown = set(data) - known
        if unknown:
            raise ConfigError(f"NetConfig.from_dict: unknown keys {sorted(unknown)}")
        kwargs: dict[str, Any] = {}
        for key, value in data.items():
            if key in subs:
                sub_cls = subs[key]
                if not isinstance(value, dict):
                    raise ConfigError(f"NetConfig.from_dict: {key} must be a dict, got {value!r}")
                sub_known = {f.name for f in dataclasses.fields(sub_cls)}
                bad = set(value) - sub_known
                if bad:
                    raise ConfigError(f"NetConfig.from_dict: unknown keys in {key}: {sorted(bad)}")
                kwargs[key] = sub_cls(**value)
            elif key == "map_channels":
                kwargs[key] = tuple(value)
            else:
                kwargs[key] = value
        try:
            return cls(**kwargs)
        except TypeError as exc:
            raise ConfigError(f"NetConfig.from_dict: {exc}") from exc

    def replace(self, **changes: Any) -> NetConfig:
        """A copy with top-level fields changed (validated)."""
        return dataclasses.replace(self, **changes)


def _paper() -> NetConfig:
    return NetConfig(
        name="paper",
        upsample="resize",
        standardise_inputs=True,
        generator=GeneratorConfig(skip_connections=True),
        correlation=CorrelationConfig(zero_mean=True),
    )


def _cpu() -> NetConfig:
    # Chosen with benchmarks/speed_net.py on a 2-core x86-64 CPU (2 threads, batch 1,
    # 45 headings): ~40 ms per localisation. 128 px at 1.3 m/px keeps a 166 m field of view
    # (the paper's 222 m, the +-21.66 m offsets x 3.8); scoring headings at 96 px keeps 1
    # degree at 0.8 px of motion near the edge (64 px: 0.56 px, 10 ms less); the generator,
    # the hardest mapping (satellite -> radar appearance), gets the extra width (32 vs 16
    # base: +8 ms), the U-Nets stay at 16 (32 would add 5 ms).
    resolution = 1.3
    return NetConfig(
        name="cpu",
        image_size=128,
        resolution=resolution,
        upsample="resize",
        standardise_inputs=True,
        rotation=RotationSelectorConfig(input_size=96, base_channels=16, max_channels=64),
        generator=GeneratorConfig(base_channels=32, max_channels=128, stem_kernel=7, skip_connections=True),
        embedding=EmbeddingConfig(base_channels=16, max_channels=64),
        correlation=CorrelationConfig(search_radius_m=64 * resolution, zero_mean=True),
    )


def _cpu_osm() -> NetConfig:
    # The cpu config with an OpenStreetMap raster as its map (rslpf.maps.osm's channels).
    return dataclasses.replace(
        _cpu(), name="cpu_osm", satellite_channels=len(OSM_CHANNELS), map_kind="osm", map_channels=OSM_CHANNELS
    )


_CONFIGS = {"paper": _paper, "cpu": _cpu, "cpu_osm": _cpu_osm}
CONFIG_NAMES = tuple(_CONFIGS)


def get_config(name: str) -> NetConfig:
    """The named configuration (``paper``, ``cpu`` or ``cpu_osm``)."""
    try:
        return _CONFIGS[name]()
    except KeyError:
        raise ConfigError(f"unknown net config {name!r}; known: {list(_CONFIGS)}") from None


def resolve_net_config(spec: str) -> NetConfig:
    """A net config by name (``cpu``, ``paper``) or from a JSON file of ``NetConfig.to_dict``."""
    path = Path(spec)
    if spec.endswith(".json"):
        if not path.is_file():
            raise RslpfError(f"{path}: no such net config file")
        try:
            config = NetConfig.from_dict(json.loads(path.read_text()))
        except json.JSONDecodeError as exc:
            raise RslpfError(f"{path}: line {exc.lineno}: not valid JSON ({exc.msg})") from exc
    else:
        config = get_config(spec)
    config.validate()
    return config
