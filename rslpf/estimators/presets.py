"""Named estimator presets: the settings ``rslpf.run`` runs, for users' own code.

The default configs (``ParticleFilterConfig()``, ``SmootherConfig()``) are the "tuned" preset,
measured in ``docs/results.md``. The others switch off one of its two error models, for
ablations and for maps or receivers where they do not hold:

=====================  =============  ========  =======================================
preset                 map alignment  GNSS bias GNSS weight (filter exponent / smoother
                                                scale on the fix's sigma)
=====================  =============  ========  =======================================
``tuned``              yes            yes       1 / 5 (the white part of the sigma)
``no_gnss_bias``       yes            no        0.5 / sqrt(2)
``no_map_alignment``   no             yes       0.5 / 5 (the smoother keeps the bias)
``plain``              no             no        0.5 / sqrt(2)
=====================  =============  ========  =======================================

Every setting was chosen on validation worlds (seeds 2000-2099), never on a test drive.
"""

from __future__ import annotations

import math
from dataclasses import replace
from typing import Any

from ..errors import ConfigError
from .filter import ParticleFilterConfig
from .gnss_bias import GnssBias
from .map_alignment import MapAlignmentConfig
from .smoother import SmootherConfig

__all__ = ["PRESETS", "preset_name", "filter_preset", "smoother_preset"]

#: preset name -> (map alignment, GNSS bias model)
PRESETS: dict[str, tuple[bool, bool]] = {
    "tuned": (True, True),
    "no_gnss_bias": (True, False),
    "no_map_alignment": (False, True),
    "plain": (False, False),
}
#: The filter's GNSS exponent without the bias model: correlated fixes tempered (urban:2001).
UNMODELLED_GNSS_EXPONENT = 0.5
#: The smoother's GNSS sigma scale without the bias model: the filter's exponent 0.5 as a sigma.
UNMODELLED_GNSS_SIGMA_SCALE = math.sqrt(2.0)


def preset_name(map_alignment: bool, gnss_bias: bool) -> str:
    """The preset with these two error models on or off."""
    return next(k for k, v in PRESETS.items() if v == (bool(map_alignment), bool(gnss_bias)))


def _models(name: str) -> tuple[bool, bool]:
    if name not in PRESETS:
        raise ConfigError(f"unknown estimator preset {name!r}; known: {', '.join(PRESETS)}")
    return PRESETS[name]


def filter_preset(name: str = "tuned", **overrides: Any) -> ParticleFilterConfig:
    """The particle filter's config of preset ``name``, with ``overrides`` (config fields)."""
    alignment, bias = _models(name)
    config = ParticleFilterConfig()
    if not (alignment and bias):
        config = replace(
            config,
            gnss_exponent=UNMODELLED_GNSS_EXPONENT,
            map_alignment=replace(config.map_alignment, gnss_bias=GnssBias() if bias else None) if alignment else None,
        )
    return replace(config, **overrides)


def smoother_preset(name: str = "tuned", **overrides: Any) -> SmootherConfig:
    """The smoother's config of preset ``name``, with ``overrides`` (config fields)."""
    alignment, bias = _models(name)
    config = SmootherConfig()
    if not bias:
        config = replace(config, gnss_bias=None, gnss_sigma_scale=UNMODELLED_GNSS_SIGMA_SCALE)
    if not alignment:
        config = replace(config, map_alignment=None)
    elif not bias:
        config = replace(config, map_alignment=MapAlignmentConfig())
    return replace(config, **overrides)
