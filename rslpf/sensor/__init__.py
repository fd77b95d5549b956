"""RSL-Net as a sensor model: ``SensorModel`` (crop, network, calibrated likelihood) and the
``Measurement`` it returns, usable in any estimator."""

from .. import lazy_exports

_LAZY = {
    "SensorModel": "rslpf.sensor.model",
    "DEFAULT_WEIGHTS": "rslpf.sensor.model",
    "Measurement": "rslpf.sensor.measurement",
    "Calibration": "rslpf.sensor.calibration",
}
__all__ = sorted(_LAZY)
__getattr__ = lazy_exports(__name__, _LAZY)
