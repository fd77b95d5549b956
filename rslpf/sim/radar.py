"""Navtech CTS350-X simulator: polar scans of a World, one pose per azimuth.

Each azimuth is cast from its own pose, so motion distortion within the 250 ms sweep arises
by itself. Per scan (all vectorised in numpy / OpenCV):

1. sub-rays (``rays_per_azimuth`` per azimuth) sample the uint8 scatter raster
   (``rslpf.sim.scatter``) every ``range_step_bins`` bins with bilinear ``cv2.remap``;
2. vehicles (parked ``cars_drive`` and per-frame ``traffic``) are intersected analytically
   (ray-box), so they occlude and reflect with their face's incidence angle;
3. two-way transmission exp(-2 * optical depth) gives occlusion with partial penetration
   (hedges, canopies and fences transmit a fraction, walls a little); returns are the
   intercepted power x (diffuse + specular cos^m(incidence)) plus a weak ground term;
4. poles and tree trunks are point scatterers split between their two nearest sub-rays and
   range samples, attenuated by what lies in front of them;
5. range-dependent gain, the beam (Gaussian main lobe plus a sidelobe pedestal) along
   azimuth, multipath ghosts (a weaker, delayed copy), saturation streaks across whole
   azimuths next to strong reflectors, range sidelobes;
6. to range bins with the range point-spread function, near-range leakage, receiver noise
   and range/azimuth-correlated complex speckle; quantised like the sensor (uint8 of
   ~0.99 x 20 log10 of an integer amplitude count).
"""

from __future__ import annotations

import logging
from dataclasses import dataclass

import cv2
import numpy as np

from ..errors import ShapeError
from ..geometry import as_poses
from ..radar import RadarScan
from .scatter import ScatterRaster
from .types import CarSet, World

__all__ = ["RadarConfig", "RadarSimulator", "POINT_REFLECTIVITY"]

log = logging.getLogger(__name__)

# Point scatterers: (reflectivity of a beam-filling cylinder, minimum radius m).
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
    range_step_bins: int = 2  # ray samples every this many bins
    beam_height: float = 2.0  # m: objects lower than this block/reflect a share of the beam
    # antenna and range response
    beamwidth_deg: float = 1.8  # two-way main lobe FWHM
    sidelobe_db: float = -33.0  # azimuth sidelobe pedestal (total energy relative to the main lobe)
    sidelobe_halfwidth_deg: float = 12.0
    range_psf_bins: float = 2.2  # Gaussian sigma of the range point-spread (power), bins
    range_sidelobe_db: float = -30.0  # range sidelobe pedestal energy
    range_sidelobe_halfwidth_m: float = 1.5
    # scene gains
    gain_db: float = 60.0  # power of a unit return at the reference range
    reference_range: float = 10.0  # m
    range_exponent: float = 2.5  # returns fall as (reference / r) ** exponent (power)
    min_range: float = 2.0  # m: the range gain is flat below this
    specular_exponent: float = 6.0  # specular lobe cos^m(incidence)
    ground_db: float = -30.0  # ground backscatter per metre of ray, relative to a unit return
    ground_range_exponent: float = 1.0  # extra fall of the ground term (grazing angle)
    car_transmission: float = 0.15
    car_diffuse: float = 0.6
    car_specular: float = 4.0
    # artefacts
    ghost_db: float = -12.0  # multipath copy relative to the direct return
    ghost_delay_m: tuple[float, float] = (3.0, 16.0)
    streak_threshold_db: float = 63.0  # a return above this saturates its azimuth
    streak_db: float = -45.0  # streak level relative to the saturating return
    saturation_db: float = 71.0  # receiver compression point
    # receiver
    noise_db: float = 3.2  # mean receiver noise power
    noise_row_jitter_db: float = 0.8  # per-azimuth noise level spread (std)
    speckle_range_bins: float = 3.6  # Gaussian sigma of the complex field along range, bins
    speckle_azimuth: float = 0.7  # ... and along azimuth, azimuths
    leakage_db: tuple[tuple[float, float], ...] = (
        (0.0, 15.5), (0.25, 15.5), (0.7, 24.0), (1.1, 22.0), (1.4, 13.0), (1.7, 10.5),
        (2.2, 10.5), (2.6, 6.0), (3.2, 0.0),
    )  # (range m, dB) of the near-range self return
    quantisation_units_per_decade: float = 19.8

    @property
    def max_range(self) -> float:
        return self.bins * self.range_resolution

    @property
    def sweep_us(self) -> float:
        return 1e6 / self.rotation_hz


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
        out = cv2.GaussianBlur(padded, (1, 2 * half + 1), sigmaX=0.1, sigmaY=sigma,
                               borderType=cv2.BORDER_REPLICATE)
    else:
        out = cv2.blur(padded, (1, 2 * half + 1), borderType=cv2.BORDER_REPLICATE)
    return out[half:-half]


