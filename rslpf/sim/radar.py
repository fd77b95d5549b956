"""Navtech CTS350-X simulator: polar scans of a World, one pose per azimuth.

Each azimuth is cast from its own pose, so motion distortion within the 250 ms sweep arises
by itself. Per scan (all vectorised in numpy / OpenCV):

1. sub-rays (``rays_per_azimuth`` per azimuth) sample the uint8 scatter raster
   (``rslpf.sim.scatter``) every ``range_step_bins`` bins with bilinear ``cv2.remap``;
2. vehicles (parked ``cars_drive`` and per-frame ``traffic``) are intersected analytically
   (ray-box), so they occlude and reflect with their face's incidence angle;
3. occlusion by line of sight: opaque structure (buildings, walls, vehicles) hides the part
   of a target below the running maximum of its elevation slope (h - beam height) / r, so
   a low wall hides little of a house well behind it and nothing is seen behind a house
   but a small leak; partial occluders (hedges, fences, canopies) cast the same kind of
   shadow, inside which they pass exp(-2 x optical depth). Returns are the intercepted
   power x (diffuse + specular cos^m(incidence)) plus weak, patchy ground clutter;
4. poles and tree trunks are point scatterers split between their two nearest sub-rays and
   range samples, with the visibility at their place;
5. range-dependent gain, the beam (Gaussian main lobe plus a sidelobe pedestal) along
   azimuth, a range tail behind returns (depth structure, internal bounces), multipath
   ghosts (a weak copy at twice the range), saturation streaks across whole azimuths next
   to strong reflectors, range sidelobes;
6. to range bins with the range point-spread function, near-range leakage, receiver noise
   (also reduced near the sensor by the sensitivity time control) and range/azimuth-
   correlated exponential speckle; quantised like the sensor: uint8 = round(19.8 log10 k)
   of an integer power count k.

Tuned against the 11 real Oxford scans with ``python -m rslpf.sim.compare_real``.
"""

from __future__ import annotations

import argparse
import logging
from dataclasses import dataclass, fields, replace

import cv2
import numpy as np

from ..cli import name_value
from ..errors import ConfigError, ShapeError
from ..geometry import as_poses
from ..radar.scan import RadarScan
from .scatter import ScatterRaster
from .types import CarSet, World

__all__ = [
    "RadarConfig",
    "RadarSimulator",
    "POINT_REFLECTIVITY",
    "SENSOR_FIELDS",
    "with_overrides",
    "radar_from_settings",
    "check_radar_config",
    "parse_setting",
    "physics_settings",
    "add_radar_option",
]

log = logging.getLogger(__name__)

# Point scatterers: reflectivity of each kind when it fills a sub-ray (scaled by its width).
POINT_REFLECTIVITY: dict[str, float] = {"lamp": 2.5, "sign": 3.0, "pole": 2.0, "bollard": 1.0, "trunk": 1.2}


@dataclass(frozen=True)
class RadarConfig:
    """Sensor geometry (the first five fields) and the simulator's physics.

    Powers are in dB of the sensor's integer power count k; the uint8 value is
    round(19.8 log10 k), i.e. ~0.5 dB per unit (the quantisation pattern of the real
    Oxford scans: 0, 6, 9, 12, 14, 15, 17, ...; their far-range noise is exponential in k).
    """

    azimuths: int = 400
    bins: int = 3768
    range_resolution: float = 0.0432  # m per bin; bin i at (i + 0.5) * resolution (Oxford)
    encoder_ticks: int = 5600
    rotation_hz: float = 4.0
    # sampling
    raster_resolution: float = 0.25  # m/px of the scatter raster
    raster_margin: float = 60.0  # m beyond the scan's reach rasterised (window reuse)
    rays_per_azimuth: int = 2
    range_step_bins: int = 4  # ray samples every this many bins (0.17 m; 2 before 1.2.0)
    beam_height: float = 2.0  # m: the antenna's height (line of sight; low objects fill part of the beam)
    # antenna and range response
    beamwidth_deg: float = 1.8  # one-way main lobe FWHM (the two-way pattern is its square)
    sidelobe_db: float = -40.0  # azimuth sidelobe pedestal (total energy relative to the main lobe)
    sidelobe_halfwidth_deg: float = 12.0
    range_psf_bins: float = 2.2  # Gaussian sigma of the range point-spread (power), bins
    range_sidelobe_db: float = -30.0  # range sidelobe pedestal energy
    range_sidelobe_halfwidth_m: float = 1.5
    # scene gains
    gain_db: float = 68.0  # power of a unit return at the reference range
    reference_range: float = 10.0  # m
    range_exponent: float = 0.2  # returns fall as (reference / r) ** exponent (power)
    min_range: float = 2.0  # m: the range gain is flat below this
    stc_range: float = 5.0  # m: sensitivity time control halves the gain (and the noise) here
    specular_exponent: float = 30.0  # specular lobe cos^m(incidence)
    ground_db: float = -30.0  # ground backscatter per metre of ray, relative to a unit return
    ground_range_exponent: float = 1.0  # extra fall of the ground term (grazing angle)
    opaque_leak_db: float = -40.0  # two-way share seen through/around opaque structure
    ground_clutter_height: float = 0.3  # m: ground clutter hides behind anything taller
    car_diffuse: float = 0.8
    car_specular: float = 2.0
    # artefacts
    ghost_db: float = -28.0  # multipath copy (vehicle <-> target twice) relative to the direct return
    ghost_range_factor: float = 2.0
    range_tail_m: float = 0.3  # decay length of the tail behind returns (depth structure)
    range_tail_db: float = -6.0  # share of a return's energy in its tail
    streak_threshold_db: float = 65.5  # a return above this saturates its azimuth
    streak_db: float = -33.0  # streak level near the sensor relative to the saturating return
    streak_range: float = 20.0  # m: the streak falls as (streak_range / r) ** streak_exponent beyond
    streak_exponent: float = 2.5
    saturation_db: float = 71.0  # receiver compression point
    # receiver
    noise_db: float = 3.2  # mean receiver noise power (far from the sensor)
    noise_row_jitter_db: float = 0.8  # spread (std) of the noise level over azimuth
    noise_row_smooth: float = 4.0  # azimuths: the correlation length of that spread
    speckle_range_bins: float = 3.6  # Gaussian sigma of the complex field along range, bins
    speckle_azimuth: float = 0.7  # ... and along azimuth, azimuths
    # N > 0: N fields are drawn once per simulator and each scan takes one, circularly shifted by a
    # random offset in azimuth and range; 0: each scan draws its own field (3 million normal
    # draws, 25 ms; before 1.2.0)
    speckle_bank: int = 8
    # opaque structure returns what this depth of it (bins) intercepts, whatever the sampling step
    # (a coarser step made facades brighter); 0 takes the step itself (before 1.2.0)
    opaque_depth_bins: float = 2.0
    leakage_db: tuple[tuple[float, float], ...] = (
        (0.0, 15.5),
        (0.25, 15.5),
        (0.7, 24.0),
        (1.1, 22.0),
        (1.4, 13.0),
        (1.7, 10.5),
        (2.2, 10.5),
        (2.6, 6.0),
        (3.2, 0.0),
    )  # (range m, dB) of the near-range self return
    quantisation_units_per_decade: float = 19.8
    stochastic: bool = True  # False: the mean power (no speckle or noise drift)

    @property
    def max_range(self) -> float:
        return self.bins * self.range_resolution

    @property
    def sweep_us(self) -> float:
        return 1e6 / self.rotation_hz


