"""Named drives and ``load_drive``: simulated drives (cached) and real dataset folders.

Names:

- ``robotcar_01``: a built-in urban loop of at least 2.5 km (like the Oxford RobotCar route);
- ``highway_01``: a built-in one-way highway run of at least 5 km;
- ``urban:SEED`` / ``highway:SEED``, optionally ``urban:SEED:LENGTH_M``: any simulated drive;
- a folder: an Oxford Radar RobotCar drive (``gt/radar_odometry.csv`` or ``gps/``) or a
  Boreas drive (``applanix/``).

Seeds: ``TEST_SEEDS`` (0-999: the built-ins, tests and benchmarks), ``TRAIN_SEEDS``
(1000-1999) and ``VAL_SEEDS`` (2000-2099, temperature calibration and model selection) never
overlap; train on TRAIN_SEEDS only so that test worlds stay unseen.

Simulated drives are cached (``rslpf.cache``): the arrays (npz), the satellite map (uint8
PNG) and a meta.json written last, under a key of SIM_VERSION, the drive model's version,
kind, seed, length, resolution and the configuration. Scans are simulated lazily per frame
(optionally cached as Navtech PNGs, only for the frames simulated). The satellite image is
always the uint8-quantised one, so a drive loaded from the cache equals a fresh one.
"""

from __future__ import annotations

import json
import logging
import time
from dataclasses import asdict, dataclass, fields, replace
from pathlib import Path
from typing import Any

import numpy as np

from .. import cache as _cache
from ..errors import ConfigError, DataFormatError, UnknownDriveError
from ..geometry import RasterGeoref
from ..maps.raster import MapRaster
from ..maps.satellite import SatelliteMap
from ..radar.navtech import decode_navtech_png, encode_navtech_png
from ..radar.scan import RadarScan
from .drive import Drive
from .maps import MAP_CHOICES, OSM_RESOLUTION, load_map

__all__ = [
    "Drive",
    "DriveSpec",
    "BUILTIN_DRIVES",
    "TEST_SEEDS",
    "TRAIN_SEEDS",
    "VAL_SEEDS",
    "SATELLITE_RESOLUTION",
    "SCAN_CACHE_MB",
    "list_drives",
    "parse_drive_name",
    "load_drive",
    "drive_cache_dir",
    "SimulatedScans",
]

log = logging.getLogger(__name__)

TEST_SEEDS = range(0, 1000)
TRAIN_SEEDS = range(1000, 2000)
VAL_SEEDS = range(2000, 2100)
SATELLITE_RESOLUTION = 0.8665  # m/px, as the paper's imagery
SCAN_CACHE_MB = 300.0  # at most this much PNG-cached scans per drive (cache_scans=True)
_ARRAYS = ("timestamps", "poses", "gnss", "gnss_sigma", "odometry")


@dataclass(frozen=True)
class DriveSpec:
    """A simulated drive: world ``kind`` ("urban" | "highway"), ``seed``, length (m; None for
    the kind's default) and its canonical ``name``."""

    kind: str
    seed: int
    length_m: float | None
    name: str


BUILTIN_DRIVES: dict[str, DriveSpec] = {
    "robotcar_01": DriveSpec("urban", 1, 2800.0, "robotcar_01"),
    "highway_01": DriveSpec("highway", 1, 6000.0, "highway_01"),
}
_PATTERNS = "urban:SEED[:LENGTH_M], highway:SEED[:LENGTH_M]"
_FOLDERS = "a folder with gt/radar_odometry.csv or gps/ (Oxford) or applanix/ (Boreas)"


def list_drives() -> list[str]:
    """The built-in drive names (any ``urban:SEED`` or ``highway:SEED`` works too)."""
    return list(BUILTIN_DRIVES)


def _unknown(name: str, why: str) -> UnknownDriveError:
    return UnknownDriveError(f"{name!r}: {why}; valid: {', '.join(BUILTIN_DRIVES)}, {_PATTERNS}, or {_FOLDERS}")


#: The longest simulated drive of each kind (m). The world is generated, and its imagery
#: rendered, whole and in memory, at about 100-140 bytes per pixel of the imagery (measured:
#: an 8 km urban loop peaks at 1.2 GB, a 12 km highway at 1.6 GB). An urban town's side grows
#: with its loop (side ~ length / 3.6), so its memory with the length squared; a highway's strip
#: is 640 m wide. These caps keep either under about 4 GB; ``urban:1:1e7`` would need terabytes.
MAX_SIM_LENGTH_M = {"urban": 15_000.0, "highway": 40_000.0}


