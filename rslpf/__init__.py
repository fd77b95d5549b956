"""rslpf: localise a ground vehicle's FMCW scanning radar in overhead maps.

Public API (imported lazily so that ``import rslpf`` stays light): ``load_drive``,
``SensorModel``, ``Measurement``, ``ParticleFilter``, ``PoseGraphSmoother`` and their configs.
The layers, lowest first, are written down in ``docs/design.md``.
"""

from __future__ import annotations

import importlib
import importlib.abc
import importlib.util
import logging
import sys
import warnings
from collections.abc import Callable, Mapping
from typing import Any

__version__ = "0.1.0"

logging.getLogger(__name__).addHandler(logging.NullHandler())

_LAZY = {
    "load_drive": "rslpf.data.drives",
    "Drive": "rslpf.data.drive",
    "SensorModel": "rslpf.sensor.model",
    "Measurement": "rslpf.sensor.measurement",
    "Calibration": "rslpf.sensor.calibration",
    "HeadingMode": "rslpf.net.rescore",
    "ParticleFilter": "rslpf.estimators.filter",
    "ParticleFilterConfig": "rslpf.estimators.filter",
    "PoseGraphSmoother": "rslpf.estimators.smoother",
    "SmootherConfig": "rslpf.estimators.smoother",
    "run_filter": "rslpf.estimators.filter",
    "smooth_drive": "rslpf.estimators.smoother",
    "GnssBias": "rslpf.estimators.gnss_bias",
    "MapAlignment": "rslpf.maps.alignment",
    "MapAlignmentConfig": "rslpf.estimators.map_alignment",
    "OnlineMapAlignment": "rslpf.estimators.map_alignment",
    "SatelliteMap": "rslpf.maps.satellite",
    "RadarScan": "rslpf.radar.scan",
    "RslpfError": "rslpf.errors",
}

#: Modules that moved into the package's folders; their old names keep importing (with a
#: DeprecationWarning) so that scripts written against them keep working.
MOVED_MODULES = {
    "rslpf.filter": "rslpf.estimators.filter",
    "rslpf.smoother": "rslpf.estimators.smoother",
    "rslpf.particles": "rslpf.estimators.particles",
    "rslpf.motion_model": "rslpf.estimators.motion_model",
    "rslpf.mixture_factor": "rslpf.estimators.mixture_factor",
    "rslpf.gnss": "rslpf.estimators.gnss",
    "rslpf.gnss_bias": "rslpf.estimators.gnss_bias",
    "rslpf.map_alignment": "rslpf.estimators.map_alignment",
    "rslpf.synthetic": "rslpf.estimators.synthetic",
    "rslpf.measurement": "rslpf.sensor.measurement",
    "rslpf.motion": "rslpf.radar.motion",
    "rslpf.metrics": "rslpf.evaluation.metrics",
    "rslpf.plots": "rslpf.evaluation.plots",
    "rslpf.training_loop": "rslpf.training.loop",
    "rslpf.data.navtech": "rslpf.radar.navtech",
}

__all__ = sorted(_LAZY) + ["__version__"]


def lazy_exports(package: str, names: Mapping[str, str]) -> Callable[[str], Any]:
    """A module ``__getattr__`` that imports ``names[attr]`` (a module path) on first use."""

    def __getattr__(name: str) -> Any:
        if name in names:
            return getattr(importlib.import_module(names[name]), name)
        raise AttributeError(f"module {package!r} has no attribute {name!r}")

    return __getattr__


__getattr__ = lazy_exports(__name__, _LAZY)


class _MovedModuleFinder(importlib.abc.MetaPathFinder, importlib.abc.Loader):
    """Resolves an old module name to the module at its new place."""

    def find_spec(self, fullname: str, path: Any = None, target: Any = None) -> Any:
        if fullname not in MOVED_MODULES:
            return None
        return importlib.util.spec_from_loader(fullname, self)

    def create_module(self, spec: Any) -> Any:
        new = MOVED_MODULES[spec.name]
        warnings.warn(f"{spec.name} moved to {new}; import it from there", DeprecationWarning, stacklevel=3)
        return importlib.import_module(new)

    def exec_module(self, module: Any) -> None:
        return None


if not any(isinstance(f, _MovedModuleFinder) for f in sys.meta_path):
    sys.meta_path.append(_MovedModuleFinder())
