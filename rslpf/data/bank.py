"""Build a cached bank of training pairs: ``python -m rslpf.data.bank --split train --out ...``.

Training worlds come from ``TRAIN_SEEDS`` and validation worlds from ``VAL_SEEDS`` (see
``rslpf.data.drives``); the built-in test drives' seeds are never among them. Worlds
alternate between urban and highway (``--highway-share``). Each world gives a drive of
``--length`` metres, of which ``--frames-per-drive`` evenly spaced frames are simulated; each
simulated scan gives ``pairs_per_scan`` pairs with different priors. ``--map osm`` crops the
worlds' OpenStreetMap maps instead of their imagery.

Your own real data: ``--drive FOLDER [FOLDER ...] --map FILE`` builds the same pairs from real
drives (Oxford or Boreas folders) and their map (an OpenStreetMap file or imagery), the truth
of each drive as its loader gives it; ``python -m rslpf.train --init-from`` then fine-tunes
shipped weights on such a bank. ``--workers`` builds drives in parallel processes; the bank
records its drives, sizes and samples per second.
"""

from __future__ import annotations

import argparse
import contextlib
import json
import logging
import os
import shutil
import time
from collections.abc import Iterator
from concurrent.futures import ProcessPoolExecutor
from dataclasses import asdict, replace
from pathlib import Path
from typing import Any

import numpy as np

from ..cache import atomic_path
from ..cli import (
    ArgumentParser,
    cli_main,
    existing_folder,
    non_negative_int,
    output_file,
    positive_float,
    positive_int,
    probability,
)
from ..errors import ConfigError, OutsideMapError, RslpfError
from .drive import Drive
from .pairs import LABEL_FRAMES, PairBank, PairConfig

__all__ = [
    "world_names",
    "build_bank",
    "main",
    "made_folder",
    "map_argument",
    "heading_mode_argument",
    "npz_file",
    "map_kind_of",
    "is_drive_folder",
    "loader_kwargs",
    "with_cli_hint",
    "check_priors_on_map",
    "check_bank_fits",
]

log = logging.getLogger(__name__)


def world_names(split: str, worlds: int, length_m: float, highway_share: float, first: int = 0) -> list[str]:
    """Drive names ``kind:SEED:LENGTH`` for ``worlds`` seeds of a split, kinds interleaved."""
    from .drives import TRAIN_SEEDS, VAL_SEEDS

    seeds = {"train": TRAIN_SEEDS, "val": VAL_SEEDS}[split]
    if first + worlds > len(seeds):
        raise RslpfError(f"{split}: only {len(seeds)} seeds, asked for {first + worlds}")
    names = []
    for k in range(worlds):
        kind = "highway" if int((k + 1) * highway_share) > int(k * highway_share) else "urban"
        names.append(f"{kind}:{seeds[first + k]}:{int(length_m)}")
    return names


def _build_part(args: tuple[str, int, PairConfig, int, str, str, dict]) -> str:
    name, frames, config, seed, path, map_source, loader_kw = args
    from .drives import load_drive

    os.environ.setdefault("OMP_NUM_THREADS", "1")
    drive = load_drive(name, map=map_source, **loader_kw)
    PairBank.build([drive], frames, path, config, seed, progress=False)
    return path


def _part_name(name: str) -> str:
    """A file-name-safe form of a drive name or folder."""
    return Path(name).name.replace(":", "_") if Path(name).is_dir() else name.replace(":", "_").replace("/", "_")


