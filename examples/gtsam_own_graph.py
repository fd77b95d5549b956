"""The RSL-Net sensor model inside your own GTSAM factor graph.

A batch pose graph built by hand from rslpf's public pieces, as a user would in their own
estimator. One Pose2 x_i per frame (world frame: east, north, heading), and
- odometry: ``BetweenFactorPose2`` with the covariance of ``rslpf.estimators.motion_model`` (Pose2
  tangent: forward, left, theta);
- each RSL-Net ``Measurement``: a max-mixture factor (``rslpf.estimators.mixture_factor``) over the
  correlation surface's peaks and its uniform floor, so that a confident peak in the wrong
  place cannot drag the graph;
- each GNSS fix: through a Gauss-Markov bias variable b_i (``rslpf.estimators.gnss_bias``), the way a
  standalone receiver's error behaves; ``--independent-fixes`` takes every fix as an
  independent ``PoseTranslationPrior2D`` instead, for comparison.
Levenberg-Marquardt solves it from the GNSS fixes with the measurements' headings. The map's
own georeferencing error is left out to keep the graph small; ``aligned_max_mixture_factor``
adds it as one more Pose2 variable, as ``rslpf.estimators.smoother`` does.

Run ``python examples/gtsam_own_graph.py`` for a synthetic drive (GNSS with a wandering bias,
synthetic measurements with wrong-place outliers), or ``python examples/gtsam_own_graph.py
--drive robotcar_01 --frames 200`` to feed it RSL-Net (``rslpf.SensorModel.pretrained()``)
measured around each frame's GNSS fix and course over ground. ``run_graph(drive,
measurements)`` takes one ``Measurement`` or None per frame.
"""

from __future__ import annotations

import argparse
import sys
from dataclasses import asdict, dataclass, field
from pathlib import Path

import gtsam
import numpy as np

from rslpf.cache import write_report
from rslpf.cli import (
    ArgumentParser,
    cli_main,
    existing_file,
    float_in,
    non_negative_int,
    output_file,
    positive_float,
    positive_int,
)
from rslpf.data.drive import Drive
from rslpf.errors import ShapeError
from rslpf.estimators.gnss import valid_fix
from rslpf.estimators.gnss_bias import GnssBias, biased_fix_factor, gauss_markov_factor
from rslpf.estimators.mixture_factor import max_mixture_factor, mixture_components
from rslpf.estimators.motion_model import MotionNoise, MotionResolver, odometry_covariance
from rslpf.estimators.synthetic import (
    SyntheticDriveConfig,
    SyntheticSensorConfig,
    synthetic_drive,
    synthetic_measurements,
)
from rslpf.evaluation.metrics import summarise
from rslpf.geometry import compose
from rslpf.sensor.measurement import Measurement


def X(i: int) -> int:  # noqa: N802 (GTSAM's naming of symbol shorthands)
    """Key of frame i's pose."""
    return gtsam.symbol("x", i)


def B(i: int) -> int:  # noqa: N802
    """Key of frame i's GNSS bias."""
    return gtsam.symbol("b", i)


@dataclass(frozen=True)
class GraphConfig:
    """The graph's models: odometry noise, the measurements' likelihood exponent (tempering
    errors correlated between frames) and floors (m, rad), the receiver's bias model (None:
    independent fixes) with a scale on the fixes' white sigma, and a weak prior on the first
    pose about its initial guess (m, rad) so that the graph is well posed from the start."""

    motion: MotionNoise = field(default_factory=MotionNoise)
    likelihood_exponent: float = 0.5
    min_sigma_xy: float = 0.3
    min_sigma_theta: float = float(np.radians(0.3))
    gnss_bias: GnssBias | None = field(default_factory=GnssBias)
    gnss_sigma_scale: float = 1.0
    first_pose_sigmas: tuple[float, float, float] = (10.0, 10.0, 0.5)


@dataclass(frozen=True)
class GraphRun:
    """Optimised poses (F, 3) (world frame), GNSS biases (F, 2) (east, north, m; NaN at frames
    without a fix or without the bias model) and counts of the factors added and skipped."""

    estimates: np.ndarray
    biases: np.ndarray
    counts: dict[str, int]


