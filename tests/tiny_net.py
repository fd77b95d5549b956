"""A tiny RSL-Net configuration for fast tests (not collected: no test_ prefix)."""

from rslpf.net.config import (
    CorrelationConfig,
    EmbeddingConfig,
    GeneratorConfig,
    NetConfig,
    RotationSelectorConfig,
)

TINY = NetConfig(
    name="tiny",
    image_size=64,
    resolution=1.0,
    rotation=RotationSelectorConfig(input_size=0, base_channels=4, max_channels=8, num_res_blocks=1),
    generator=GeneratorConfig(base_channels=4, max_channels=8, num_down=2, num_res_blocks=1),
    embedding=EmbeddingConfig(base_channels=4, max_channels=8, num_levels=3),
    correlation=CorrelationConfig(search_radius_m=16.0),
)