#: The sensor's geometry: fixed by the Navtech format, not a physics setting to calibrate.
SENSOR_FIELDS = ("azimuths", "bins", "range_resolution", "encoder_ticks", "rotation_hz")


def physics_settings() -> dict[str, type]:
    """The numeric physics fields of RadarConfig (name -> float or int)."""
    out = {}
    for f in fields(RadarConfig):
        value = getattr(RadarConfig, f.name)
        if f.name not in SENSOR_FIELDS and isinstance(value, (int, float)) and not isinstance(value, bool):
            out[f.name] = type(value)
    return out


#: Physics fields that must be positive, or non-negative; every other numeric one (the dB
#: levels) may take any finite value.
_POSITIVE = (
    "raster_resolution", "beam_height", "beamwidth_deg", "sidelobe_halfwidth_deg", "range_psf_bins",
    "range_sidelobe_halfwidth_m", "reference_range", "min_range", "stc_range", "range_tail_m",
    "streak_range", "noise_row_smooth", "speckle_range_bins", "speckle_azimuth",
    "quantisation_units_per_decade",
)  # fmt: skip
_NON_NEGATIVE = (
    "raster_margin", "range_exponent", "specular_exponent", "ground_range_exponent", "ground_clutter_height",
    "car_diffuse", "car_specular", "streak_exponent", "noise_row_jitter_db", "opaque_depth_bins",
)  # fmt: skip
#: Bounds of the sampling fields, beyond which a scan takes unbounded time or memory.
_LIMITS = {
    "rays_per_azimuth": (1, 16),
    "range_step_bins": (1, 64),
    "raster_resolution": (0.05, 2.0),
    "speckle_bank": (0, 64),
}


def check_radar_config(config: RadarConfig) -> None:
    """ConfigError naming every physics field of ``config`` outside its domain, or a sensor
    geometry other than the Navtech format's (``SENSOR_FIELDS``)."""
    default, problems = RadarConfig(), []
    for name in SENSOR_FIELDS:
        value, fixed = getattr(config, name), getattr(default, name)
        if value != fixed:
            problems.append(f"{name}={value} (the sensor's geometry is fixed: {fixed})")
    for name, kind in physics_settings().items():
        value = getattr(config, name)
        if not isinstance(value, (int, float)) or isinstance(value, bool) or not np.isfinite(value):
            problems.append(f"{name}={value!r} (a finite {kind.__name__})")
        elif kind is int and value != int(value):
            problems.append(f"{name}={value} (an integer)")
        elif name in _LIMITS and not _LIMITS[name][0] <= value <= _LIMITS[name][1]:
            problems.append(f"{name}={value:g} (in [{_LIMITS[name][0]:g}, {_LIMITS[name][1]:g}])")
        elif name in _POSITIVE and value <= 0:
            problems.append(f"{name}={value:g} (> 0)")
        elif name in _NON_NEGATIVE and value < 0:
            problems.append(f"{name}={value:g} (>= 0)")
    if problems:
        raise ConfigError("radar settings out of range: " + "; ".join(problems))