def _check_length(name: str, kind: str, length: float) -> None:
    """ConfigError unless ``length`` (m) is finite, > 0 and within the kind's cap."""
    if not np.isfinite(length) or length <= 0:
        raise ConfigError(f"{name}: drive length {length!r} m must be a finite number > 0")
    cap = MAX_SIM_LENGTH_M[kind]
    if length > cap:
        raise ConfigError(
            f"{name}: drive length {length:g} m exceeds the {cap:g} m cap of a simulated {kind} drive "
            "(its world is generated in memory, ~4 GB at the cap)"
        )


def parse_drive_name(name: str, length_m: float | None = None) -> DriveSpec:
    """The DriveSpec of a built-in name or ``kind:SEED[:LENGTH_M]``; UnknownDriveError if
    neither. ``length_m`` sets the length where the name does not; a length that is not
    finite, not positive or above ``MAX_SIM_LENGTH_M`` is a ConfigError."""
    if name in BUILTIN_DRIVES:
        spec = BUILTIN_DRIVES[name]
        if length_m is not None and float(length_m) != spec.length_m:
            raise ConfigError(
                f"{name} has a fixed length of {spec.length_m:.0f} m; for another "
                f"length ask for {spec.kind}:{spec.seed}:{float(length_m):.0f}"
            )
        return spec
    parts = name.split(":")
    if parts[0] not in ("urban", "highway") or len(parts) not in (2, 3):
        raise _unknown(name, "not a drive name")
    try:
        seed = int(parts[1])
        named_length = float(parts[2]) if len(parts) == 3 else None
    except ValueError:
        raise _unknown(name, "SEED must be an integer and LENGTH_M a number") from None
    if seed < 0 or (named_length is not None and not named_length > 0):
        raise _unknown(name, "SEED must be >= 0 and LENGTH_M > 0")
    if named_length is not None and length_m is not None and float(length_m) != named_length:
        raise ConfigError(f"{name}: length {named_length:g} m in the name but length_m={length_m}")
    length = named_length if named_length is not None else length_m
    length = float(length) if length is not None else None
    if length is not None:
        _check_length(name, parts[0], length)
    if length is None:
        canonical = f"{parts[0]}:{seed}"
    else:
        canonical = f"{parts[0]}:{seed}:" + (str(int(length)) if length.is_integer() else repr(length))
    return DriveSpec(parts[0], seed, length, canonical)


def _sim_config(kind: str, config: Any) -> Any:
    from ..sim.drive import default_config

    return config if config is not None else default_config(kind)


def drive_cache_dir(spec: DriveSpec, resolution: float = SATELLITE_RESOLUTION, config: Any = None) -> Path:
    """The cache folder of a simulated drive (it need not exist yet)."""
    from ..sim import SIM_VERSION
    from ..sim.drive import DEFAULT_LENGTH_M, DRIVE_MODEL_VERSION

    length = spec.length_m if spec.length_m is not None else DEFAULT_LENGTH_M[spec.kind]
    key = {
        "sim": SIM_VERSION,
        "drive_model": DRIVE_MODEL_VERSION,
        "kind": spec.kind,
        "seed": spec.seed,
        "length_m": float(length),
        "resolution": float(resolution),
        "config": asdict(_sim_config(spec.kind, config)),
    }
    folder = f"{spec.kind}_{spec.seed}_{length:.0f}m_{_cache.digest(key)}"
    return _cache.cache_root() / "drives" / f"sim-{SIM_VERSION}" / folder


def _quantised_satellite(sat: SatelliteMap) -> tuple[SatelliteMap, np.ndarray]:
    img8 = np.clip(np.round(sat.image * 255.0), 0, 255).astype(np.uint8)
    meta = json.loads(_cache.json_text(sat.meta))  # as the cache will return it
    return _satellite_from_uint8(img8, sat.georef, sat.crs, sat.source, meta), img8


def _satellite_from_uint8(img8: np.ndarray, georef: RasterGeoref, crs: str, source: str, meta: dict) -> SatelliteMap:
    img = img8.astype(np.float32) / 255.0
    return SatelliteMap(img if img.ndim == 3 else img[..., None], georef, crs=crs, source=source, meta=meta)


def _write_satellite(folder: Path, img8: np.ndarray, sat: SatelliteMap) -> None:
    if img8.shape[2] in (1, 3):
        _cache.write_png(folder / "satellite.png", img8[..., 0] if img8.shape[2] == 1 else img8)
    else:
        _cache.write_npz(folder / "satellite.npz", image=img8)
    _cache.write_json(
        folder / "satellite.json",
        {"georef": asdict(sat.georef), "crs": sat.crs, "source": sat.source, "meta": sat.meta},
    )


