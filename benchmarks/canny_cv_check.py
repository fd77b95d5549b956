"""Is the simulated world hard enough? The Canny edges + cost volume matcher on simulated pairs.

Tunes the classical matcher honestly on VALIDATION worlds of both kinds, an urban and a
highway one (a grid over blur, edge quantiles, edge spreading and the working resolution at
the paper's ground extent of 222 m; the score is the mean of the two worlds' mean e_xy), searching
the offsets RSL-Net searches (``--search-radius``; the benchmark's, not a tuning knob), then
scores it on every k-th frame of a test drive at the paper's default offsets (prior = truth +
U(+-21.66 m) in x and y, U(+-pi/8) in heading). Prints mean e_xy for the prior alone and for the
matcher. If the matcher gets under 8 m, the simulated radar is too much like the satellite image.
With ``--install`` the chosen config and geometry become the package's tuned setting for the
map's kind (``rslpf/baselines/canny_cv_tuned.json``), which ``rslpf.evaluate`` and
``benchmarks/compare.py`` use.

    python benchmarks/canny_cv_check.py [--map osm] [--drive robotcar_01] [--every 5] [--frames 200] [--install]
"""

from __future__ import annotations

import argparse
import itertools
import sys
import time
from dataclasses import asdict, replace
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))

from common import network_inputs  # noqa: E402

from rslpf.baselines.canny_cv import (  # noqa: E402
    CannyCVConfig,
    CannyCVSetting,
    install_tuned,
    localise,
    map_grey,
    setting_to_dict,
)
from rslpf.cache import write_report  # noqa: E402
from rslpf.cli import (  # noqa: E402
    ArgumentParser,
    cli_main,
    command_line,
    non_negative_int,
    output_file,
    positive_float,
    positive_int,
)
from rslpf.data.drives import VAL_SEEDS, load_drive  # noqa: E402
from rslpf.errors import ConfigError  # noqa: E402
from rslpf.evaluation.metrics import summarise  # noqa: E402
from rslpf.evaluation.perframe import draw_priors  # noqa: E402
from rslpf.net.config import get_config  # noqa: E402

EXTENT_M = 256 * 0.8665  # the paper's crop: 256 px at 0.8665 m/px
RESOLUTIONS = (0.8665, 1.3)  # working resolutions tried (m/px), at that extent


def size_for(resolution: float) -> int:
    """Crop size (px, even) covering EXTENT_M at ``resolution`` m/px."""
    return int(round(EXTENT_M / resolution / 2)) * 2


def run(drive, frames: np.ndarray, priors: np.ndarray, config: CannyCVConfig, resolution: float) -> np.ndarray:
    """Estimated poses (F, 3) for the given frames and priors, on the inputs compare.py gives the
    matcher (motion-compensated radar, crops zero-filled off the map)."""
    est = np.full((frames.size, 3), np.nan)
    size = size_for(resolution)
    for k, (f, prior) in enumerate(zip(frames, priors, strict=True)):
        radar, crop = network_inputs(
            drive, int(f), drive.scan(int(f)), prior[:2], size, resolution, drive.satellite.channels, allow_partial=True
        )
        r = localise(radar, map_grey(crop, drive.satellite.channel_names), float(prior[2]), resolution, config)
        est[k] = [prior[0] + r.offset[0], prior[1] + r.offset[1], r.heading]
    return est