def initial_guess(drive: Drive, measurements: list[Measurement | None], motion: MotionNoise) -> np.ndarray:
    """(F, 3) starting poses: each GNSS fix with the measurement's heading (else the course
    over ground), the previous guess moved by the odometry where either is missing."""
    course, dts = drive.gnss_course(), np.diff(drive.timestamps.astype(np.float64)) * 1e-6
    resolver, guess, previous = MotionResolver(motion), np.zeros((len(drive), 3)), None
    for i in range(len(drive)):
        moved = None if previous is None else compose(previous, resolver.resolve(drive.odometry[i], dts[i - 1]).delta)
        m = measurements[i]
        heading = m.heading if m is not None and np.isfinite(m.heading) else course[i]
        if not np.isfinite(heading):
            heading = moved[2] if moved is not None else 0.0
        if valid_fix(drive.gnss[i], drive.gnss_sigma[i]):
            guess[i] = [drive.gnss[i, 0], drive.gnss[i, 1], heading]
        elif moved is not None:
            guess[i] = moved
        elif m is not None and np.all(np.isfinite(m.pose)):
            guess[i] = m.pose
        else:
            raise ShapeError(f"{drive.name}: frame {i} has neither a GNSS fix nor a measurement to start from")
        previous = guess[i]
    return guess


def build_graph(
    drive: Drive, measurements: list[Measurement | None], config: GraphConfig
) -> tuple[gtsam.NonlinearFactorGraph, gtsam.Values, dict[str, int]]:
    """The factor graph, its initial values and counts of what went in."""
    n = len(drive)
    if len(measurements) != n:
        raise ShapeError(f"{drive.name}: {len(measurements)} measurements for {n} frames")
    graph, values = gtsam.NonlinearFactorGraph(), gtsam.Values()
    counts = dict.fromkeys(
        (
            "odometry_missing",
            "odometry_spike",
            "measurement",
            "measurement_none",
            "measurement_nan",
            "gnss",
            "gnss_outage",
        ),
        0,
    )
    guess = initial_guess(drive, measurements, config.motion)
    for i in range(n):
        values.insert(X(i), gtsam.Pose2(*guess[i]))
    graph.add(
        gtsam.PriorFactorPose2(
            X(0), gtsam.Pose2(*guess[0]), gtsam.noiseModel.Diagonal.Sigmas(np.array(config.first_pose_sigmas))
        )
    )

    resolver, dts = MotionResolver(config.motion), np.diff(drive.timestamps.astype(np.float64)) * 1e-6
    for i in range(1, n):
        motion = resolver.resolve(drive.odometry[i], dts[i - 1])
        if motion.status != "ok":
            counts[f"odometry_{motion.status}"] += 1  # moved by the motion model's default, inflated noise
        noise = gtsam.noiseModel.Gaussian.Covariance(odometry_covariance(motion, config.motion, tangent=True))
        graph.add(gtsam.BetweenFactorPose2(X(i - 1), X(i), gtsam.Pose2(*motion.delta), noise))

    for i, m in enumerate(measurements):
        if m is None:
            counts["measurement_none"] += 1
        elif not (np.all(np.isfinite(m.pose)) and np.all(np.isfinite(m.covariance()))):
            counts["measurement_nan"] += 1
        else:
            comps = mixture_components(m, config.likelihood_exponent, config.min_sigma_xy, config.min_sigma_theta)
            graph.add(max_mixture_factor(X(i), comps))
            counts["measurement"] += 1

    bias, times = config.gnss_bias, (drive.timestamps - drive.timestamps[0]).astype(np.float64) * 1e-6
    last_fix: int | None = None
    for i in range(n):
        if not valid_fix(drive.gnss[i], drive.gnss_sigma[i]):
            counts["gnss_outage"] += 1
            continue
        counts["gnss"] += 1
        fix, sigma = np.asarray(drive.gnss[i], np.float64), float(drive.gnss_sigma[i])
        if bias is None:
            noise = gtsam.noiseModel.Isotropic.Sigma(2, sigma * config.gnss_sigma_scale)
            graph.add(gtsam.PoseTranslationPrior2D(X(i), gtsam.Point2(*fix), noise))
            continue
        if last_fix is None:
            graph.add(gtsam.PriorFactorPoint2(B(i), np.zeros(2), gtsam.noiseModel.Isotropic.Sigma(2, bias.sigma_m)))
        else:
            graph.add(gauss_markov_factor(B(last_fix), B(i), *bias.link(times[i] - times[last_fix])))
        white = gtsam.noiseModel.Isotropic.Sigma(2, bias.white_sigma(sigma) * config.gnss_sigma_scale)
        graph.add(biased_fix_factor(X(i), B(i), fix, white))
        values.insert(B(i), np.zeros(2))
        last_fix = i
    return graph, values, counts