def _read_satellite(folder: Path) -> SatelliteMap | None:
    info_path = folder / "satellite.json"
    if not info_path.is_file():
        return None
    info = _cache.read_json(info_path)
    png, npz = folder / "satellite.png", folder / "satellite.npz"
    if png.is_file():
        img8 = _cache.read_png(png)
    elif npz.is_file():
        img8 = _cache.read_npz(npz)["image"]
    else:
        return None
    return _satellite_from_uint8(
        img8, RasterGeoref(**info["georef"]), info["crs"], info["source"], info.get("meta", {})
    )


def _render_satellite(world: Any, resolution: float, seed: int) -> SatelliteMap:
    from ..sim.satellite import render_satellite

    return render_satellite(world, resolution=resolution, seed=seed)


class SimulatedScans:
    """The lazy ScanSource of a simulated drive: frame i's scan, simulated on first use of
    the drive model (re-simulated from the seed when the arrays came from the cache, and
    checked against them), uint8-quantised as a Navtech sensor delivers it. With ``folder``,
    each simulated frame is kept as a Navtech PNG there and read back next time."""

    def __init__(
        self,
        name: str,
        kind: str,
        seed: int,
        length_m: float | None,
        config: Any,
        expected_poses: np.ndarray,
        drive: Any = None,
        folder: Path | None = None,
        budget_mb: float = SCAN_CACHE_MB,
        radar: Any = None,
    ) -> None:
        self.name, self.kind, self.seed, self.length_m = name, kind, seed, length_m
        self.config, self.expected_poses, self.folder = config, expected_poses, folder
        self.radar_config = radar  # a rslpf.sim.radar.RadarConfig; None: the simulator's own
        self._drive, self._radar = drive, None
        self._budget, self._used = budget_mb * 1e6, None

    @property
    def drive(self) -> Any:
        """The rslpf.sim.drive.SimulatedDrive behind the scans."""
        if self._drive is None:
            from ..sim.drive import simulate_drive

            sim = simulate_drive(self.kind, self.seed, self.length_m, config=self.config)
            if sim.poses.shape != self.expected_poses.shape or not np.allclose(
                sim.poses, self.expected_poses, atol=1e-6
            ):
                raise DataFormatError(
                    f"{self.name}: the re-simulated trajectory differs from the cached one; "
                    "delete the drive's cache folder (see drive.meta['cache_dir'])"
                )
            self._drive = sim
        return self._drive

    @property
    def radar(self) -> Any:
        if self._radar is None:
            from ..sim.radar import RadarSimulator

            extra = () if self.radar_config is None else (self.radar_config,)
            self._radar = RadarSimulator(self.drive.world, *extra)
        return self._radar

    def __call__(self, i: int) -> RadarScan:
        path = self.folder / f"{i:06d}.png" if self.folder is not None else None
        geometry = self.folder / "geometry.json" if self.folder is not None else None
        if path is not None and path.is_file() and geometry.is_file():
            g = _cache.read_json(geometry)
            scan, _ = decode_navtech_png(path, g["range_resolution"], g["first_bin_range"])
            return replace(scan, source=f"sim:{self.name}:{i}")
        raw = self.drive.simulate_scan(i, self.radar)
        scan = _as_sensor_output(raw, f"sim:{self.name}:{i}")
        if path is not None and bool(np.all(scan.valid)) and self._room():
            if not geometry.is_file():
                _cache.write_json(
                    geometry, {"range_resolution": scan.range_resolution, "first_bin_range": scan.first_bin_range}
                )
            with _cache.atomic_path(path) as tmp:
                encode_navtech_png(scan, tmp)
            self._used += path.stat().st_size
        return scan

    def _room(self) -> bool:
        """Whether the scan folder is still under its budget (a PNG scan is ~0.4 MB)."""
        if self._used is None:
            self._used = sum(p.stat().st_size for p in self.folder.glob("*.png")) if self.folder.is_dir() else 0
        if self._used < self._budget:
            return True
        log.debug("%s: scan cache full (%.0f MB); not caching more frames", self.name, self._used / 1e6)
        return False


