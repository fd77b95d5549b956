"""rslpf: localise a ground vehicle's FMCW scanning radar in satellite imagery.

Public API (imported lazily so that ``import rslpf`` stays light):
``load_drive``, ``SensorModel``, ``Measurement``, ``ParticleFilter``, ``PoseGraphSmoother``.
"""

from __future__ import annotations

import importlib
import logging

__version__ = "0.1.0"

logging.getLogger(__name__).addHandler(logging.NullHandler())

_LAZY = {
    "load_drive": "rslpf.data.drives",
    "Drive": "rslpf.data.drives",
    "SensorModel": "rslpf.sensor",
    "Measurement": "rslpf.sensor",
    "HeadingMode": "rslpf.net.rescore",
    "ParticleFilter": "rslpf.filter",
    "PoseGraphSmoother": "rslpf.smoother",
    "SatelliteMap": "rslpf.maps",
    "RadarScan": "rslpf.radar",
    "RslpfError": "rslpf.errors",
}

__all__ = sorted(_LAZY) + ["__version__"]


def __getattr__(name: str):
    if name in _LAZY:
        return getattr(importlib.import_module(_LAZY[name]), name)
    raise AttributeError(f"module 'rslpf' has no attribute {name!r}")