def run_graph(drive: Drive, measurements: list[Measurement | None], config: GraphConfig | None = None) -> GraphRun:
    """Build the graph of ``drive`` with one Measurement (or None) per frame and solve it."""
    config = config or GraphConfig()
    graph, values, counts = build_graph(drive, measurements, config)
    params = gtsam.LevenbergMarquardtParams()
    params.setMaxIterations(100)
    result = gtsam.LevenbergMarquardtOptimizer(graph, values, params).optimize()
    n = len(drive)
    estimates = np.array([[p.x(), p.y(), p.theta()] for p in (result.atPose2(X(i)) for i in range(n))])
    biases = np.full((n, 2), np.nan)
    for i in range(n):
        if result.exists(B(i)):
            biases[i] = result.atPoint2(B(i))
    return GraphRun(estimates, biases, counts)


def synthetic_inputs(frames: int, seed: int, outlier_rate: float) -> tuple[Drive, list[Measurement | None], GnssBias]:
    """A synthetic drive (its GNSS error a Gauss-Markov bias plus white noise), open-loop
    synthetic measurements, and the drive's bias model."""
    rng = np.random.default_rng(seed)
    drive_config = SyntheticDriveConfig(n_frames=frames)
    drive = synthetic_drive(drive_config, rng)
    sensor = SyntheticSensorConfig(outlier_rate=outlier_rate)
    bias = GnssBias(drive_config.gnss_bias_sigma_m, drive_config.gnss_bias_tau_s)
    return drive, list(synthetic_measurements(drive.poses, sensor, rng)), bias


def _parser() -> ArgumentParser:
    """The command line; options are checked while parsing (one ``error:`` line, status 2)."""
    parser = ArgumentParser(prog="python examples/gtsam_own_graph.py", description=__doc__.split("\n\n")[0])
    parser.add_argument("--frames", type=_frame_count, default=400, help="frames of the drive (4 Hz; 1 to 10000)")
    parser.add_argument("--seed", type=non_negative_int, default=0, help="seed of the synthetic drive and measurements")
    parser.add_argument(
        "--outlier-rate",
        type=float_in(0.0, 1.0, high_closed=False),
        default=0.1,
        help="share of wrong-place synthetic measurements, in [0, 1)",
    )
    parser.add_argument("--independent-fixes", action="store_true", help="every fix an independent prior, no bias")
    parser.add_argument(
        "--gnss-sigma-scale", type=positive_float, default=1.0, help="scale (> 0) on the fixes' (white) sigma"
    )
    parser.add_argument("--out", type=output_file, default=None, help="write results and config as JSON here")
    parser.add_argument("--drive", default=None, help="use this rslpf drive and RSL-Net instead of synthetic data")
    parser.add_argument("--weights", type=existing_file, default=None, help="RSL-Net checkpoint for --drive")
    return parser


def _frame_count(text: str) -> int:
    """An argparse type: frames in [1, 10000] (every measurement's surface is kept, ~130 KB each)."""
    value = positive_int(text)
    if value > 10_000:
        raise argparse.ArgumentTypeError(f"must be at most 10000 (each frame's surface is kept), got {text!r}")
    return value


@cli_main
def main(argv: list[str] | None = None) -> int:
    args = _parser().parse_args(argv)
    if args.drive:
        sys.path.insert(0, str(Path(__file__).resolve().parent))
        from ekf_filterpy import sensor_inputs

        weights = None if args.weights is None else str(args.weights)
        drive, measurements = sensor_inputs(args.drive, args.frames, weights)
        bias = GnssBias()  # a standalone receiver's usual figures, as rslpf.run
    else:
        drive, measurements, bias = synthetic_inputs(args.frames, args.seed, args.outlier_rate)
    config = GraphConfig(gnss_bias=None if args.independent_fixes else bias, gnss_sigma_scale=args.gnss_sigma_scale)
    run = run_graph(drive, measurements, config)
    raw = np.array([m.pose if m is not None else np.full(3, np.nan) for m in measurements])
    gnss = np.column_stack([drive.gnss, drive.gnss_course()])
    rows = {
        "gnss": summarise(gnss, drive.poses),
        "measurements": summarise(raw, drive.poses),
        "graph": summarise(run.estimates, drive.poses),
    }
    print(f"{'':14s}{'e_xy mean':>10s}{'median':>8s}{'max':>8s}{'e_theta':>9s}")
    for name, s in rows.items():
        values = (s["e_xy_mean"], s["e_xy_median"], s["e_xy_max"], s["e_theta_mean_deg"])
        cells = zip(values, (10, 8, 8, 9), strict=True)
        print(f"{name:14s}" + "".join(f"{'-' if v is None else f'{v:.2f}':>{w}s}" for v, w in cells))
    print("factors:", run.counts)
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