@cli_main
def main(argv: list[str] | None = None) -> int:
    p = ArgumentParser(prog="python benchmarks/canny_cv_check.py", description=__doc__.split("\n\n")[0])
    p.add_argument("--drive", default="robotcar_01")
    p.add_argument("--every", type=positive_int, default=5)
    p.add_argument("--frames", type=positive_int, default=200)
    p.add_argument("--tune-frames", type=positive_int, default=30)
    p.add_argument("--seed", type=non_negative_int, default=0)
    p.add_argument(
        "--search-radius",
        type=positive_float,
        default=get_config("cpu").correlation.search_radius_m,
        help="search space |dx|, |dy| <= R (m); default RSL-Net's CPU default's, as compare.py uses",
    )
    p.add_argument("--map", choices=("imagery", "osm"), default="imagery", help="the simulated worlds' map")
    p.add_argument("--out", type=output_file, default=None, help="default benchmarks/results/canny_cv_check[_osm].json")
    p.add_argument("--install", action="store_true", help="make the chosen setting the package's for this kind of map")
    a = p.parse_args(argv)
    if a.out is None:  # the default place must be writable too
        try:
            a.out = output_file(f"benchmarks/results/canny_cv_check{'_osm' if a.map == 'osm' else ''}.json")
        except argparse.ArgumentTypeError as exc:
            raise ConfigError(f"--out (default): {exc}") from None
    rng = np.random.default_rng(a.seed)

    worlds = []
    for name in (f"urban:{VAL_SEEDS[0]}:1500", f"highway:{VAL_SEEDS[2]}"):
        val = load_drive(name, map=a.map)
        vf = np.linspace(0, len(val) - 1, a.tune_frames).round().astype(int)
        worlds.append((val, vf, draw_priors(val.poses[vf], rng, 21.66, np.pi / 8)))
    grid = itertools.product(RESOLUTIONS, (0.8, 1.5), ((0.6, 0.85), (0.8, 0.95)), (1.0, 2.5))
    base = replace(CannyCVConfig(), search_radius_m=a.search_radius)
    best, best_cfg, best_res, tuning = np.inf, base, RESOLUTIONS[0], []
    t0 = time.perf_counter()
    for res, blur, (lo, hi), spread in grid:
        cfg = replace(base, blur_sigma_px=blur, low_quantile=lo, high_quantile=hi, spread_sigma_px=spread)
        per_world = [summarise(run(val, vf, vp, cfg, res), val.poses[vf])["e_xy_mean"] for val, vf, vp in worlds]
        e = float(np.mean(per_world))
        names = [w[0].name for w in worlds]
        tuning.append(dict(resolution=res, config=asdict(cfg), e_xy_mean=dict(zip(names, per_world, strict=True))))
        print(
            f"tune: {res} m/px, blur {blur}, quantiles ({lo}, {hi}), spread {spread}: e_xy mean "
            + ", ".join(f"{w[0].name} {v:.2f}" for w, v in zip(worlds, per_world, strict=True))
            + f" m; score {e:.2f}"
        )
        if e < best:
            best, best_cfg, best_res = e, cfg, res
    print(f"tuning took {time.perf_counter() - t0:.0f} s; chosen {best_res} m/px, {best_cfg}")

    drive = load_drive(a.drive, map=a.map)
    frames = np.arange(0, len(drive), a.every)[: a.frames]
    priors = draw_priors(drive.poses[frames], rng, 21.66, np.pi / 8)
    t0 = time.perf_counter()
    est = run(drive, frames, priors, best_cfg, best_res)
    ms = 1e3 * (time.perf_counter() - t0) / frames.size
    gt = drive.poses[frames]
    prior_m, canny_m = summarise(priors, gt), summarise(est, gt)
    print(f"\n{drive.name}: {frames.size} frames (every {a.every}th), {size_for(best_res)} px at {best_res} m/px")
    for name, m in (("prior alone", prior_m), ("Canny + CV", canny_m)):
        print(
            f"  {name:<12} e_xy mean {m['e_xy_mean']:6.2f} m, median {m['e_xy_median']:6.2f} m, "
            f"e_x {m['e_x_mean']:5.2f} m, e_y {m['e_y_mean']:5.2f} m, "
            f"e_theta {m['e_theta_mean_deg']:5.2f} deg"
        )
    verdict = "too easy: make the radar more realistic" if canny_m["e_xy_mean"] < 8.0 else "hard enough (>= 8 m)"
    print(f"  {ms:.0f} ms per frame; verdict: {verdict}")
    chosen = CannyCVSetting(best_cfg, size_for(best_res), best_res, tuple(w[0].name for w in worlds))
    out = Path(a.out)
    out.parent.mkdir(parents=True, exist_ok=True)
    write_report(
        out,
        dict(
            drive=drive.name,
            frames=int(frames.size),
            every=a.every,
            seed=a.seed,
            **setting_to_dict(chosen),
            map=a.map,
            tuning=tuning,
            prior=prior_m,
            canny_cv=canny_m,
            ms_per_frame=ms,
        ),
    )
    if a.install:
        install_tuned(a.map, chosen, command_line("python benchmarks/canny_cv_check.py", argv))
        print(f"installed as the tuned setting for {a.map} maps")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