def build_bank(
    names: list[str],
    frames_per_drive: int,
    out: str | Path,
    config: PairConfig,
    seed: int,
    workers: int = 1,
    map_source: str | None = None,
    loader_kw: dict | None = None,
) -> PairBank:
    """Build one bank from the named drives (in parallel parts, then merged atomically):
    simulated names or real drive folders, with ``map_source`` ("imagery", "osm" or a map file
    for real drives; default the pair config's kind) and ``loader_kw`` for the folder loaders."""
    from tqdm import tqdm

    out = Path(out)
    parts_dir = out.with_name(out.stem + ".parts")
    parts_dir.mkdir(parents=True, exist_ok=True)
    jobs = []
    for k, name in enumerate(names):
        part = parts_dir / f"{k:04d}_{_part_name(name)}.npz"
        if not part.is_file():  # parts already built survive an interruption
            source = map_source or config.map_kind
            jobs.append((name, frames_per_drive, config, seed * 100_003 + k, str(part), source, dict(loader_kw or {})))
    t0 = time.perf_counter()
    if workers > 1 and len(jobs) > 1:
        with ProcessPoolExecutor(workers) as pool:
            for _ in tqdm(pool.map(_build_part, jobs), total=len(jobs), desc="drives", unit="drive"):
                pass
    else:
        for job in tqdm(jobs, desc="drives", unit="drive"):
            _build_part(job)
    seconds = time.perf_counter() - t0
    parts = [PairBank(parts_dir / f"{k:04d}_{_part_name(n)}.npz") for k, n in enumerate(names)]
    arrays = {key: np.concatenate([p.arrays[key] for p in parts]) for key in parts[0].arrays}
    n = len(arrays["offset"])
    rate = float(np.mean([p.meta["samples_per_second"] for p in parts]))
    meta = dict(
        config=asdict(config),
        seed=seed,
        drives=names,
        frames_per_drive=frames_per_drive,
        samples=n,
        seconds_this_run=seconds,
        samples_per_second_generating_per_worker=rate,
        sim_version=parts[0].meta.get("drive_meta", [{}])[0].get("sim_version"),
        map_channels=parts[0].meta.get("map_channels", []),
    )
    with atomic_path(out) as tmp:
        np.savez(tmp, meta=np.array(json.dumps(meta)), **arrays)
    return PairBank(out)


def check_bank_fits(bank: PairBank, net: Any) -> None:
    """ConfigError (one line) unless the bank's pairs have the net config's image size,
    resolution, map kind and map channels (a network cannot read other pairs)."""
    c = bank.config
    if c.size != net.image_size or abs(c.resolution - net.resolution) > 1e-9:
        raise ConfigError(
            f"{bank.path}: bank images are {c.size} px at {c.resolution:g} m/px but net config {net.name!r} "
            f"needs {net.image_size} px at {net.resolution:g} m/px"
        )
    if c.map_kind != net.map_kind:
        raise ConfigError(f"{bank.path}: bank crops are {c.map_kind}; net {net.name!r} takes {net.map_kind} maps")
    channels = int(bank.arrays["satellite"].shape[1])
    if channels != net.satellite_channels:
        raise ConfigError(
            f"{bank.path}: bank crops have {channels} map channels; net config {net.name!r} takes "
            f"{net.satellite_channels}"
        )


# -- what the command lines that take a drive and its map share ------------------------------
# (rslpf.run, rslpf.evaluate, rslpf.show and this module's; the command lines of layer 9 may not
# import each other, so the helpers live here, below them)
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


