"""Is the simulated world hard enough? The Canny edges + cost volume matcher on simulated pairs.

Tunes the classical matcher honestly on a VALIDATION world (a small grid over blur, edge
quantiles and edge spreading), then scores it on every k-th frame of the urban test drive at
the paper's default offsets (prior = truth + U(+-21.66 m) in x and y, U(+-pi/8) in heading;
256 px at 0.8665 m/px). Prints mean e_xy for the prior alone and for the matcher. If the
matcher gets under 8 m, the simulated radar is too much like the satellite image.

    python benchmarks/canny_cv_check.py [--drive robotcar_01] [--every 5] [--frames 200]
"""

from __future__ import annotations

import argparse
import itertools
import json
import time
from dataclasses import asdict, replace
from pathlib import Path

import numpy as np

from rslpf.baselines.canny_cv import CannyCVConfig, localise
from rslpf.data.drives import VAL_SEEDS, load_drive
from rslpf.data.pairs import cartesian_radar
from rslpf.evaluate import draw_priors
from rslpf.metrics import summarise

SIZE, RES = 256, 0.8665


def run(drive, frames: np.ndarray, priors: np.ndarray, config: CannyCVConfig) -> np.ndarray:
    """Estimated poses (F, 3) for the given frames and priors."""
    est = np.full((frames.size, 3), np.nan)
    for k, (f, prior) in enumerate(zip(frames, priors, strict=True)):
        radar = cartesian_radar(drive, int(f), SIZE, RES)
        crop = drive.satellite.crop(prior[:2], SIZE, RES, allow_partial=True).image
        r = localise(radar, crop, float(prior[2]), RES, config)
        est[k] = [prior[0] + r.offset[0], prior[1] + r.offset[1], r.heading]
    return est


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--drive", default="robotcar_01")
    p.add_argument("--every", type=int, default=5)
    p.add_argument("--frames", type=int, default=200)
    p.add_argument("--tune-frames", type=int, default=30)
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--out", default="benchmarks/results/canny_cv_check.json")
    a = p.parse_args()
    rng = np.random.default_rng(a.seed)

    val = load_drive(f"urban:{VAL_SEEDS[0]}:1500")
    vf = np.linspace(0, len(val) - 1, a.tune_frames).round().astype(int)
    vp = draw_priors(val.poses[vf], rng, 21.66, np.pi / 8)
    grid = itertools.product((0.8, 1.5), ((0.6, 0.85), (0.8, 0.95)), (1.0, 2.5))
    best, best_cfg = np.inf, CannyCVConfig()
    t0 = time.perf_counter()
    for blur, (lo, hi), spread in grid:
        cfg = replace(
            CannyCVConfig(), blur_sigma_px=blur, low_quantile=lo, high_quantile=hi, spread_sigma_px=spread
        )
        e = summarise(run(val, vf, vp, cfg), val.poses[vf])["e_xy_mean"]
        print(
            f"tune on {val.name}: blur {blur}, quantiles ({lo}, {hi}), spread {spread}: e_xy mean {e:.2f} m"
        )
        if e < best:
            best, best_cfg = e, cfg
    print(f"tuning took {time.perf_counter() - t0:.0f} s; chosen {best_cfg}")

    drive = load_drive(a.drive)
    frames = np.arange(0, len(drive), a.every)[: a.frames]
    priors = draw_priors(drive.poses[frames], rng, 21.66, np.pi / 8)
    t0 = time.perf_counter()
    est = run(drive, frames, priors, best_cfg)
    ms = 1e3 * (time.perf_counter() - t0) / frames.size
    gt = drive.poses[frames]
    prior_m, canny_m = summarise(priors, gt), summarise(est, gt)
    print(f"\n{drive.name}: {frames.size} frames (every {a.every}th), {SIZE} px at {RES} m/px")
    for name, m in (("prior alone", prior_m), ("Canny + CV", canny_m)):
        print(f"  {name:<12} e_xy mean {m['e_xy_mean']:6.2f} m, median {m['e_xy_median']:6.2f} m, "
              f"e_x {m['e_x_mean']:5.2f} m, e_y {m['e_y_mean']:5.2f} m, "
              f"e_theta {m['e_theta_mean_deg']:5.2f} deg")  # fmt: skip
    verdict = (
        "too easy: make the radar more realistic" if canny_m["e_xy_mean"] < 8.0 else "hard enough (>= 8 m)"
    )
    print(f"  {ms:.0f} ms per frame; verdict: {verdict}")
    out = Path(a.out)
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(json.dumps(dict(drive=drive.name, frames=int(frames.size), every=a.every, seed=a.seed,
                                   config=asdict(best_cfg), tuned_on=val.name, prior=prior_m, canny_cv=canny_m,
                                   ms_per_frame=ms), indent=2))  # fmt: skip


if __name__ == "__main__":
    main()