def _as_sensor_output(scan: RadarScan, source: str) -> RadarScan:
    """Power quantised to uint8 levels and azimuths to encoder counts, as a Navtech PNG holds
    them (so that a scan read back from the PNG cache equals the simulated one)."""
    from ..radar.navtech import ENCODER_TICKS

    power = np.round(np.clip(scan.power, 0.0, 1.0) * 255.0).astype(np.float32) / 255.0
    counts = np.round(scan.azimuths / (2.0 * np.pi) * ENCODER_TICKS).astype(np.int64)
    azimuths = (counts % ENCODER_TICKS).astype(np.float64) / ENCODER_TICKS * 2.0 * np.pi
    return RadarScan(
        scan.timestamps.astype(np.int64),
        azimuths,
        scan.valid.astype(bool),
        power,
        scan.range_resolution,
        scan.first_bin_range,
        source=source,
    )


def _load_sim(
    spec: DriveSpec,
    satellite: MapRaster | bool | None,
    use_cache: bool,
    resolution: float,
    config: Any,
    cache_scans: bool,
    scan_cache_mb: float,
    map_kind: str = "imagery",
    radar: Any = None,
) -> Drive:
    from ..sim.drive import simulate_drive

    config = _sim_config(spec.kind, config)
    folder = drive_cache_dir(spec, resolution, config)
    want_render = map_kind == "imagery" and (satellite is None or satellite is True)
    arrays = meta = sat = None
    if use_cache and (folder / "meta.json").is_file():
        try:
            meta = _cache.read_json(folder / "meta.json")
            arrays = _cache.read_npz(folder / "arrays.npz")
            sat = _read_satellite(folder) if want_render else None
            log.debug("%s: loaded from %s", spec.name, folder)
        except (DataFormatError, FileNotFoundError, KeyError) as exc:
            log.warning("%s: cache entry %s is unreadable (%s); simulating again", spec.name, folder, exc)
            arrays = meta = sat = None
    sim = None
    if arrays is None:
        t0 = time.perf_counter()
        sim = simulate_drive(spec.kind, spec.seed, spec.length_m, config=config)
        arrays = {
            "timestamps": sim.timestamps,
            "poses": sim.poses,
            "gnss": sim.gnss.xy,
            "gnss_sigma": sim.gnss.sigma,
            "odometry": sim.odometry,
            "canyon": sim.gnss.canyon,
            "multipath": sim.gnss.multipath,
        }
        meta = json.loads(_cache.json_text(sim.meta()))  # as the cache will return it
        meta["simulate_s"] = time.perf_counter() - t0
        if use_cache:
            _cache.write_npz(folder / "arrays.npz", **arrays)
    if want_render and sat is None:
        t0 = time.perf_counter()
        if sim is None:
            sim = simulate_drive(spec.kind, spec.seed, spec.length_m, config=config)
        rendered = _render_satellite(sim.world, resolution, spec.seed)
        sat, img8 = _quantised_satellite(rendered)
        meta["render_satellite_s"] = time.perf_counter() - t0
        if use_cache:
            _write_satellite(folder, img8, rendered)
    if use_cache and sim is not None:
        _cache.write_json(folder / "meta.json", meta)  # last: marks the entry complete
    if isinstance(satellite, MapRaster):
        sat = satellite
    elif map_kind == "osm":
        from ..sim.osm_map import render_world_osm

        if sim is None:
            sim = simulate_drive(spec.kind, spec.seed, spec.length_m, config=config)
        sat = render_world_osm(sim.world, OSM_RESOLUTION)
    radar_meta = radar_settings_meta(radar)
    scans = SimulatedScans(
        spec.name,
        spec.kind,
        spec.seed,
        spec.length_m,
        config,
        expected_poses=arrays["poses"],
        drive=sim,
        folder=folder / radar_meta.get("scan_folder", "scans") if (use_cache and cache_scans) else None,
        budget_mb=scan_cache_mb,
        radar=radar,
    )
    meta = dict(
        meta,
        **{k: v for k, v in radar_meta.items() if k != "scan_folder"},
        name=spec.name,
        cache_dir=str(folder) if use_cache else None,
        satellite_resolution=resolution,
        map_kind=map_kind if not isinstance(satellite, MapRaster) else satellite.kind,
    )
    return Drive(spec.name, *(arrays[k] for k in _ARRAYS), satellite=sat, scan_source=scans, meta=meta)