def with_overrides(config: RadarConfig, settings: dict[str, float]) -> RadarConfig:
    """``config`` with physics fields replaced (e.g. ``{"gain_db": 70.0}``), for calibration
    runs; ConfigError naming an unknown, non-numeric or out-of-range setting. The sensor
    geometry is fixed."""
    allowed = physics_settings()
    bad = sorted(set(settings) - set(allowed))
    if bad:
        raise ConfigError(f"radar settings {bad}: not numeric physics fields of RadarConfig ({', '.join(allowed)})")
    values = {}
    for name, value in settings.items():
        try:
            number = float(value)
        except (TypeError, ValueError):
            raise ConfigError(f"radar setting {name}={value!r}: not a number") from None
        if not np.isfinite(number) or (allowed[name] is int and number != int(number)):
            raise ConfigError(f"radar setting {name}={value}: must be a finite {allowed[name].__name__}")
        values[name] = allowed[name](number)
    out = replace(config, **values)
    check_radar_config(out)
    return out


def radar_from_settings(pairs: list[tuple[str, float]]) -> RadarConfig:
    """The simulator's radar with ``--radar NAME=VALUE`` pairs applied (``add_radar_option``);
    ConfigError for a name given twice or a value out of range."""
    names = [name for name, _ in pairs]
    twice = sorted({n for n in names if names.count(n) > 1})
    if twice:
        raise ConfigError(f"--radar: {', '.join(twice)} given more than once")
    return with_overrides(RadarConfig(), dict(pairs))


def parse_setting(text: str) -> tuple[str, float]:
    """An argparse type for ``--radar NAME=VALUE`` (a RadarConfig physics field and a number)."""
    return name_value(physics_settings)(text)


def add_radar_option(parser: argparse.ArgumentParser, what: str = "for calibration") -> None:
    """``--radar NAME=VALUE`` (repeatable) on an argparse parser: physics settings other than the
    simulator's, as ``(name, value)`` pairs for ``radar_from_settings(args.radar)``."""
    parser.add_argument(
        "--radar",
        type=parse_setting,
        action="append",
        default=[],
        metavar="NAME=VALUE",
        help=f"a radar physics setting other than the simulator's (rslpf.sim.radar.RadarConfig), {what}; repeatable",
    )


def _db(x: float) -> float:
    return float(10.0 ** (x / 10.0))


def _circular_blur_rows(img: np.ndarray, sigma: float | None = None, box: int | None = None) -> np.ndarray:
    """Blur (N, K) along axis 0 with wrap-around: Gaussian of ``sigma`` rows or a box of
    ``box`` rows (odd)."""
    half = int(np.ceil(3 * sigma)) if sigma is not None else int(box) // 2
    if half <= 0:
        return img
    padded = np.concatenate([img[-half:], img, img[:half]], axis=0)
    if sigma is not None:
        out = cv2.GaussianBlur(padded, (1, 2 * half + 1), sigmaX=0.1, sigmaY=sigma, borderType=cv2.BORDER_REPLICATE)
    else:
        out = cv2.blur(padded, (1, 2 * half + 1), borderType=cv2.BORDER_REPLICATE)
    return out[half:-half]


def _levels(counts: np.ndarray, units_per_decade: float) -> np.ndarray:
    """float32 uint8 level / 255, round(units log10 k), of float32 power counts k (below 1 as 1)."""
    level = np.rint(units_per_decade * np.log10(np.maximum(counts, 1.0)))
    return (np.clip(level, 0, 255) / 255.0).astype(np.float32)


_LEVEL_TABLE_SIZE = 1 << 20
_level_tables: dict[float, np.ndarray] = {}


def _quantise(counts: np.ndarray, units_per_decade: float) -> np.ndarray:
    """``_levels`` of float32 integer counts: looked up in a table of the same elementwise
    computation for the counts below 2^20, computed for the rest (strong returns)."""
    table = _level_tables.get(units_per_decade)
    if table is None:
        table = _levels(np.arange(_LEVEL_TABLE_SIZE, dtype=np.float32), units_per_decade)
        _level_tables[units_per_decade] = table
    lo, hi = counts.min(), counts.max()
    if not (lo >= 0.0 and hi < float(1 << 24)):  # NaN, infinite or negative counts
        return _levels(counts, units_per_decade)
    k = counts.astype(np.int32)
    if hi < _LEVEL_TABLE_SIZE:
        return np.take(table, k)  # twice as fast as table[k], the same values
    big = np.flatnonzero(k >= _LEVEL_TABLE_SIZE)
    k.reshape(-1)[big] = 0
    out = np.take(table, k)
    out.reshape(-1)[big] = _levels(counts.reshape(-1)[big], units_per_decade)
    return out


_ROWS_PER_BLOCK = 32  # rays per block of the elementwise passes (blocks stay in cache)


def _row_blocks(n: int) -> list[slice]:
    """Slices of ``_ROWS_PER_BLOCK`` rows covering ``n`` rows."""
    return [slice(i, min(i + _ROWS_PER_BLOCK, n)) for i in range(0, n, _ROWS_PER_BLOCK)]


def _row_pieces(n: int, shift: int) -> list[tuple[slice, slice]]:
    """(rows, source rows) pieces of at most ``_ROWS_PER_BLOCK`` rows covering ``n`` rows, where
    row i takes source row (i - shift) % n and each piece's sources are contiguous."""
    pieces = []
    for block in _row_blocks(n):
        start = block.start
        while start < block.stop:
            src = (start - shift) % n
            stop = min(block.stop, start + n - src)
            pieces.append((slice(start, stop), slice(src, src + stop - start)))
            start = stop
    return pieces