def _parser() -> ArgumentParser:
    """The command line; every option is checked while parsing (``rslpf.cli``'s validators)."""
    p = ArgumentParser(prog="python -m rslpf.data.bank", description=__doc__.split("\n\n")[0])
    source = p.add_mutually_exclusive_group(required=True)
    source.add_argument("--split", choices=("train", "val"), help="simulated training or validation worlds")
    source.add_argument(
        "--drive", nargs="+", type=existing_folder, help="real drive folders (Oxford, Boreas) to take pairs from"
    )
    p.add_argument("--out", required=True, type=npz_file, help="bank file (.npz)")
    p.add_argument("--worlds", type=positive_int, default=12, help="simulated worlds (>= 1)")
    p.add_argument("--first-world", type=non_negative_int, default=0, help="index of the first seed of the split")
    p.add_argument("--length", type=positive_float, default=1500.0, help="drive length per world (m)")
    p.add_argument("--frames-per-drive", type=positive_int, default=100, help="simulated scans per drive (>= 1)")
    p.add_argument("--highway-share", type=probability, default=0.4, help="share of highway worlds, in [0, 1]")
    p.add_argument("--pairs-per-scan", type=positive_int, default=3, help="pairs (priors) per scan (>= 1)")
    p.add_argument("--net", default="cpu", help="net config whose image size and resolution the pairs use")
    p.add_argument("--seed", type=non_negative_int, default=0)
    p.add_argument(
        "--label-frame",
        choices=LABEL_FRAMES,
        default="world",
        help="offsets against the true pose (world; the shipped weights' banks) or against the pose "
        "as the map shows it, its simulated georeferencing error taken out (map)",
    )
    p.add_argument(
        "--map",
        type=map_argument,
        default="imagery",
        help="the crops' map: for simulated worlds imagery or osm (the world as an OpenStreetMap map, "
        "rslpf.sim.osm_map); for --drive a map file (.osm/.pbf or imagery)",
    )
    p.add_argument(
        "--extrinsics", type=existing_folder, default=None, help="with --drive: an Oxford drive's extrinsics folder"
    )
    p.add_argument("--workers", type=positive_int, default=1, help="parallel processes (>= 1)")
    return p


def _drive_names(a: argparse.Namespace) -> tuple[list[str], dict]:
    """The drives a bank is built from and the folder loaders' keywords; ConfigError (one line)
    for any that no loader takes, before any is loaded."""
    from .drives import parse_drive_name
    from .maps import MAP_CHOICES

    if a.drive:
        names = [str(Path(d)) for d in a.drive]
        kws = [loader_kwargs(d, a.extrinsics, False, a.map) for d in names]
        for name in names:
            if not is_drive_folder(name):
                raise ConfigError(f"--drive {name}: a real drive folder, not a simulated drive's name")
        return names, kws[0]
    if a.map not in MAP_CHOICES:
        raise ConfigError(f"--map {a.map}: simulated worlds take imagery or osm")
    if a.extrinsics:
        raise ConfigError(f"--extrinsics {a.extrinsics}: only with --drive (an Oxford drive folder)")
    if int(a.length) < 1:
        raise ConfigError(f"--length {a.length:g}: a drive is at least 1 m long")
    names = world_names(a.split, a.worlds, a.length, a.highway_share, a.first_world)
    for name in names:
        parse_drive_name(name)  # the length cap of a simulated world
    return names, {}


@cli_main
def main(argv: list[str] | None = None) -> int:
    a = _parser().parse_args(argv)
    from ..net.config import resolve_net_config
    from .maps import is_osm_path

    net = resolve_net_config(a.net)
    names, loader_kw = _drive_names(a)
    kind = ("osm" if is_osm_path(a.map) else "imagery") if a.drive else a.map
    if net.map_kind != kind:
        raise ConfigError(f"--map {a.map}: net config {net.name!r} takes {net.map_kind} maps, this is {kind}")
    config = replace(
        PairConfig(),
        size=net.image_size,
        resolution=net.resolution,
        pairs_per_scan=a.pairs_per_scan,
        label_frame=a.label_frame,
        map_kind=kind,
    )
    t0 = time.perf_counter()
    if a.drive:
        bank = build_bank(names, a.frames_per_drive, a.out, config, a.seed, a.workers, a.map, loader_kw)
    else:
        bank = build_bank(names, a.frames_per_drive, a.out, config, a.seed, a.workers)
    dt = time.perf_counter() - t0
    print(
        f"{a.out}: {len(bank)} pairs from {len(names)} drives in {dt:.0f} s "
        f"({len(bank) / max(dt, 1e-9):.2f} pairs/s with {a.workers} workers)"
    )
    t0 = time.perf_counter()
    from .pairs import PairDataset

    ds = PairDataset(PairBank(a.out))
    for i in range(min(len(ds), 256)):
        ds[i]
    dt = time.perf_counter() - t0
    print(f"reading: {min(len(ds), 256) / dt:.0f} samples/s (load + targets)")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