class RadarSimulator:
    """Simulates Navtech polar scans of a World; rasterisation is lazy and cached."""

    def __init__(self, world: World, config: RadarConfig = RadarConfig()) -> None:
        self.world = world
        self.config = config
        self._raster = ScatterRaster(world, config.raster_resolution, config.raster_margin,
                                     config.beam_height)
        self._points: tuple[np.ndarray, np.ndarray, np.ndarray] | None = None

    # ------------------------------------------------------------------ public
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

        tau, weight, ground, heading = self._sample_world(ray_pose, ray_phi, ranges)
        cars = self._vehicles(traffic, poses)
        if len(cars):
            self._add_vehicles(cars, ray_pose, heading, ranges, tau, weight)
        depth = np.cumsum(tau, axis=1) - tau  # optical depth in front of each sample
        trans2 = np.exp(-2.0 * depth)
        ground_gain = _db(c.ground_db) * dr * (c.reference_range / np.maximum(ranges, c.min_range)) ** (
            c.ground_range_exponent)
        returns = trans2 * (weight + ground * ground_gain[None, :].astype(np.float32))
        self._add_points(returns, trans2, ray_pose, ray_phi, ranges)
        gain = _db(c.gain_db) * (c.reference_range / np.maximum(ranges, c.min_range)) ** c.range_exponent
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

    # ------------------------------------------------------------------ world sampling
    def _sample_world(
        self, ray_pose: np.ndarray, ray_phi: np.ndarray, ranges: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """Per (ray, sample): optical depth of the step, intercepted-and-returned weight,
        relative ground backscatter; and each ray's world heading (rad)."""
        from .scatter import EXTINCTION_SCALE, REFLECTIVITY_SCALE

        c = self.config
        reach = ranges[-1] + 1.0
        window = self._raster.window(ray_pose[:, 0].min() - reach, ray_pose[:, 1].min() - reach,
                                     ray_pose[:, 0].max() + reach, ray_pose[:, 1].max() + reach)
        heading = ray_pose[:, 2] - ray_phi  # clockwise azimuth -> counter-clockwise world angle
        cos_h, sin_h = np.cos(heading), np.sin(heading)
        r32 = ranges.astype(np.float32)
        x = ray_pose[:, 0, None].astype(np.float32) + cos_h[:, None].astype(np.float32) * r32
        y = ray_pose[:, 1, None].astype(np.float32) + sin_h[:, None].astype(np.float32) * r32
        col, row = window.pixel_maps(x, y)
        layers = cv2.remap(window.layers, col, row, cv2.INTER_LINEAR, borderMode=cv2.BORDER_CONSTANT)
        normals = cv2.remap(window.normals, col, row, cv2.INTER_LINEAR, borderMode=cv2.BORDER_CONSTANT,
                            borderValue=(128, 128))
        dr = float(ranges[1] - ranges[0]) if ranges.size > 1 else float(ranges[0] * 2)
        tau = layers[..., 0].astype(np.float32) * np.float32(dr / EXTINCTION_SCALE)
        # cos^2(incidence) from doubled angles: (1 + cos 2(h - n)) / 2
        c2n = normals[..., 0].astype(np.float32) * np.float32(1 / 127.5) - 1.0
        s2n = normals[..., 1].astype(np.float32) * np.float32(1 / 127.5) - 1.0
        cos2 = 0.5 * (1.0 + np.cos(2 * heading)[:, None].astype(np.float32) * c2n
                      + np.sin(2 * heading)[:, None].astype(np.float32) * s2n)
        lobe = np.power(np.clip(cos2, 0.0, 1.0), np.float32(c.specular_exponent / 2.0))
        refl = (layers[..., 1].astype(np.float32) + layers[..., 2].astype(np.float32) * lobe) * np.float32(
            1.0 / REFLECTIVITY_SCALE)
        weight = -np.expm1(-tau) * refl
        ground = layers[..., 3].astype(np.float32) * np.float32(1.0 / 255.0)
        return tau, weight, ground, heading

    def _vehicles(self, traffic: CarSet | None, poses: np.ndarray) -> CarSet:
        """Parked and moving vehicles within reach of the scan."""
        sets = [s for s in (self.world.cars_drive, traffic) if s is not None and len(s)]
        if not sets:
            return CarSet.empty()
        cat = CarSet(*(np.concatenate([getattr(s, f) for s in sets]) for f in
                       ("xy", "yaw", "length", "width", "height", "colour")))
        centre = poses[len(poses) // 2, :2]
        reach = self.config.max_range + float(np.ptp(poses[:, :2], axis=0).max()) + 5.0
        keep = np.hypot(*(cat.xy - centre).T) < reach
        return CarSet(cat.xy[keep], cat.yaw[keep], cat.length[keep], cat.width[keep], cat.height[keep],
                      cat.colour[keep])

    def _add_vehicles(
        self, cars: CarSet, ray_pose: np.ndarray, heading: np.ndarray, ranges: np.ndarray,
        tau: np.ndarray, weight: np.ndarray,
    ) -> None:
        """Ray-box intersections (slab method, in each car's frame) into tau and weight."""
        c = self.config
        dr = float(ranges[1] - ranges[0])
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
        share = np.clip(cars.height[car] / c.beam_height, 0.3, 1.0)
        transmission = 1.0 - share * (1.0 - c.car_transmission)
        refl = share * (c.car_diffuse + c.car_specular * cos_inc ** c.specular_exponent)
        k = np.minimum((tn / dr).astype(np.int64), tau.shape[1] - 1)
        flat = ray * tau.shape[1] + k
        np.add.at(tau.reshape(-1), flat, (-np.log(transmission)).astype(np.float32))
        np.add.at(weight.reshape(-1), flat, ((1.0 - transmission) * refl).astype(np.float32))

    def _point_targets(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(N, 2) positions, (N,) diameters m and (N,) reflectivities of poles and trunks."""
        if self._points is None:
            w, h = self.world, self.config.beam_height
            poles, trees = w.poles, w.trees
            refl_p = np.array([POINT_REFLECTIVITY.get(str(k), 2.0) for k in poles.kind])
            refl_p = refl_p * np.clip(poles.height / h, 0.2, 1.0)
            refl_t = np.full(len(trees), POINT_REFLECTIVITY["trunk"])
            xy = np.concatenate([poles.xy, trees.xy]).reshape(-1, 2)
            diam = 2.0 * np.concatenate([poles.radius, trees.trunk])
            self._points = (xy, np.maximum(diam, 0.05), np.concatenate([refl_p, refl_t]))
        return self._points

    def _add_points(
        self, returns: np.ndarray, trans2: np.ndarray, ray_pose: np.ndarray, ray_phi: np.ndarray,
        ranges: np.ndarray,
    ) -> None:
        xy, diam, refl = self._point_targets()
        if xy.shape[0] == 0:
            return
        n_rays, n_samples = returns.shape
        dr = float(ranges[1] - ranges[0])
        mid = ray_pose[n_rays // 2]
        near = np.hypot(*(xy - mid[:2]).T) < ranges[-1] + 10.0
        xy, diam, refl = xy[near], diam[near], refl[near]
        step = 2.0 * np.pi / n_rays
        offset = ray_phi[0] - 0.5 * step  # ray j is centred at offset + (j + 0.5) * step

        def ray_index(pose: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
            d = xy - pose[..., :2]
            phi = np.mod(pose[..., 2] - np.arctan2(d[:, 1], d[:, 0]), 2.0 * np.pi)  # clockwise
            return np.mod((phi - offset) / step - 0.5, n_rays), np.hypot(d[:, 0], d[:, 1])

        u, _ = ray_index(mid)
        u, r = ray_index(ray_pose[np.round(u).astype(np.int64) % n_rays])  # its own azimuth's pose
        keep = (r > 0.5) & (r < ranges[-1])
        u, r, diam, refl = u[keep], r[keep], diam[keep], refl[keep]
        strength = refl * np.minimum(diam / (r * step), 1.0)
        j0 = np.floor(u).astype(np.int64)
        fj = u - j0
        kf = np.clip(r / dr - 0.5, 0.0, n_samples - 1.001)
        k0 = np.floor(kf).astype(np.int64)
        fk = kf - k0
        flat_r, flat_t = returns.reshape(-1), trans2.reshape(-1)
        for dj, wj in ((0, 1.0 - fj), (1, fj)):
            j = (j0 + dj) % n_rays
            occl = flat_t[j * n_samples + k0]
            for dk, wk in ((0, 1.0 - fk), (1, fk)):
                np.add.at(flat_r, j * n_samples + k0 + dk, (strength * occl * wj * wk).astype(np.float32))

    # ------------------------------------------------------------------ sensor
    def _beam(self, returns: np.ndarray) -> np.ndarray:
        """Antenna pattern along azimuth, then integrate sub-rays into azimuths (A, K)."""
        c = self.config
        s = c.rays_per_azimuth
        ray_deg = 360.0 / returns.shape[0]
        # the sensor's own rotation over one azimuth (the box of the sub-ray mean) widens the lobe
        sigma = c.beamwidth_deg / 2.3548 / ray_deg
        main = _circular_blur_rows(returns, sigma=sigma)
        profile = main.reshape(c.azimuths, s, -1).mean(axis=1)
        box = 2 * int(round(c.sidelobe_halfwidth_deg / (360.0 / c.azimuths))) + 1
        return profile + np.float32(_db(c.sidelobe_db)) * _circular_blur_rows(profile, box=box)

    def _artefacts(self, profile: np.ndarray, ranges: np.ndarray, rng: np.random.Generator) -> np.ndarray:
        """Multipath ghosts, range sidelobes and saturation streaks on the (A, K) profile."""
        c = self.config
        a, k = profile.shape
        dr = float(ranges[1] - ranges[0])
        # ghost delay: smooth over azimuth (the same pair of reflectors over a sector)
        knots = rng.uniform(*c.ghost_delay_m, size=max(4, a // 25))
        delay = np.interp(np.arange(a), np.linspace(0, a, knots.size, endpoint=False), knots, period=a)
        shift = np.round(delay / dr).astype(np.int64)
        src = np.arange(k)[None, :] - shift[:, None]
        ghost = np.where(src >= 0, np.take_along_axis(profile, np.clip(src, 0, k - 1), axis=1), 0.0)
        out = profile + np.float32(_db(c.ghost_db)) * ghost.astype(np.float32)
        half = int(round(c.range_sidelobe_halfwidth_m / dr))
        if half > 0:
            side = cv2.blur(profile, (2 * half + 1, 1), borderType=cv2.BORDER_CONSTANT)
            out += np.float32(_db(c.range_sidelobe_db)) * side
        peak = profile.max(axis=1)
        excess = peak / _db(c.streak_threshold_db)
        streak = np.where(excess > 1.0, peak * _db(c.streak_db), 0.0).astype(np.float32)
        return out + streak[:, None]

    def _receiver(self, profile: np.ndarray, rng: np.random.Generator) -> np.ndarray:
        """Range bins, leakage, noise, speckle, compression and uint8 quantisation -> [0, 1]."""
        c = self.config
        signal = np.repeat(profile, c.range_step_bins, axis=1)[:, : c.bins] * np.float32(1.0 / c.range_step_bins)
        signal = cv2.GaussianBlur(signal, (2 * int(np.ceil(3 * c.range_psf_bins)) + 1, 1),
                                  sigmaX=c.range_psf_bins, sigmaY=0.1, borderType=cv2.BORDER_REPLICATE)
        r = (np.arange(c.bins) + 0.5) * c.range_resolution
        pts = np.array(c.leakage_db)
        leak = 10.0 ** (np.interp(r, pts[:, 0], pts[:, 1], right=pts[-1, 1]) / 10.0)
        leak[r > pts[-1, 0]] = 0.0
        row_noise = _db(c.noise_db) * 10.0 ** (rng.normal(0.0, c.noise_row_jitter_db, c.azimuths) / 10.0)
        mean_power = signal + leak[None, :].astype(np.float32) + row_noise[:, None].astype(np.float32)
        z = rng.standard_normal((c.azimuths, c.bins, 2), dtype=np.float32)
        ks = 2 * int(np.ceil(2.5 * c.speckle_range_bins)) + 1
        z = cv2.GaussianBlur(z, (ks, 3), sigmaX=c.speckle_range_bins, sigmaY=c.speckle_azimuth,
                             borderType=cv2.BORDER_REFLECT)
        speckle = z[..., 0] ** 2 + z[..., 1] ** 2
        speckle *= np.float32(1.0 / speckle.mean())
        measured = mean_power * speckle
        p_sat = _db(c.saturation_db)
        measured = measured / (1.0 + measured / p_sat)
        counts = np.rint(measured)
        level = np.rint(c.quantisation_units_per_decade * np.log10(np.maximum(counts, 1.0)))
        return (np.clip(level, 0, 255) / 255.0).astype(np.float32)
