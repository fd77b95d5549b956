"""What the command lines that take a drive and its map share: ``--map``, ``--drive`` folders
and their loaders' keywords, ``--heading-mode``, ``.npz`` outputs, output folders that vanish
when the command fails, and priors whose crop leaves the map.

Used by ``rslpf.run``, ``rslpf.evaluate``, ``rslpf.show``, ``rslpf.calibrate``, ``rslpf.export``,
``rslpf.evaluation.real_street`` and ``rslpf.data.bank`` (which re-exports them, their home
before); the command lines of the top layer may not import each other, so these live here, below
them.
"""

from __future__ import annotations

import argparse
import contextlib
import shutil
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import numpy as np

from ..cli import output_file
from ..errors import ConfigError, OutsideMapError, RslpfError
from .drive import Drive

__all__ = [
    "made_folder",
    "map_argument",
    "heading_mode_argument",
    "npz_file",
    "map_kind_of",
    "is_drive_folder",
    "loader_kwargs",
    "with_cli_hint",
    "check_priors_on_map",
]


@contextlib.contextmanager
def made_folder(path: str | Path) -> Iterator[Path]:
    """Create the output folder ``path`` (and its missing parents) for the block. When the block
    fails with an RslpfError or is interrupted, what this created is removed again: the folder
    with what was written into it, and the parents it made where they are empty. A folder that
    existed before is never removed."""
    path = Path(path)
    made: list[Path] = []
    p = path
    while not p.exists() and p.parent != p:
        made.append(p)
        p = p.parent
    path.mkdir(parents=True, exist_ok=True)
    try:
        yield path
    except (RslpfError, KeyboardInterrupt):
        if made:
            shutil.rmtree(made[0], ignore_errors=True)
            for parent in made[1:]:
                with contextlib.suppress(OSError):
                    parent.rmdir()
        raise


def map_argument(text: str) -> str:
    """``--map``: imagery or osm (the map a simulated drive renders), or an existing map file."""
    from .maps import MAP_CHOICES

    if text in MAP_CHOICES:
        return text
    path = Path(text).expanduser()
    if path.is_file():
        return str(path)
    why = "a folder" if path.is_dir() else "no such file"
    raise argparse.ArgumentTypeError(f"{text!r} is neither {' nor '.join(MAP_CHOICES)} nor a map file ({why})")


def heading_mode_argument(text: str) -> str:
    """``--heading-mode``: a HeadingMode key (argmax, topK, argmax+volume, topK+volume)."""
    from ..net.rescore import HeadingMode

    try:
        return HeadingMode.parse(text).key
    except ConfigError as exc:
        raise argparse.ArgumentTypeError(str(exc)) from None


def map_kind_of(map_source: str | None) -> str:
    """The kind of map ``--map`` names (imagery or osm), known before it is loaded."""
    from .maps import MAP_CHOICES, is_osm_path

    if map_source is None:
        return "imagery"
    if map_source in MAP_CHOICES:
        return map_source
    return "osm" if is_osm_path(map_source) else "imagery"


def is_drive_folder(name: str) -> bool:
    """Whether ``--drive`` names a dataset folder (not a built-in or simulated drive)."""
    from .drives import BUILTIN_DRIVES

    simulated = name in BUILTIN_DRIVES or name.split(":")[0] in ("urban", "highway")
    return not simulated and Path(name).expanduser().is_dir()


def loader_kwargs(drive: str, extrinsics: str | None, allow_partial: bool, map_source: str | None) -> dict:
    """The folder loaders' keywords of a command line (``--extrinsics``, ``--allow-partial``);
    ConfigError, before anything is loaded, for what no loader takes: a drive folder without a
    map file, or with a simulated drive's map kind; extrinsics for anything but an Oxford folder."""
    from .maps import MAP_CHOICES

    folder = is_drive_folder(drive)
    if folder and not map_source:
        raise ConfigError(f"--drive {drive}: a real drive needs its map; pass --map (imagery or an OpenStreetMap file)")
    if folder and map_source in MAP_CHOICES:
        raise ConfigError(f"--map {map_source}: a real drive's map is a file (.osm/.pbf or imagery)")
    kw: dict = {}
    if extrinsics:
        path = Path(drive).expanduser()
        oxford = folder and ((path / "gt" / "radar_odometry.csv").is_file() or (path / "gps").is_dir())
        if not oxford:
            raise ConfigError(f"--extrinsics {extrinsics}: only an Oxford drive folder takes extrinsics, not {drive!r}")
        kw["extrinsics_dir"] = str(extrinsics)
    if allow_partial and folder:
        kw["allow_partial_map"] = True
    return kw


def npz_file(text: str) -> Path:
    """An ``output_file`` whose name ends in .npz (numpy adds the suffix to any other name)."""
    path = output_file(text)
    if path.suffix.lower() != ".npz":
        raise argparse.ArgumentTypeError(f"{text!r}: a pair bank is an .npz file; name it *.npz")
    return path


_PARTIAL_HINT = "(allow a partial map to skip the others)"


def with_cli_hint(exc: OutsideMapError) -> OutsideMapError:
    """The same refusal, naming the option that allows a partial map."""
    return OutsideMapError(str(exc).replace(_PARTIAL_HINT, "(--allow-partial skips the others)"))


def check_priors_on_map(drive: Drive, sensor: Any, priors_xy: np.ndarray, what: str, allow_partial: bool) -> int:
    """OutsideMapError (both extents, one line) unless the crop around every finite prior
    (N, 2) lies on the map (the crop's half-width inside it); with ``allow_partial`` unless some
    do. Returns how many priors lie off it (their frames are skipped)."""
    xy = np.asarray(priors_xy, np.float64).reshape(-1, 2)
    xy = xy[np.isfinite(xy).all(1)]
    if not xy.size:
        return 0
    margin = 0.5 * sensor.config.image_size * sensor.config.resolution
    try:
        inside = drive.satellite.check_covers(xy, what, margin, allow_partial)
    except OutsideMapError as exc:
        raise with_cli_hint(exc) from None
    return int((~inside).sum())
