"""What a fixed-lag smoother gives up against the whole-drive smoother.

On a synthetic drive (GNSS error a wandering bias, synthetic RSL-Net-like measurements with
wrong-place outliers), with the smoother config ``python -m rslpf.run`` uses: mean e_xy (m) of
batch Levenberg-Marquardt over the whole drive, of the online estimates (each frame's estimate
right after its ``add_frame``), and of the fixed-lag smoother's final estimates for each lag,
with its ms per frame. ``python benchmarks/fixed_lag.py [--frames 600] [--lags 10 30 60]``.
"""

from __future__ import annotations

import sys
import time
from dataclasses import replace
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from rslpf.cache import write_report  # noqa: E402
from rslpf.cli import ArgumentParser, cli_main, int_at_least, non_negative_int, output_file, positive_float  # noqa: E402
from rslpf.estimators.smoother import PoseGraphSmoother, SmootherConfig, smooth_drive  # noqa: E402
from rslpf.estimators.synthetic import (  # noqa: E402
    SyntheticDriveConfig,
    SyntheticSensorConfig,
    synthetic_drive,
    synthetic_measurements,
)
from rslpf.run import RunConfig, estimator_configs  # noqa: E402


def mean_xy_error(estimates: np.ndarray, truth: np.ndarray) -> float:
    """Mean horizontal error (m) of poses (F, 3) against the truth (F, 3)."""
    return float(np.hypot(*(np.asarray(estimates)[:, :2] - truth[:, :2]).T).mean())


def fixed_lag_rows(frames: int, lags_s: tuple[float, ...], seed: int, config: SmootherConfig) -> dict:
    """Mean e_xy of batch, online and fixed-lag smoothing (and ms per frame) on one drive."""
    rng = np.random.default_rng(seed)
    drive = synthetic_drive(SyntheticDriveConfig(n_frames=frames), rng)
    meas = synthetic_measurements(drive.poses, SyntheticSensorConfig(), rng)
    dts = np.diff(drive.timestamps.astype(np.float64)) * 1e-6
    batch = smooth_drive(drive, meas, config, covariances=False).estimates
    out = {"frames": frames, "seed": seed, "batch": mean_xy_error(batch, drive.poses), "lags": []}
    for lag in lags_s:
        sm, online = PoseGraphSmoother(replace(config, fixed_lag_s=lag), incremental=True), []
        t0 = time.perf_counter()
        for i in range(frames):
            sm.add_frame(
                drive.odometry[i], meas[i], drive.gnss[i], float(drive.gnss_sigma[i]), dts[i - 1] if i else None
            )
            online.append(sm.online_estimate())
        ms = 1e3 * (time.perf_counter() - t0) / frames
        settled, _ = sm.estimate(covariances=False)
        out["lags"].append(
            {
                "lag_s": lag,
                "online": mean_xy_error(np.array(online), drive.poses),
                "fixed_lag": mean_xy_error(settled, drive.poses),
                "ms_per_frame": ms,
            }
        )
    return out


@cli_main
def main(argv: list[str] | None = None) -> int:
    parser = ArgumentParser(prog="python benchmarks/fixed_lag.py", description=__doc__.split("\n\n")[0])
    parser.add_argument("--frames", type=int_at_least(2), default=600, help="frames of the synthetic drive (4 Hz)")
    parser.add_argument("--lags", type=positive_float, nargs="+", default=[10.0, 30.0, 60.0], help="lags (s)")
    parser.add_argument("--seed", type=non_negative_int, default=0)
    parser.add_argument("--json", type=output_file, default=None, help="write the rows as JSON here")
    args = parser.parse_args(argv)
    config = estimator_configs(RunConfig("robotcar_01", ""))[1]
    res = fixed_lag_rows(args.frames, tuple(args.lags), args.seed, config)
    print(f"{res['frames']} synthetic frames, rslpf.run's smoother config; mean e_xy (m)")
    print(f"batch, whole drive: {res['batch']:.2f}")
    for r in res["lags"]:
        print(
            f"lag {r['lag_s']:g} s: fixed-lag {r['fixed_lag']:.2f}, online {r['online']:.2f}, "
            f"{r['ms_per_frame']:.1f} ms per frame"
        )
    if args.json is not None:
        write_report(args.json, res)
    return 0


if __name__ == "__main__":
    sys.exit(main())
