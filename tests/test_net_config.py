"""rslpf.net.config: named configs, JSON round trip, validation."""

from __future__ import annotations

import json
import math

import pytest

from rslpf.errors import ConfigError
from rslpf.net.config import (
    CONFIG_NAMES,
    CorrelationConfig,
    GeneratorConfig,
    NetConfig,
    RotationSelectorConfig,
    get_config,
)


@pytest.mark.parametrize("name", CONFIG_NAMES)
def test_json_round_trip(name: str) -> None:
    cfg = get_config(name)
    again = NetConfig.from_dict(json.loads(json.dumps(cfg.to_dict())))
    assert again == cfg


def test_paper_config_matches_the_paper() -> None:
    cfg = get_config("paper")
    assert (cfg.image_size, cfg.resolution) == (256, 0.8665)
    assert cfg.num_headings == 45 and cfg.search_radius_px == 128
    assert cfg.rotation.num_down == 5 and cfg.rotation.num_res_blocks == 6
    assert cfg.generator.num_down == 4 and cfg.generator.num_res_blocks == 9
    assert cfg.embedding.num_levels == 6 and cfg.generator.base_channels == 64


def test_cpu_config_covers_the_paper_offsets() -> None:
    cfg = get_config("cpu")
    half_fov = cfg.image_size * cfg.resolution / 2
    assert cfg.num_headings == 45
    assert cfg.search_radius_px * cfg.resolution >= 2 * 21.66
    assert half_fov >= 3 * 21.66


def test_unknown_name_and_keys() -> None:
    with pytest.raises(ConfigError, match="unknown net config"):
        get_config("gpu-huge")
    data = get_config("cpu").to_dict()
    data["colour"] = "blue"
    with pytest.raises(ConfigError, match="unknown keys"):
        NetConfig.from_dict(data)
    data = get_config("cpu").to_dict()
    data["generator"]["width"] = 3
    with pytest.raises(ConfigError, match="unknown keys in generator"):
        NetConfig.from_dict(data)


@pytest.mark.parametrize(
    "kwargs, match",
    [
        ({"resolution": -1.0}, "resolution"),
        ({"resolution": math.nan}, "resolution"),
        ({"image_size": 4}, "image_size"),
        ({"norm": "layer"}, "norm"),
        ({"heading_step_rad": 0.0}, "heading_step_rad"),
        ({"heading_range_rad": 4.0}, "heading_range_rad"),
        ({"correlation": CorrelationConfig(search_radius_m=1000.0)}, "search radius"),
        ({"correlation": CorrelationConfig(temperature=0.0)}, "temperature"),
        ({"rotation": RotationSelectorConfig(input_size=300)}, "input_size"),
        ({"rotation": RotationSelectorConfig(base_channels=0)}, "base_channels"),
        ({"generator": GeneratorConfig(output_activation="relu")}, "output_activation"),
        ({"generator": GeneratorConfig(stem_kernel=4)}, "stem_kernel"),
        ({"image_size": 16, "correlation": CorrelationConfig(search_radius_m=5.0)}, "bottleneck"),
    ],
)
def test_validation(kwargs: dict, match: str) -> None:
    with pytest.raises(ConfigError, match=match):
        NetConfig(**kwargs)


def test_configs_are_frozen() -> None:
    cfg = get_config("cpu")
    with pytest.raises(AttributeError):
        cfg.image_size = 64  # type: ignore[misc]
