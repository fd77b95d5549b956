"""Scenarios shared by the estimator tests: a synthetic drive with RSL-Net-like measurements,
its faults (time gaps, NaN odometry, odometry spikes, GNSS outages, frames without a
measurement) and a kidnapped vehicle. Not collected by pytest (no test_ prefix)."""

from __future__ import annotations

import dataclasses
import math
from typing import Any

import numpy as np

from rslpf.data.drive import Drive
from rslpf.estimators.filter import ParticleFilterConfig
from rslpf.estimators.smoother import SmootherConfig
from rslpf.estimators.synthetic import (
    SyntheticDriveConfig,
    SyntheticSensor,
    SyntheticSensorConfig,
    synthetic_drive,
    synthetic_measurements,
)
from rslpf.sensor.measurement import Measurement

#: The estimators' mechanics, as these tests exercise them: no map alignment, no GNSS bias
#: model, weak independent GNSS. (The default configs are the tuned preset, whose alignment
#: takes a synthetic drive's mean GNSS bias for the map's error.)
BASIC_FILTER: dict[str, Any] = {"gnss_exponent": 0.05, "gnss_outlier_weight": 0.0, "map_alignment": None}
BASIC_SMOOTHER: dict[str, Any] = {"gnss_sigma_scale": math.sqrt(2.0), "gnss_bias": None, "map_alignment": None}


def basic_filter_config(**overrides: Any) -> ParticleFilterConfig:
    """``ParticleFilterConfig`` with BASIC_FILTER under ``overrides``."""
    return ParticleFilterConfig(**{**BASIC_FILTER, **overrides})


def basic_smoother_config(**overrides: Any) -> SmootherConfig:
    """``SmootherConfig`` with BASIC_SMOOTHER under ``overrides``."""
    return SmootherConfig(**{**BASIC_SMOOTHER, **overrides})


def scenario(
    seed: int = 0, n_frames: int = 200, sensor: SyntheticSensorConfig | None = None
) -> tuple[Drive, list[Measurement]]:
    """A 200-frame drive (8 m/s, 4 Hz) and open-loop measurements (3 m errors, 10% outliers)."""
    rng = np.random.default_rng(seed)
    drive = synthetic_drive(SyntheticDriveConfig(n_frames=n_frames), rng)
    return drive, synthetic_measurements(drive.poses, sensor or SyntheticSensorConfig(), rng)


def measurement_xy_errors(measurements: list[Measurement | None], truth: np.ndarray) -> np.ndarray:
    """|pose_xy - truth_xy| (F,) of each measurement's mode (NaN where None)."""
    out = np.full(len(truth), np.nan)
    for i, m in enumerate(measurements):
        if m is not None:
            out[i] = np.hypot(*(m.pose[:2] - truth[i, :2]))
    return out


def xy_errors(estimates: np.ndarray, truth: np.ndarray) -> np.ndarray:
    return np.hypot(estimates[:, 0] - truth[:, 0], estimates[:, 1] - truth[:, 1])


def copy_drive(drive: Drive, **changes) -> Drive:
    fields = {f.name: getattr(drive, f.name) for f in dataclasses.fields(drive)}
    fields = {k: v.copy() if isinstance(v, np.ndarray) else v for k, v in fields.items()}
    fields.update(changes)
    return Drive(**fields)


def head(drive: Drive, n: int) -> Drive:
    """The first n frames of a drive."""
    return copy_drive(
        drive,
        timestamps=drive.timestamps[:n],
        poses=drive.poses[:n],
        odometry=drive.odometry[:n],
        gnss=drive.gnss[:n],
        gnss_sigma=drive.gnss_sigma[:n],
    )


@dataclasses.dataclass(frozen=True)
class Faults:
    """Which frames of a faulted scenario carry which fault."""

    gap: tuple[int, int]  # frames [a, b) removed; the next frame's odometry is NaN
    nan_odometry: tuple[int, ...]
    spike: int
    gnss_outage: tuple[int, int]
    no_measurement: tuple[int, ...]


FAULTS = Faults(
    gap=(60, 66),
    nan_odometry=(30, 31, 120),
    spike=90,
    gnss_outage=(100, 160),
    no_measurement=(5, 40, 41, 42, 150),
)


def faulted(drive: Drive, measurements: list[Measurement | None], faults: Faults = FAULTS):
    """Apply ``faults`` (frame numbers of the original drive) and return the faulted drive, its
    measurements and the frames (new numbering) of each fault."""
    n = len(drive)
    odo, gnss, sigma = drive.odometry.copy(), drive.gnss.copy(), drive.gnss_sigma.copy()
    odo[list(faults.nan_odometry)] = np.nan
    odo[faults.spike] = [80.0, -35.0, 2.5]
    a, b = faults.gnss_outage
    gnss[a:b], sigma[a:b] = np.nan, np.nan
    meas = list(measurements)
    for i in faults.no_measurement:
        meas[i] = None
    keep = np.r_[0 : faults.gap[0], faults.gap[1] : n]
    odo[faults.gap[1]] = np.nan  # a time gap: the odometry across it is lost
    new = copy_drive(
        drive,
        timestamps=drive.timestamps[keep],
        poses=drive.poses[keep],
        odometry=odo[keep],
        gnss=gnss[keep],
        gnss_sigma=sigma[keep],
    )
    renum = {int(old): k for k, old in enumerate(keep)}
    where = {
        "nan_odometry": sorted(renum[i] for i in (*faults.nan_odometry, faults.gap[1])),
        "spike": [renum[faults.spike]],
        "gnss_outage": [renum[i] for i in range(a, b)],
        "no_measurement": [renum[i] for i in faults.no_measurement],
    }
    return new, [meas[i] for i in keep], where


def kidnapped(seed: int, frame: int = 100, jump_xy: tuple[float, float] = (42.0, 42.0), n_frames: int = 200):
    """A drive whose vehicle teleports by ``jump_xy`` (m) at ``frame`` while the odometry says
    nothing happened (GNSS follows the truth), and a closed-loop sensor for it."""
    rng = np.random.default_rng(seed)
    drive = synthetic_drive(SyntheticDriveConfig(n_frames=n_frames), rng)
    poses, gnss = drive.poses.copy(), drive.gnss.copy()
    poses[frame:, :2] += jump_xy
    gnss[frame:] += jump_xy
    drive = copy_drive(drive, poses=poses, gnss=gnss)
    return drive, SyntheticSensor(drive.poses, SyntheticSensorConfig(), rng)
