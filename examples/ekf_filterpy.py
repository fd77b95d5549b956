"""The RSL-Net sensor model inside another estimator: a filterpy Extended Kalman Filter.

State (x, y, theta) in the world frame (m, rad). Predict: compose the pose with the drive's
odometry (previous vehicle frame), noise from rslpf's odometry motion model. Update: the
measurement's mode ``Measurement.pose`` with ``Measurement.covariance()`` (world frame: east,
north, theta; H = I, heading innovation wrapped), gated by its Mahalanobis distance because
a Kalman filter cannot survive a wrong-place peak the way a particle filter does.

Run ``python examples/ekf_filterpy.py`` for a synthetic drive with synthetic measurements, or
``python examples/ekf_filterpy.py --drive robotcar_01 --frames 200`` to feed it RSL-Net
(``rslpf.SensorModel.pretrained()``) measured around each frame's GNSS fix and course over
ground. ``run_ekf(drive, measurements)`` takes one ``Measurement`` or None per frame.
"""

from __future__ import annotations

import argparse
import sys
from dataclasses import asdict, dataclass, field

import numpy as np
from filterpy.kalman import ExtendedKalmanFilter

from rslpf.cache import write_report
from rslpf.cli import (
    ArgumentParser,
    cli_main,
    existing_file,
    float_in,
    non_negative_int,
    output_file,
    positive_int,
)
from rslpf.data.drive import Drive
from rslpf.errors import ShapeError
from rslpf.estimators.gnss import valid_fix
from rslpf.estimators.motion_model import MotionNoise, MotionResolver, odometry_covariance
from rslpf.estimators.synthetic import (
    SyntheticDriveConfig,
    SyntheticSensorConfig,
    synthetic_drive,
    synthetic_measurements,
)
from rslpf.evaluation.metrics import summarise
from rslpf.geometry import compose, wrap_angle
from rslpf.sensor.measurement import Measurement

CHI2_3DOF = {0.99: 11.345, 0.999: 16.266}


@dataclass(frozen=True)
class EkfConfig:
    """EKF settings: the motion model, the measurement covariance's tempering (divided by
    ``likelihood_exponent``) and floors (m, rad), the gate's probability, and after how many
    consecutive rejected measurements the filter trusts the next one and resets to it."""

    motion: MotionNoise = field(default_factory=MotionNoise)
    likelihood_exponent: float = 0.5
    min_sigma_xy: float = 0.3
    min_sigma_theta: float = float(np.radians(0.3))
    gate_probability: float = 0.999
    reset_after_rejections: int = 8
    init_heading_sigma: float = 0.3


@dataclass(frozen=True)
class EkfRun:
    """Posterior ``estimates`` (F, 3) and ``covariances`` (F, 3, 3) (world frame, NaN before
    the first GNSS fix) and counts of what was skipped, rejected or reset."""

    estimates: np.ndarray
    covariances: np.ndarray
    counts: dict[str, int]


def _residual(z: np.ndarray, hx: np.ndarray) -> np.ndarray:
    y = np.asarray(z, np.float64) - np.asarray(hx, np.float64)
    y[2] = wrap_angle(y[2])
    return y


def ekf_predict(ekf: ExtendedKalmanFilter, delta: np.ndarray, q_vehicle: np.ndarray) -> None:
    """x <- x * delta (SE(2)); P <- F P F^T + G Q G^T with Q in the previous vehicle frame."""
    x = ekf.x[:, 0]
    c, s = np.cos(x[2]), np.sin(x[2])
    f = np.array([[1.0, 0.0, -s * delta[0] - c * delta[1]], [0.0, 1.0, c * delta[0] - s * delta[1]], [0, 0, 1]])
    g = np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])
    ekf.x = compose(x, delta)[:, None]
    ekf.P = f @ ekf.P @ f.T + g @ q_vehicle @ g.T


def run_ekf(drive: Drive, measurements: list[Measurement | None], config: EkfConfig | None = None) -> EkfRun:
    """Filter ``drive`` with one Measurement (or None) per frame; starts at the first GNSS fix
    with the GNSS course over ground as heading."""
    config = config or EkfConfig()
    n = len(drive)
    if len(measurements) != n:
        raise ShapeError(f"{drive.name}: {len(measurements)} measurements for {n} frames")
    gate = CHI2_3DOF[config.gate_probability]
    floors = np.diag([config.min_sigma_xy**2, config.min_sigma_xy**2, config.min_sigma_theta**2])
    course = drive.gnss_course()
    dts = np.diff(drive.timestamps.astype(np.float64)) * 1e-6
    resolver = MotionResolver(config.motion)
    est, cov = np.full((n, 3), np.nan), np.full((n, 3, 3), np.nan)
    counts = {
        "odometry_missing": 0,
        "odometry_spike": 0,
        "measurement_none": 0,
        "measurement_nan": 0,
        "measurement_rejected": 0,
        "resets": 0,
    }
    ekf: ExtendedKalmanFilter | None = None
    rejected_in_a_row = 0
    for i in range(n):
        if ekf is None:
            if not valid_fix(drive.gnss[i], drive.gnss_sigma[i]):
                continue
            ekf = ExtendedKalmanFilter(dim_x=3, dim_z=3)
            heading = course[i] if np.isfinite(course[i]) else 0.0
            ekf.x = np.array([[drive.gnss[i, 0]], [drive.gnss[i, 1]], [heading]])
            ekf.P = np.diag([drive.gnss_sigma[i] ** 2] * 2 + [config.init_heading_sigma**2])
        else:
            motion = resolver.resolve(drive.odometry[i], dts[i - 1])
            if motion.status != "ok":
                counts[f"odometry_{motion.status}"] += 1
            ekf_predict(ekf, motion.delta, odometry_covariance(motion, config.motion, tangent=False))
        m = measurements[i]
        if m is None:
            counts["measurement_none"] += 1
        else:
            z, r = m.pose, m.covariance() / config.likelihood_exponent + floors
            if not (np.all(np.isfinite(z)) and np.all(np.isfinite(r))):
                counts["measurement_nan"] += 1
            else:
                y = _residual(z, ekf.x[:, 0])
                d2 = float(y @ np.linalg.solve(ekf.P + r, y))
                if d2 <= gate:
                    ekf.update(
                        z[:, None],
                        lambda x: np.eye(3),
                        lambda x: x,
                        R=r,
                        residual=lambda a, b: _residual(a[:, 0], b[:, 0])[:, None],
                    )
                    rejected_in_a_row = 0
                else:
                    counts["measurement_rejected"] += 1
                    rejected_in_a_row += 1
                    if rejected_in_a_row >= config.reset_after_rejections:
                        # Persistent disagreement: the filter, not the sensor, is wrong.
                        ekf.x, ekf.P = z[:, None].copy(), r.copy()
                        counts["resets"] += 1
                        rejected_in_a_row = 0
        ekf.x[2, 0] = wrap_angle(ekf.x[2, 0])
        est[i], cov[i] = ekf.x[:, 0], ekf.P
    return EkfRun(est, cov, counts)