def _gather_pixels(img: np.ndarray, at: np.ndarray) -> np.ndarray:
    """(N, 4) uint8 pixels of (H, W, 4) uint8 ``img`` at flat pixel indices ``at`` (gathered
    as 4-byte words, much faster than fancy indexing of rows)."""
    words = np.ascontiguousarray(img).reshape(-1).view(np.uint32)
    return np.take(words, at).view(np.uint8).reshape(-1, 4)


class RadarSimulator:
    """Simulates Navtech polar scans of a World; rasterisation is lazy and cached."""

    def __init__(self, world: World, config: RadarConfig = RadarConfig()) -> None:
        self.world = world
        self.config = config
        self._raster = ScatterRaster(world, config.raster_resolution, config.raster_margin, config.beam_height)
        self._points: tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray] | None = None
        self._speckle_bank: list[np.ndarray] | None = None

    # ------------------------------------------------------------------ public
    @property
    def windows_built(self) -> int:
        """Scatter windows rasterised so far: a scan that built one took that time too."""
        return self._raster.windows_built

    def azimuth_angles(self) -> np.ndarray:
        """(A,) azimuths (rad, clockwise from forward) at the encoder counts of the sensor."""
        c = self.config
        counts = np.round(np.arange(c.azimuths) * c.encoder_ticks / c.azimuths)
        return counts / c.encoder_ticks * 2.0 * np.pi

    def simulate(
        self,
        poses: np.ndarray,
        timestamps: np.ndarray,
        rng: np.random.Generator,
        traffic: CarSet | None = None,
    ) -> RadarScan:
        """One scan. ``poses`` (A, 3): world pose (x, y, theta) of the radar at each azimuth's
        time; ``timestamps`` (A,) int64 us; ``traffic``: moving vehicles at this frame."""
        c = self.config
        poses = as_poses(poses)
        timestamps = np.asarray(timestamps)
        if poses.shape != (c.azimuths, 3) or timestamps.shape != (c.azimuths,):
            raise ShapeError(
                f"RadarSimulator.simulate: expected poses ({c.azimuths}, 3) and timestamps "
                f"({c.azimuths},), got {poses.shape} and {timestamps.shape}"
            )
        azimuths = self.azimuth_angles()
        s = c.rays_per_azimuth
        step_az = 2.0 * np.pi / c.azimuths
        ray_phi = (azimuths[:, None] + ((np.arange(s) + 0.5) / s - 0.5) * step_az).ravel()
        ray_pose = np.repeat(poses, s, axis=0)
        dr = c.range_step_bins * c.range_resolution
        n_samples = int(np.ceil(c.bins / c.range_step_bins))
        ranges = (np.arange(n_samples) + 0.5) * dr

        world = self._sample_world(ray_pose, ray_phi, ranges)
        cars = self._vehicles(traffic, poses)
        if len(cars):
            self._add_vehicles(cars, ray_pose, world, ranges)
        ground_gain = (
            _db(c.ground_db) * dr * (c.reference_range / np.maximum(ranges, c.min_range)) ** (c.ground_range_exponent)
        )
        ground_gain32 = ground_gain[None, :].astype(np.float32)
        grid = world["tau"].shape
        visible = {name: np.empty(grid, np.float32) for name in ("shadow_opaque", "shadow_partial", "partial")}
        returns = np.empty(grid, np.float32)
        for rows in _row_blocks(grid[0]):
            part = self._visibility(
                {name: world[name][rows] for name in ("tau", "slope", "above")},
                ranges,
                {name: v[rows] for name, v in visible.items()},
            )
            ground = self._seen(part, np.float32(c.ground_clutter_height))
            ground *= world["ground"][rows]
            ground *= ground_gain32
            returns[rows] = ground
        # structure returns where the weight is non-zero: elsewhere they add an exact +0
        at = np.flatnonzero(world["weight"] != 0)
        height_at = np.maximum(world["height"].reshape(-1)[at], np.float32(0.1))
        returns.reshape(-1)[at] += self._seen(visible, height_at, at) * world["weight"].reshape(-1)[at]
        self._add_points(returns, visible, ray_pose, ray_phi, ranges)
        gain = self.range_gain(ranges)
        returns *= gain[None, :].astype(np.float32)

        profile = self._beam(returns)  # (A, K)
        profile = self._artefacts(profile, ranges, rng)
        power = self._receiver(profile, rng)
        return RadarScan(
            timestamps=timestamps.astype(np.int64),
            azimuths=azimuths,
            valid=np.ones(c.azimuths, bool),
            power=power,
            range_resolution=c.range_resolution,
            first_bin_range=0.5 * c.range_resolution,
            source="sim",
        )

    def range_gain(self, ranges: np.ndarray) -> np.ndarray:
        """Power gain of a unit return at ``ranges`` (m): propagation and the sensor's
        range compensation, (reference / r) ** exponent, with a sensitivity-time-control
        dip at short range, 1 / (1 + (stc_range / r) ** 2)."""
        c = self.config
        r = np.maximum(ranges, c.min_range)
        return _db(c.gain_db) * (c.reference_range / r) ** c.range_exponent / (1.0 + (c.stc_range / r) ** 2)

    # ------------------------------------------------------------------ world sampling
    def _sample_world(self, ray_pose: np.ndarray, ray_phi: np.ndarray, ranges: np.ndarray) -> dict[str, np.ndarray]:
        """Per (ray, sample) from the raster: ``tau`` optical depth of partial occluders in the
        step, ``weight`` intercepted-and-returned fraction, ``ground`` relative ground
        backscatter, ``slope`` (h - beam height) / r of opaque structure (-inf elsewhere),
        ``height`` of the structure (m), ``above`` its (h - beam height) / r everywhere; and
        ``heading``, each ray's world angle (rad)."""
        from .scatter import EXTINCTION_SCALE, GROUND_SCALE, HEIGHT_SCALE, REFLECTIVITY_SCALE

        c = self.config
        reach = ranges[-1] + 1.0
        window = self._raster.window(
            ray_pose[:, 0].min() - reach,
            ray_pose[:, 1].min() - reach,
            ray_pose[:, 0].max() + reach,
            ray_pose[:, 1].max() + reach,
        )
        heading = ray_pose[:, 2] - ray_phi  # clockwise azimuth -> counter-clockwise world angle
        cos_h, sin_h = np.cos(heading), np.sin(heading)
        r32 = ranges.astype(np.float32)
        x = ray_pose[:, 0, None].astype(np.float32) + cos_h[:, None].astype(np.float32) * r32
        y = ray_pose[:, 1, None].astype(np.float32) + sin_h[:, None].astype(np.float32) * r32
        col, row = window.pixel_maps(x, y)
        layers = cv2.remap(window.layers, col, row, cv2.INTER_LINEAR, borderMode=cv2.BORDER_CONSTANT)
        shape = cv2.remap(
            window.shape, col, row, cv2.INTER_LINEAR, borderMode=cv2.BORDER_CONSTANT, borderValue=(128, 128, 0, 0)
        )
        dr = float(ranges[1] - ranges[0])
        alpha = layers[..., 0]
        extinction_dr = np.float32(dr / EXTINCTION_SCALE)
        # The weight -expm1(-alpha dr) x reflectivity is exactly +0 where alpha is 0 or both
        # reflectivity layers are 0 (leafless canopies), and the specular term adds an exact
        # +0 where the specular layer is 0: both are evaluated only where they can be
        # non-zero, element by element as over the whole grid.
        at = np.flatnonzero((alpha != 0) & ((layers[..., 1] | layers[..., 2]) != 0))
        rows = at // ranges.size
        layers_at = _gather_pixels(layers, at)
        specular = layers_at[:, 2]
        lobe = np.zeros(at.size, np.float32)
        lit = np.flatnonzero(specular)
        if lit.size:
            # cos^2(incidence) from doubled angles: (1 + cos 2(h - n)) / 2
            normal = _gather_pixels(shape, at[lit])
            c2n = normal[:, 0].astype(np.float32) * np.float32(1 / 127.5) - 1.0
            s2n = normal[:, 1].astype(np.float32) * np.float32(1 / 127.5) - 1.0
            ray = rows[lit]
            cos2 = 0.5 * (
                1.0
                + np.cos(2 * heading).astype(np.float32)[ray] * c2n
                + np.sin(2 * heading).astype(np.float32)[ray] * s2n
            )
            lobe[lit] = np.power(np.clip(cos2, 0.0, 1.0), np.float32(c.specular_exponent / 2.0))
        refl = (layers_at[:, 1].astype(np.float32) + specular.astype(np.float32) * lobe) * np.float32(
            1.0 / REFLECTIVITY_SCALE
        )
        opaque = shape[..., 3] >= 128
        depth = layers_at[:, 0].astype(np.float32) * extinction_dr
        if c.opaque_depth_bins and c.opaque_depth_bins != c.range_step_bins:
            depth[opaque.reshape(-1)[at]] *= np.float32(c.opaque_depth_bins / c.range_step_bins)
        weight = np.zeros(alpha.shape, np.float32)
        weight.reshape(-1)[at] = -np.expm1(-depth) * refl
        out = {name: np.empty(alpha.shape, np.float32) for name in ("tau", "ground", "slope", "height", "above")}
        for rows in _row_blocks(alpha.shape[0]):
            out["tau"][rows] = np.where(opaque[rows], np.float32(0.0), alpha[rows].astype(np.float32) * extinction_dr)
            out["ground"][rows] = layers[rows, :, 3].astype(np.float32) * np.float32(1.0 / GROUND_SCALE)
            height = out["height"][rows]
            np.multiply(shape[rows, :, 2].astype(np.float32), np.float32(1.0 / HEIGHT_SCALE), out=height)
            above = np.subtract(height, np.float32(c.beam_height), out=out["above"][rows])
            above /= r32
            out["slope"][rows] = np.where(opaque[rows], above, np.float32(-np.inf))
        return {**out, "weight": weight, "heading": heading}

    def _vehicles(self, traffic: CarSet | None, poses: np.ndarray) -> CarSet:
        """Parked and moving vehicles within reach of the scan."""
        sets = [s for s in (self.world.cars_drive, traffic) if s is not None and len(s)]
        if not sets:
            return CarSet.empty()
        cat = CarSet(
            *(
                np.concatenate([getattr(s, f) for s in sets])
                for f in ("xy", "yaw", "length", "width", "height", "colour")
            )
        )
        centre = poses[len(poses) // 2, :2]
        reach = self.config.max_range + float(np.ptp(poses[:, :2], axis=0).max()) + 5.0
        keep = np.hypot(*(cat.xy - centre).T) < reach
        return CarSet(
            cat.xy[keep], cat.yaw[keep], cat.length[keep], cat.width[keep], cat.height[keep], cat.colour[keep]
        )

    def _add_vehicles(
        self, cars: CarSet, ray_pose: np.ndarray, world: dict[str, np.ndarray], ranges: np.ndarray
    ) -> None:
        """Ray-box intersections (slab method, in each car's frame): each car's near face
        reflects with its incidence and occludes like opaque structure of the car's height."""
        c = self.config
        dr = float(ranges[1] - ranges[0])
        heading = world["heading"]
        cy, sy = np.cos(cars.yaw)[None, :], np.sin(cars.yaw)[None, :]
        ox = ray_pose[:, 0, None] - cars.xy[None, :, 0]
        oy = ray_pose[:, 1, None] - cars.xy[None, :, 1]
        lx, ly = cy * ox + sy * oy, -sy * ox + cy * oy  # ray origins in the car frames
        dx = cy * np.cos(heading)[:, None] + sy * np.sin(heading)[:, None]
        dy = -sy * np.cos(heading)[:, None] + cy * np.sin(heading)[:, None]
        hl, hw = cars.length[None, :] / 2.0, cars.width[None, :] / 2.0
        with np.errstate(divide="ignore", invalid="ignore"):
            ix, iy = 1.0 / np.where(dx == 0, 1e-12, dx), 1.0 / np.where(dy == 0, 1e-12, dy)
            tx1, tx2 = (-hl - lx) * ix, (hl - lx) * ix
            ty1, ty2 = (-hw - ly) * iy, (hw - ly) * iy
        tx_near, ty_near = np.minimum(tx1, tx2), np.minimum(ty1, ty2)
        t_near = np.maximum(tx_near, ty_near)
        t_far = np.minimum(np.maximum(tx1, tx2), np.maximum(ty1, ty2))
        hit = (t_near <= t_far) & (t_near > 0.0) & (t_near < ranges[-1])
        ray, car = np.nonzero(hit)
        if ray.size == 0:
            return
        tn = t_near[ray, car]
        cos_inc = np.where(tx_near[ray, car] >= ty_near[ray, car], np.abs(dx[ray, car]), np.abs(dy[ray, car]))
        refl = c.car_diffuse + c.car_specular * cos_inc**c.specular_exponent
        k = np.minimum((tn / dr - 0.5).round().astype(np.int64), ranges.size - 1)
        flat = ray * ranges.size + k
        h = cars.height[car]
        np.add.at(world["weight"].reshape(-1), flat, refl.astype(np.float32))
        np.maximum.at(world["height"].reshape(-1), flat, h.astype(np.float32))
        world["above"].reshape(-1)[flat] = (world["height"].reshape(-1)[flat] - np.float32(c.beam_height)) / ranges[
            k
        ].astype(np.float32)
        np.maximum.at(world["slope"].reshape(-1), flat, ((h - c.beam_height) / ranges[k]).astype(np.float32))

    def _visibility(
        self, world: dict[str, np.ndarray], ranges: np.ndarray, out: dict[str, np.ndarray] | None = None
    ) -> dict[str, np.ndarray]:
        """Line-of-sight terms per (ray, sample): ``shadow_opaque`` / ``shadow_partial``, the
        height (m) below which a target is hidden by opaque structure / by partial occluders
        in front of it (the running maximum of their elevation slopes, so a low wall or fence
        hides little of a house well behind it), and ``partial``, the two-way transmission
        exp(-2 x optical depth) of the partial occluders in front. ``out``: arrays to fill."""
        c = self.config
        r = ranges[None, :].astype(np.float32)
        tau = world["tau"]
        if out is None:
            out = {name: np.empty(tau.shape, np.float32) for name in ("shadow_opaque", "shadow_partial", "partial")}

        def shadow(slope: np.ndarray, horizon: np.ndarray) -> None:
            # beam height + (running maximum of the slopes before each sample) x r
            horizon[:, 0] = -np.inf
            np.maximum.accumulate(slope[:, :-1], axis=1, out=horizon[:, 1:])
            horizon *= r
            horizon += np.float32(c.beam_height)

        shadow(world["slope"], out["shadow_opaque"])
        shadow(np.where(tau > 0, world["above"], np.float32(-np.inf)), out["shadow_partial"])
        partial = np.cumsum(tau, axis=1, out=out["partial"])
        partial -= tau
        partial *= -2.0
        np.exp(partial, out=partial)
        return out

    def _seen(
        self, visible: dict[str, np.ndarray], height: np.ndarray | float, at: np.ndarray | None = None
    ) -> np.ndarray:
        """Two-way visible share of targets of ``height`` (m): the part above every shadow,
        plus the part only partial occluders hide times their transmission, plus a small leak
        for the part opaque structure hides. ``at``: flat (ray, sample) indices, else all."""

        def get(name: str) -> np.ndarray:
            v = visible[name]
            return v if at is None else v.reshape(-1)[at]

        leak = np.float32(_db(self.config.opaque_leak_db))
        hidden_opaque = get("shadow_opaque") / height
        np.clip(hidden_opaque, 0.0, 1.0, out=hidden_opaque)
        hidden = get("shadow_partial") / height
        np.clip(hidden, 0.0, 1.0, out=hidden)
        np.maximum(hidden_opaque, hidden, out=hidden)
        seen = 1.0 - hidden
        hidden -= hidden_opaque
        hidden *= get("partial")
        seen += hidden
        hidden_opaque *= leak
        seen += hidden_opaque
        return seen

    def _point_targets(self) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """(N, 2) positions, (N,) diameters m, reflectivities and heights m of poles and trunks."""
        if self._points is None:
            w, h = self.world, self.config.beam_height
            poles, trees = w.poles, w.trees
            refl_p = np.array([POINT_REFLECTIVITY.get(str(k), 2.0) for k in poles.kind])
            refl_p = refl_p * np.clip(poles.height / h, 0.2, 1.0)
            refl_t = np.full(len(trees), POINT_REFLECTIVITY["trunk"])
            xy = np.concatenate([poles.xy, trees.xy]).reshape(-1, 2)
            diam = 2.0 * np.concatenate([poles.radius, trees.trunk])
            height = np.maximum(np.concatenate([poles.height, trees.height]), 0.3)
            self._points = (xy, np.maximum(diam, 0.05), np.concatenate([refl_p, refl_t]), height)
        return self._points

    def _add_points(
        self,
        returns: np.ndarray,
        visible: dict[str, np.ndarray],
        ray_pose: np.ndarray,
        ray_phi: np.ndarray,
        ranges: np.ndarray,
    ) -> None:
        """Poles and trunks: split between the two nearest sub-rays and range samples, with
        the visibility (line of sight and partial occluders) at their place."""
        xy, diam, refl, height = self._point_targets()
        if xy.shape[0] == 0:
            return
        n_rays, n_samples = returns.shape
        dr = float(ranges[1] - ranges[0])
        mid = ray_pose[n_rays // 2]
        near = np.hypot(*(xy - mid[:2]).T) < ranges[-1] + 10.0
        xy, diam, refl, height = xy[near], diam[near], refl[near], height[near]
        step = 2.0 * np.pi / n_rays
        offset = ray_phi[0] - 0.5 * step  # ray j is centred at offset + (j + 0.5) * step

        def ray_index(pose: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
            d = xy - pose[..., :2]
            phi = np.mod(pose[..., 2] - np.arctan2(d[:, 1], d[:, 0]), 2.0 * np.pi)  # clockwise
            return np.mod((phi - offset) / step - 0.5, n_rays), np.hypot(d[:, 0], d[:, 1])

        u, _ = ray_index(mid)
        u, r = ray_index(ray_pose[np.round(u).astype(np.int64) % n_rays])  # its own azimuth's pose
        keep = (r > 0.5) & (r < ranges[-1])
        u, r, diam, refl, height = u[keep], r[keep], diam[keep], refl[keep], height[keep]
        strength = refl * np.minimum(diam / (r * step), 1.0)
        j0 = np.floor(u).astype(np.int64)
        fj = u - j0
        kf = np.clip(r / dr - 0.5, 0.0, n_samples - 1.001)
        k0 = np.floor(kf).astype(np.int64)
        fk = kf - k0
        flat_r = returns.reshape(-1)
        for dj, wj in ((0, 1.0 - fj), (1, fj)):
            j = (j0 + dj) % n_rays
            at = j * n_samples + k0
            occl = self._seen(visible, height, at)
            for dk, wk in ((0, 1.0 - fk), (1, fk)):
                np.add.at(flat_r, j * n_samples + k0 + dk, (strength * occl * wj * wk).astype(np.float32))

    # ------------------------------------------------------------------ sensor
    def _beam(self, returns: np.ndarray) -> np.ndarray:
        """Antenna pattern along azimuth, then integrate sub-rays into azimuths (A, K)."""
        c = self.config
        s = c.rays_per_azimuth
        ray_deg = 360.0 / returns.shape[0]
        # the sensor's own rotation over one azimuth (the box of the sub-ray mean) widens the lobe
        sigma = c.beamwidth_deg / 2.3548 / np.sqrt(2.0) / ray_deg  # two-way: one-way squared
        main = _circular_blur_rows(returns, sigma=sigma)
        profile = main.reshape(c.azimuths, s, -1).mean(axis=1)
        box = 2 * int(round(c.sidelobe_halfwidth_deg / (360.0 / c.azimuths))) + 1
        return profile + np.float32(_db(c.sidelobe_db)) * _circular_blur_rows(profile, box=box)

    def _artefacts(self, profile: np.ndarray, ranges: np.ndarray, rng: np.random.Generator) -> np.ndarray:
        """Range tails, multipath ghosts, range sidelobes and saturation streaks on (A, K)."""
        c = self.config
        a, k = profile.shape
        dr = float(ranges[1] - ranges[0])
        # depth structure and internal bounces: a one-sided exponential tail behind returns
        n_tail = max(2, int(round(4.0 * c.range_tail_m / dr)))
        w = np.exp(-np.arange(n_tail) * dr / c.range_tail_m)
        w = np.concatenate([[1.0 - _db(c.range_tail_db)], _db(c.range_tail_db) * w[1:] / w[1:].sum()])
        kernel = w[::-1].astype(np.float32)[None, :]
        out = cv2.filter2D(profile, -1, kernel, anchor=(n_tail - 1, 0), borderType=cv2.BORDER_CONSTANT)
        # multipath between the vehicle and a target: a weak copy at a multiple of its range
        src = np.arange(k) / c.ghost_range_factor
        i0 = np.floor(src).astype(np.int64)
        ghost = profile[:, i0] * (1.0 - (src - i0)) + profile[:, np.minimum(i0 + 1, k - 1)] * (src - i0)
        out += np.float32(_db(c.ghost_db) / c.ghost_range_factor) * ghost.astype(np.float32)
        half = int(round(c.range_sidelobe_halfwidth_m / dr))
        if half > 0:
            side = cv2.blur(profile, (2 * half + 1, 1), borderType=cv2.BORDER_CONSTANT)
            out += np.float32(_db(c.range_sidelobe_db)) * side
        # saturation streaks: an azimuth whose peak nears compression lights up along its
        # whole length, strongest near the sensor
        peak = profile.max(axis=1)
        excess_db = 10.0 * np.log10(np.maximum(peak, 1e-30)) - c.streak_threshold_db
        level = peak * _db(c.streak_db) * np.clip(excess_db / 6.0, 0.0, 1.0)
        fall = np.minimum(1.0, c.streak_range / np.maximum(ranges, 1e-3)) ** c.streak_exponent
        streak = (level[:, None] * fall[None, :]).astype(np.float32)
        return out + streak

    def _receiver(self, profile: np.ndarray, rng: np.random.Generator) -> np.ndarray:
        """Range bins, leakage, noise, speckle, compression and uint8 quantisation -> [0, 1]."""
        c = self.config
        signal = np.repeat(profile, c.range_step_bins, axis=1)[:, : c.bins]
        signal *= np.float32(1.0 / c.range_step_bins)
        signal = cv2.GaussianBlur(
            signal,
            (2 * int(np.ceil(3 * c.range_psf_bins)) + 1, 1),
            sigmaX=c.range_psf_bins,
            sigmaY=0.1,
            borderType=cv2.BORDER_REPLICATE,
        )
        r = (np.arange(c.bins) + 0.5) * c.range_resolution
        pts = np.array(c.leakage_db)
        leak = 10.0 ** (np.interp(r, pts[:, 0], pts[:, 1]) / 10.0)
        leak[r > pts[-1, 0]] = 0.0
        leak32 = leak[None, :].astype(np.float32)
        noise = np.full(c.azimuths, _db(c.noise_db))
        if c.stochastic:  # the noise level drifts slowly with azimuth
            jitter = _circular_blur_rows(rng.standard_normal((c.azimuths, 1)), sigma=c.noise_row_smooth)[:, 0]
            noise *= 10.0 ** (c.noise_row_jitter_db * jitter / max(float(jitter.std()), 1e-9) / 10.0)
        # receiver noise enters before the sensitivity time control, so it dips near the sensor too
        stc = 1.0 / (1.0 + (c.stc_range / np.maximum(r, c.min_range)) ** 2)
        field, da, db = self._speckle(rng) if c.stochastic else (None, 0, 0)
        p_sat = np.float32(_db(c.saturation_db))
        out = np.empty(signal.shape, np.float32)
        # elementwise from here on, in blocks of rows that stay in cache
        for rows, src in _row_pieces(c.azimuths, da):
            measured = signal[rows]
            measured += leak32
            measured += (noise[rows, None] * stc[None, :]).astype(np.float32)
            if field is not None:
                # measured[i, j] *= field[(i - da) % A, (j - db) % B]: the field circularly shifted
                measured[:, db:] *= field[src, : c.bins - db]
                measured[:, :db] *= field[src, c.bins - db :]
            compressed = measured / p_sat
            compressed += 1.0
            np.divide(measured, compressed, out=measured)
            out[rows] = _quantise(np.rint(measured, out=measured), c.quantisation_units_per_decade)
        return out

    def _speckle(self, rng: np.random.Generator) -> tuple[np.ndarray, int, int]:
        """(A, B) unit-mean exponential speckle, correlated along range and azimuth (|z|^2 of a
        complex Gaussian field smoothed by the range response and the beam overlap), and the
        circular shift (azimuths, bins) a scan applies to it: a fresh field unshifted, or one
        of the bank's (``speckle_bank`` > 0) at a random shift drawn from ``rng``."""
        c = self.config
        fields = int(c.speckle_bank)
        if not fields:
            return self._speckle_field(rng), 0, 0
        if self._speckle_bank is None:
            bank_rng = np.random.default_rng([0x5BEC, fields])
            self._speckle_bank = [self._speckle_field(bank_rng) for _ in range(fields)]
        k, da, db = rng.integers(fields), int(rng.integers(c.azimuths)), int(rng.integers(c.bins))
        return self._speckle_bank[k], da, db

    def _speckle_field(self, rng: np.random.Generator) -> np.ndarray:
        c = self.config
        kr = cv2.getGaussianKernel(2 * int(np.ceil(2.5 * c.speckle_range_bins)) + 1, c.speckle_range_bins)
        ka = cv2.getGaussianKernel(3, c.speckle_azimuth)
        z = rng.standard_normal((c.azimuths, c.bins, 2), dtype=np.float32)
        z = cv2.sepFilter2D(z, -1, kr, ka, borderType=cv2.BORDER_REFLECT)
        norm = 2.0 * float((kr**2).sum() * (ka**2).sum())  # E|z|^2 of the smoothed field
        return (z[..., 0] ** 2 + z[..., 1] ** 2) * np.float32(1.0 / norm)
