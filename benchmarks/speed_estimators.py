"""Timing of the estimators on a synthetic drive (CPU, no network).

    python benchmarks/speed_estimators.py --particles 2000 --frames 200

Prints microseconds per call (min and median over --repeats) of the particle filter's
steps (predict, the filter's own share of update, the measurement's log_likelihood alone,
GNSS update, estimate, resample) and milliseconds per drive of the smoother (batch
Levenberg-Marquardt with marginals, iSAM2 frame by frame) and of the example EKF. The
measurement's cost is reported apart: it belongs to the sensor model, not the filter.
"""

from __future__ import annotations

import argparse
import dataclasses
import importlib.util
import json
import statistics
import sys
import time
from collections.abc import Callable
from pathlib import Path

import numpy as np

from rslpf.estimators.filter import ParticleFilter, ParticleFilterConfig
from rslpf.estimators.smoother import SmootherConfig, smooth_drive
from rslpf.estimators.synthetic import (
    SyntheticDriveConfig,
    SyntheticSensorConfig,
    synthetic_drive,
    synthetic_measurements,
)


def time_us(fn: Callable[[], object], repeats: int, warmup: int = 3) -> tuple[float, float]:
    """(min, median) wall time of fn in microseconds."""
    for _ in range(warmup):
        fn()
    out = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        fn()
        out.append((time.perf_counter() - t0) * 1e6)
    return min(out), statistics.median(out)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--particles", type=int, default=2000)
    parser.add_argument("--frames", type=int, default=200, help="frames of the synthetic drive")
    parser.add_argument("--repeats", type=int, default=200)
    parser.add_argument("--seed", type=int, default=0)
    args = parser.parse_args(argv)

    rng = np.random.default_rng(args.seed)
    drive = synthetic_drive(SyntheticDriveConfig(n_frames=args.frames), rng)
    meas = synthetic_measurements(drive.poses, SyntheticSensorConfig(), rng)
    config = ParticleFilterConfig(n_particles=args.particles)
    pf = ParticleFilter(config)
    pf.initialise(drive.gnss[0], 3.0, drive.poses[0, 2], 0.1, rng)
    odo, m = drive.odometry[10], meas[10]
    particles, log_weights = pf.particles.copy(), pf.log_weights.copy()

    def reset() -> None:
        pf.particles, pf.log_weights = particles.copy(), log_weights.copy()

    def step() -> None:
        pf.predict(odo, rng)
        pf.update(m)

    def resample() -> None:
        reset()
        pf.log_weights = log_weights + m.log_likelihood(particles)  # forces an ESS below N/2
        pf.log_weights -= np.logaddexp.reduce(pf.log_weights)
        pf.resample_if_needed(rng)

    rows: dict[str, tuple[float, float]] = {}
    rows["predict"] = time_us(lambda: pf.predict(odo, rng), args.repeats)
    rows["update (with measurement)"] = time_us(lambda: pf.update(m), args.repeats)
    rows["measurement.log_likelihood"] = time_us(lambda: m.log_likelihood(pf.particles), args.repeats)
    rows["predict + update"] = time_us(step, args.repeats)
    rows["update_gnss"] = time_us(lambda: pf.update_gnss(drive.gnss[10], 3.0), args.repeats)
    rows["estimate"] = time_us(pf.estimate, args.repeats)
    rows["reset + resample"] = time_us(resample, args.repeats)
    rows["reset only"] = time_us(reset, args.repeats)
    print(f"particle filter, N = {args.particles} (microseconds per call)")
    print(f"{'':32s}{'min':>10s}{'median':>10s}")
    for name, (lo, med) in rows.items():
        print(f"{name:32s}{lo:10.1f}{med:10.1f}")
    # The filter's own cost: minima (the least disturbed runs on a shared machine).
    own = rows["predict + update"][0] - rows["measurement.log_likelihood"][0]
    print(f"{'predict + update - likelihood':32s}{own:10.1f}")

    per_drive: dict[str, float] = {}
    for label, incremental in (
        ("smoother batch LM + marginals", False),
        ("smoother iSAM2 + marginals", True),
    ):
        t0 = time.perf_counter()
        smooth_drive(drive, meas, SmootherConfig(), incremental=incremental)
        per_drive[label] = (time.perf_counter() - t0) * 1e3
    spec = importlib.util.spec_from_file_location(
        "ekf_filterpy", Path(__file__).parents[1] / "examples" / "ekf_filterpy.py"
    )
    if spec is not None and spec.loader is not None:
        ekf = importlib.util.module_from_spec(spec)
        sys.modules["ekf_filterpy"] = ekf
        spec.loader.exec_module(ekf)
        t0 = time.perf_counter()
        ekf.run_ekf(drive, meas)
        per_drive["example EKF"] = (time.perf_counter() - t0) * 1e3
    print(f"\nper drive of {args.frames} frames (milliseconds; ms per frame)")
    for name, ms in per_drive.items():
        print(f"{name:32s}{ms:10.1f}{ms / args.frames:10.2f}")
    print("\nconfig:", json.dumps({"args": vars(args), "filter": dataclasses.asdict(config)}, default=str))
    return 0


if __name__ == "__main__":
    sys.exit(main())
