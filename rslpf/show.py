"""Look at a drive by eye: ``python -m rslpf.show --drive robotcar_01 --frame 100 --out frame.png``.

The frame figure shows the north-up satellite crop at the ground-truth pose, the radar scan
in polar and in Cartesian form, and the radar rotated north-up and overlaid (red) on the
crop, so that the alignment can be checked by eye. ``--tracks`` also writes the whole drive's
ground-truth and GNSS tracks over the map. ``--map`` picks the map: for a simulated drive
``imagery`` (default) or ``osm``, for a real one a file (imagery or an OpenStreetMap extract).
"""

from __future__ import annotations

import argparse
import logging
from pathlib import Path

import numpy as np

from .cache import atomic_path
from .cli import (
    ArgumentParser,
    cli_main,
    existing_file,
    existing_folder,
    int_at_least,
    non_negative_int,
    output_file,
    positive_float,
)
from .data.arguments import loader_kwargs, map_argument, with_cli_hint
from .errors import ConfigError, OutsideMapError, RslpfError

__all__ = ["frame_figure", "png_file", "main"]

log = logging.getLogger(__name__)


def overlay(picture: np.ndarray, radar_north_up: np.ndarray, gain: float = 3.0) -> np.ndarray:
    """(N, N, 3) RGB: a map picture (N, N[, 3], ``MapRaster.preview``) in grey with the radar's
    returns in red on top."""
    grey = picture.mean(-1) if picture.ndim == 3 else picture
    r = np.clip(radar_north_up * gain, 0, 1)
    out = np.stack([grey * 0.6, grey * 0.6, grey * 0.6], -1)
    out[..., 0] = np.maximum(out[..., 0], r)
    out[..., 1] *= 1 - r
    out[..., 2] *= 1 - r
    return out


def frame_figure(drive, frame: int, out: str | Path, size: int = 256, resolution: float = 0.8665) -> Path:
    """The four-panel check of one frame (see the module docstring), written as a PNG to ``out``
    exactly (atomically, whatever its suffix); returns that path."""
    import matplotlib.pyplot as plt

    from .data.drive import frame_velocity
    from .radar.scan import polar_to_cartesian, rotate_north_up

    if drive.satellite is None:
        raise RslpfError(f"{drive.name}: no satellite map to show the radar against")
    if not 0 <= frame < len(drive):
        raise RslpfError(f"{drive.name}: frame {frame} out of range (0..{len(drive) - 1})")
    pose = drive.poses[frame]
    scan = drive.scan(frame)
    vel = frame_velocity(drive, frame)
    if vel is not None and not np.all(np.isfinite(vel)):
        vel = None
    cart = polar_to_cartesian(scan, size, resolution, velocity=vel).image
    crop = drive.satellite.crop(pose[:2], size, resolution, allow_partial=True).image
    north_up = rotate_north_up(cart, float(pose[2]))
    fig, axes = plt.subplots(1, 4, figsize=(17, 4.6))
    axes[0].imshow(drive.satellite.preview(crop), cmap="gray")
    axes[0].set_title(f"{drive.satellite.kind} crop (north up)")
    axes[1].imshow(np.clip(scan.power * 3, 0, 1), aspect="auto", cmap="gray", extent=(0, scan.max_range, 360, 0))
    axes[1].set_title("radar, polar (azimuth vs range)")
    axes[1].set_xlabel("range (m)")
    axes[1].set_ylabel("azimuth (deg, clockwise)")
    axes[2].imshow(np.clip(cart * 3, 0, 1), cmap="gray")
    axes[2].set_title("radar, Cartesian (forward up)")
    axes[3].imshow(overlay(drive.satellite.preview(crop), north_up))
    axes[3].set_title("radar (red) on the crop at the true pose")
    for ax in (axes[0], axes[2], axes[3]):
        ax.set_axis_off()
    fig.suptitle(
        f"{drive.name} frame {frame}: pose ({pose[0]:.1f}, {pose[1]:.1f}) m, heading "
        f"{np.degrees(pose[2]):.1f} deg; {size} px at {resolution:g} m/px",
        fontsize=10,
    )
    fig.tight_layout()
    out = Path(out)
    with atomic_path(out) as tmp:
        fig.savefig(tmp, dpi=100, format="png")
    plt.close(fig)
    return out


def png_file(text: str) -> Path:
    """An ``output_file`` whose name ends in .png (the figures are PNGs)."""
    path = output_file(text)
    if path.suffix.lower() != ".png":
        raise argparse.ArgumentTypeError(f"{text!r}: the figure is written as PNG; name it *.png")
    return path


def _parser() -> ArgumentParser:
    """The command line; every option is checked while parsing (``rslpf.cli``'s validators)."""
    p = ArgumentParser(prog="python -m rslpf.show", description=__doc__.split("\n\n")[0])
    p.add_argument("--drive", default="robotcar_01", help="built-in name, urban:SEED, highway:SEED, or a folder")
    p.add_argument("--frame", type=non_negative_int, default=100, help="the frame to show (0 .. frames - 1)")
    p.add_argument("--out", type=png_file, default="frame.png", help="the frame figure (*.png)")
    p.add_argument("--tracks", type=png_file, default=None, help="also write the drive's tracks over the map (*.png)")
    p.add_argument(
        "--map",
        type=map_argument,
        default=None,
        help="the map: imagery or osm (a simulated drive), or a map file (.osm/.pbf or imagery; a real drive)",
    )
    p.add_argument("--size", type=int_at_least(8), default=256, help="crop and radar image size (px, >= 8)")
    p.add_argument("--resolution", type=positive_float, default=0.8665, help="m/px")
    p.add_argument(
        "--satellite", type=existing_file, default=None, help="overhead imagery for a real drive folder (as --map FILE)"
    )
    p.add_argument("--extrinsics", type=existing_folder, default=None, help="an Oxford drive's extrinsics folder")
    p.add_argument("--allow-partial", action="store_true", help="a drive folder's map may cover only part of the drive")
    return p


@cli_main
def main(argv: list[str] | None = None) -> int:
    a = _parser().parse_args(argv)
    if a.map and a.satellite:
        raise ConfigError("--map and --satellite both name a map; give one")
    map_source = a.map or (None if a.satellite is None else str(a.satellite))
    kw = loader_kwargs(a.drive, None if a.extrinsics is None else str(a.extrinsics), a.allow_partial, map_source)
    from .data.drives import load_drive
    from .evaluation.plots import trajectory_figure

    try:
        drive = load_drive(a.drive, map=map_source, **kw)
    except OutsideMapError as exc:
        raise with_cli_hint(exc) from None
    if drive.satellite is None:
        raise ConfigError(f"{a.drive}: no map; pass --map (imagery or an OpenStreetMap file)")
    if a.frame >= len(drive):
        raise ConfigError(f"--frame {a.frame}: {drive.name} has frames 0 to {len(drive) - 1}")
    path = frame_figure(drive, a.frame, a.out, a.size, a.resolution)
    print(f"wrote {path}")
    if a.tracks:
        tracks = {"ground truth": drive.poses, "GNSS": drive.gnss}
        title = f"{drive.name}: {drive.length_m:.0f} m, {len(drive)} frames"
        with atomic_path(a.tracks) as tmp:
            trajectory_figure(drive.satellite, tracks, tmp, title)
        print(f"wrote {a.tracks}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
