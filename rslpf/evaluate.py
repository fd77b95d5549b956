"""Per-frame RSL-Net evaluation as in the paper: ``python -m rslpf.evaluate --drive robotcar_01``.

Every ``--every``-th frame (default 5), the prior is the truth plus a position offset uniform
in [-21.66, 21.66] m in x and y and a heading offset uniform in [-pi/8, pi/8] (seeded). Two
passes: predictions are exported to ``DIR/predictions.npz``, then scored into
``DIR/metrics.json`` (the paper's Table I columns and the ratio under thresholds). Figures
like the paper's Figure 1 go to ``DIR/frame_*.png``.
"""

from __future__ import annotations

import argparse
import time
from dataclasses import asdict, dataclass
from pathlib import Path

import numpy as np

from .cache import write_report
from .cli import cli_main
from .data.drive import frame_velocity
from .errors import RslpfError
from .evaluation.metrics import format_table
from .evaluation.perframe import THRESHOLDS_M, draw_priors, figures, predict, score
from .maps.alignment import known_map_alignment
from .net.rescore import HEADING_MODE_HELP

__all__ = [
    "EvalConfig",
    "draw_priors",
    "predict",
    "score",
    "figures",
    "format_table",
    "frame_velocity",
    "main",
    "THRESHOLDS_M",
]


@dataclass(frozen=True)
class EvalConfig:
    """What an evaluation ran with (written beside its outputs)."""

    drive: str
    out: str
    weights: str | None = None
    every: int = 5
    frames: int = 0  # 0: all frames (every ``every``-th)
    seed: int = 0
    max_offset_m: float = 21.66
    max_heading_offset_rad: float = float(np.pi / 8)
    figures: int = 4
    device: str = "cpu"
    satellite: str | None = None
    batch_size: int = 4
    heading_mode: str | None = None  # HeadingMode key; None: the weights' default


def parse_args(argv: list[str] | None) -> EvalConfig:
    p = argparse.ArgumentParser(prog="python -m rslpf.evaluate", description=__doc__.split("\n\n")[0])
    p.add_argument("--drive", default="robotcar_01", help="built-in name, urban:SEED, highway:SEED, or a folder")
    p.add_argument("--out", default=None, help="output folder (default runs/eval-<drive>-<time>)")
    p.add_argument("--weights", default=None, help="checkpoint (default: the shipped weights)")
    p.add_argument("--every", type=int, default=5)
    p.add_argument("--frames", type=int, default=0, help="evaluate at most N frames (0: all)")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--max-offset", type=float, default=21.66, help="prior position offset bound (m)")
    p.add_argument("--figures", type=int, default=4)
    p.add_argument("--device", default="cpu")
    p.add_argument("--satellite", default=None, help="overhead imagery for a real drive folder")
    p.add_argument("--batch-size", type=int, default=4)
    p.add_argument("--heading-mode", default=None, help=HEADING_MODE_HELP)
    a = p.parse_args(argv)
    out = a.out or f"runs/eval-{a.drive.replace(':', '_').replace('/', '_')}-{time.strftime('%Y%m%d-%H%M%S')}"
    return EvalConfig(
        drive=a.drive,
        out=out,
        weights=a.weights,
        every=a.every,
        frames=a.frames,
        seed=a.seed,
        max_offset_m=a.max_offset,
        figures=a.figures,
        device=a.device,
        satellite=a.satellite,
        batch_size=a.batch_size,
        heading_mode=a.heading_mode,
    )


@cli_main
def main(argv: list[str] | None = None) -> int:
    cfg = parse_args(argv)
    from .data.drives import load_drive
    from .sensor.model import SensorModel

    out = Path(cfg.out)
    out.mkdir(parents=True, exist_ok=True)
    write_report(out / "config.json", asdict(cfg))
    drive = load_drive(cfg.drive, satellite=cfg.satellite)
    if drive.satellite is None:
        raise RslpfError(f"{cfg.drive}: no overhead imagery; pass --satellite")
    sensor = SensorModel.pretrained(cfg.weights, device=cfg.device, heading_mode=cfg.heading_mode)
    frames = np.arange(0, len(drive), cfg.every)
    if cfg.frames:
        frames = frames[: cfg.frames]
    rng = np.random.default_rng(cfg.seed)
    priors = draw_priors(drive.poses[frames], rng, cfg.max_offset_m, cfg.max_heading_offset_rad)
    pred_path = out / "predictions.npz"
    pred = predict(drive, sensor, frames, priors, cfg.batch_size)
    np.savez(pred_path, **pred)
    metrics = score(dict(np.load(pred_path)), drive.poses, known_map_alignment(drive.satellite))
    metrics.update(
        drive=drive.name,
        seed=cfg.seed,
        weights=str(cfg.weights or "shipped"),
        heading_mode=sensor.heading_mode.key,
        sensor_meta={k: v for k, v in sensor.meta.items() if k != "history"},
    )
    write_report(out / "metrics.json", metrics)
    figures(drive, sensor, pred, out, cfg.figures)
    print(
        f"{drive.name}: every {cfg.every}th frame, {metrics['frames']} frames, prior seed {cfg.seed}, "
        f"{sensor.heading_mode.describe()}"
    )
    prior = {**metrics["prior"], "within_2m": None, "within_5m": None}
    rows = {"prior (no localisation)": prior, "RSL-Net": metrics}
    if "map_frame" in metrics:
        rows["RSL-Net, map's frame"] = metrics["map_frame"]
    print(format_table(rows))
    if "map_frame" in metrics:
        print("map's frame: against the truth as the simulated map shows it (its georeferencing error taken out)")
    print(f"ms per localisation: {metrics['ms_per_localisation']:.1f}")
    print(f"wrote {out}/metrics.json")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