def synthetic_inputs(frames: int, seed: int, outlier_rate: float) -> tuple[Drive, list[Measurement | None]]:
    """A synthetic drive and open-loop synthetic measurements (3 m errors)."""
    rng = np.random.default_rng(seed)
    drive = synthetic_drive(SyntheticDriveConfig(n_frames=frames), rng)
    sensor = SyntheticSensorConfig(outlier_rate=outlier_rate)
    return drive, list(synthetic_measurements(drive.poses, sensor, rng))


def sensor_inputs(name: str, frames: int, weights: str | None) -> tuple[Drive, list[Measurement | None]]:
    """A drive's first ``frames`` frames and RSL-Net measurements at the GNSS priors."""
    import rslpf
    from rslpf.errors import OutsideMapError
    from rslpf.run import subsample_drive

    full = rslpf.load_drive(name)
    drive, idx = subsample_drive(full, 1, frames)
    sensor = rslpf.SensorModel.pretrained(weights)
    course = full.gnss_course()[idx]  # from the whole track: the start may be standing still
    out: list[Measurement | None] = []
    for i in range(len(drive)):
        prior = np.array([*drive.gnss[i], course[i]])
        if not np.all(np.isfinite(prior)):
            out.append(None)
            continue
        try:
            out.append(sensor.measure(drive.scan(i), drive.satellite, prior))
        except OutsideMapError:
            out.append(None)
    return drive, out


#: Frames of a run at most: every measurement's surface is kept (~130 KB each).
MAX_FRAMES = 10_000


def _parser() -> ArgumentParser:
    """The command line; options are checked while parsing (one ``error:`` line, status 2)."""
    parser = ArgumentParser(prog="python examples/ekf_filterpy.py", description=__doc__.split("\n\n")[0])
    parser.add_argument(
        "--frames", type=frame_count, default=200, help=f"frames of the drive (4 Hz; 1 to {MAX_FRAMES})"
    )
    parser.add_argument("--seed", type=non_negative_int, default=0, help="seed of the synthetic drive and measurements")
    parser.add_argument(
        "--outlier-rate", type=OUTLIER_RATE, default=0.1, help="share of wrong-place measurements, in [0, 1)"
    )
    parser.add_argument("--out", type=output_file, default=None, help="write results and config as JSON here")
    parser.add_argument("--drive", default=None, help="use this rslpf drive and RSL-Net instead of synthetic data")
    parser.add_argument("--weights", type=existing_file, default=None, help="RSL-Net checkpoint for --drive")
    return parser


def frame_count(text: str) -> int:
    """An argparse type: frames in [1, MAX_FRAMES]."""
    value = positive_int(text)
    if value > MAX_FRAMES:
        raise argparse.ArgumentTypeError(f"must be at most {MAX_FRAMES} (each frame's surface is kept), got {text!r}")
    return value


OUTLIER_RATE = float_in(0.0, 1.0, high_closed=False)


@cli_main
def main(argv: list[str] | None = None) -> int:
    args = _parser().parse_args(argv)
    weights = None if args.weights is None else str(args.weights)
    if args.drive:
        drive, measurements = sensor_inputs(args.drive, args.frames, weights)
    else:
        drive, measurements = synthetic_inputs(args.frames, args.seed, args.outlier_rate)
    config = EkfConfig()
    run = run_ekf(drive, measurements, config)
    raw = np.array([m.pose if m is not None else np.full(3, np.nan) for m in measurements])
    rows = {"measurements": summarise(raw, drive.poses), "ekf": summarise(run.estimates, drive.poses)}
    print(f"{'':14s}{'e_xy mean':>10s}{'median':>8s}{'max':>8s}{'e_theta':>9s}")
    for name, s in rows.items():
        print(
            f"{name:14s}{s['e_xy_mean']:10.2f}{s['e_xy_median']:8.2f}{s['e_xy_max']:8.2f}{s['e_theta_mean_deg']:9.2f}"
        )
    print("skipped:", run.counts)
    if args.out is not None:
        report = {
            "args": {k: str(v) for k, v in vars(args).items()},
            "config": asdict(config),
            "results": rows,
            "counts": run.counts,
        }
        args.out.parent.mkdir(parents=True, exist_ok=True)
        write_report(args.out, report)
    return 0


if __name__ == "__main__":
    sys.exit(main())