def radar_settings_meta(radar: Any) -> dict:
    """What a drive's meta records of a radar config other than the simulator's own: the
    settings that differ (``radar_settings``), the version its scans are of (``sim_version``,
    SIM_VERSION+radar-DIGEST) and the scan cache's folder; {} for the simulator's own."""
    if radar is None:
        return {}
    from ..sim import SIM_VERSION
    from ..sim.radar import RadarConfig

    if radar == RadarConfig():
        return {}
    base, types = asdict(RadarConfig()), {f.name: type(getattr(RadarConfig, f.name)) for f in fields(RadarConfig)}
    # 68 and 68.0 are one setting: each value in its field's type, so that they share a digest
    changed = {k: types[k](v) if types[k] in (int, float) else v for k, v in asdict(radar).items() if v != base[k]}
    tag = f"radar-{_cache.digest(changed, 10)}"
    return {"radar_settings": changed, "sim_version": f"{SIM_VERSION}+{tag}", "scan_folder": f"scans-{tag}"}


def _load_folder(path: Path, satellite: Any, **kw: Any) -> Drive:
    if (path / "gt" / "radar_odometry.csv").is_file() or (path / "gps").is_dir():
        from .oxford import load_oxford_drive

        return load_oxford_drive(path, satellite=satellite, **kw)
    if (path / "applanix").is_dir():
        from .boreas import load_boreas_drive

        return load_boreas_drive(path, satellite=satellite, **kw)
    raise _unknown(str(path), "the folder holds no gt/radar_odometry.csv, gps/ or applanix/")


def load_drive(
    name_or_path: str | Path,
    satellite: MapRaster | str | Path | bool | None = None,
    length_m: float | None = None,
    cache: bool = True,
    map: MapRaster | str | Path | None = None,  # noqa: A002 - the map a user passes
    **kw: Any,
) -> Drive:
    """Load a drive by name (see the module docstring) or from a dataset folder.

    ``map`` (or its older name ``satellite``): for a simulated drive, the kind of map it renders
    ("imagery", the default, or "osm": the world as an OpenStreetMap map with OSM's errors,
    ``rslpf.sim.osm_map``), or the user's own map; for a folder, a map file (imagery or an
    OpenStreetMap extract, ``rslpf.data.maps.load_map``) or a MapRaster, which must cover the
    drive (``allow_partial_map=True`` lets it cover only part). False skips the map (faster).
    ``length_m`` sets a simulated drive's length. ``cache``: read and write the drive cache.
    Simulated drives also take ``resolution`` (m/px of the rendered imagery), ``config`` (a
    rslpf.sim.drive.DriveSimConfig), ``cache_scans`` (keep simulated scans as PNGs, ~0.4 MB
    each), ``scan_cache_mb`` (stop adding scans to that cache beyond this size) and ``radar``
    (a rslpf.sim.radar.RadarConfig other than the simulator's, e.g. a calibration candidate; the
    meta then records its settings and a version SIM_VERSION+radar-DIGEST);
    other keywords go to the folder loaders. Raises UnknownDriveError for an unknown name.
    """
    if map is not None and satellite is not None:
        raise ConfigError("load_drive: pass the map as map= or as satellite=, not both")
    chosen = map if map is not None else satellite
    text = str(name_or_path)
    path = Path(text).expanduser()
    is_name = text in BUILTIN_DRIVES or text.split(":")[0] in ("urban", "highway")
    if not is_name and path.is_dir():
        if isinstance(chosen, str) and chosen in MAP_CHOICES:
            raise ConfigError(f"{text}: a real drive's map is a file (imagery or .osm), not {chosen!r}")
        return _load_folder(path, chosen, **kw)
    if not is_name and (path.exists() or "/" in text or "\\" in text):
        raise _unknown(text, "no such folder" if not path.exists() else "not a folder")
    spec = parse_drive_name(text, length_m)
    map_kind = "imagery"
    if isinstance(chosen, str) and chosen in MAP_CHOICES:
        map_kind, chosen = chosen, None
    elif isinstance(chosen, (str, Path)):  # the user's own map of the simulated world
        chosen = load_map(chosen)
    resolution = float(kw.pop("resolution", SATELLITE_RESOLUTION))
    config = kw.pop("config", None)
    cache_scans = bool(kw.pop("cache_scans", False))
    scan_cache_mb = float(kw.pop("scan_cache_mb", SCAN_CACHE_MB))
    radar = kw.pop("radar", None)
    if radar is not None:
        from ..sim.radar import RadarConfig, check_radar_config

        if not isinstance(radar, RadarConfig):
            raise ConfigError(f"{text}: radar= takes a rslpf.sim.radar.RadarConfig, not {type(radar).__name__}")
        check_radar_config(radar)
    if kw:
        raise ConfigError(f"{text}: unexpected arguments for a simulated drive: {sorted(kw)}")
    return _load_sim(spec, chosen, cache, resolution, config, cache_scans, scan_cache_mb, map_kind, radar)
