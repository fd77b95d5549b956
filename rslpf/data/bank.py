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
import json
import logging
import os
import shutil
import time
from concurrent.futures import ProcessPoolExecutor
from dataclasses import asdict, replace
from pathlib import Path
from typing import Any

import numpy as np

from ..cache import atomic_path, digest
from ..cli import (
    ArgumentParser,
    cli_main,
    existing_folder,
    non_negative_int,
    positive_float,
    positive_int,
    probability,
)
from ..errors import ConfigError, RslpfError
from ..sim.radar import add_radar_option, radar_from_settings
from . import arguments as _arguments
from .arguments import is_drive_folder, loader_kwargs, map_argument, npz_file
from .pairs import LABEL_FRAMES, PairBank, PairConfig

__all__ = [
    "world_names",
    "build_bank",
    "main",
    "check_bank_fits",
    *_arguments.__all__,  # the command-line helpers lived here before rslpf.data.arguments
]


def __getattr__(name: str):  # noqa: ANN202 - the moved helpers, resolved on first use
    if name in _arguments.__all__:
        return getattr(_arguments, name)
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")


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

    from ..sim import SIM_VERSION
    from .drives import radar_settings_meta

    out = Path(out)
    source = map_source or config.map_kind
    # Parts survive an interruption, for a rerun with the same settings only: their folder is
    # named by the settings (a rerun with another radar or pair config builds afresh).
    settings = [asdict(config), seed, frames_per_drive, source, sorted((loader_kw or {}).items()), SIM_VERSION]
    parts_dir = out.with_name(f"{out.stem}.parts-{digest(settings, 10)}")
    parts_dir.mkdir(parents=True, exist_ok=True)
    jobs = []
    for k, name in enumerate(names):
        part = parts_dir / f"{k:04d}_{_part_name(name)}.npz"
        if not part.is_file():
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
        radar_settings=radar_settings_meta((loader_kw or {}).get("radar")).get("radar_settings"),
        map_channels=parts[0].meta.get("map_channels", []),
    )
    with atomic_path(out) as tmp:
        np.savez(tmp, meta=np.array(json.dumps(meta)), **arrays)
    shutil.rmtree(parts_dir, ignore_errors=True)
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
    add_radar_option(p, "for simulated worlds, e.g. a calibration candidate; the bank records it")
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
        if a.radar:
            raise ConfigError("--radar: only for simulated worlds (--split), not real drives")
        return names, kws[0]
    if a.map not in MAP_CHOICES:
        raise ConfigError(f"--map {a.map}: simulated worlds take imagery or osm")
    kw = {"radar": radar_from_settings(a.radar)} if a.radar else {}
    if a.extrinsics:
        raise ConfigError(f"--extrinsics {a.extrinsics}: only with --drive (an Oxford drive folder)")
    if int(a.length) < 1:
        raise ConfigError(f"--length {a.length:g}: a drive is at least 1 m long")
    names = world_names(a.split, a.worlds, a.length, a.highway_share, a.first_world)
    for name in names:
        parse_drive_name(name)  # the length cap of a simulated world
    return names, kw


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
        bank = build_bank(names, a.frames_per_drive, a.out, config, a.seed, a.workers, loader_kw=loader_kw)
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
