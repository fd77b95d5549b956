"""Overhead imagery of a simulated world, as a satellite (or aerial survey) would take it.

The image shows the world on the day the imagery was taken: the buildings of
``world.buildings`` (including those removed by the drive's day, none of
``world.new_buildings``), trees at their canopy radius / ``world.tree_growth`` and the
parked cars of ``world.cars_imagery``. It is drawn with OpenCV at ``supersample`` times the
output resolution and area-averaged down. Per image, drawn from the seed: an off-nadir view
(roofs and canopies displaced from their footprints by height x tan(off-nadir) in one
direction), a sun (shadows cast by buildings, trees, walls, cars and poles), colour and
lighting, blur and JPEG compression, and a georeferencing error of the whole image: a shift and
a rotation about the image's centre, the rotation capped so that it moves no point of the image
by more than ``georef_rotation_max_m`` (a georeferencing error is a distance, as imagery
accuracy specifications state it: a rotation drawn in degrees alone would grow with the world).

The georeference reports the NOMINAL placement (``world.bounds``); the image content is in
truth placed by ``meta["georef_error"]``: a world point p appears where the georeference
puts ``c + R(dtheta) (p - c) + (dx, dy)``, with c = ``centre_xy``. A point at height z
appears displaced further by ``z * meta["parallax_m_per_m"]`` (east, north) before that.
"""

from __future__ import annotations

import logging
import math
import time
from dataclasses import asdict, dataclass, replace

import cv2
import numpy as np

from ..geometry import RasterGeoref
from ..maps.satellite import SatelliteMap
from . import SIM_VERSION
from .satellite_draw import Painter, draw_world
from .types import World

__all__ = ["SatelliteConfig", "ViewParams", "max_georef_rotation", "render_satellite", "world_to_image_point"]

log = logging.getLogger(__name__)


@dataclass(frozen=True)
class SatelliteConfig:
    """Ranges the per-image conditions are drawn from (uniform), and the rendering knobs."""

    supersample: int = 2
    off_nadir_deg: tuple[float, float] = (3.0, 17.0)
    sun_elevation_deg: tuple[float, float] = (25.0, 58.0)
    shadow_darkness: tuple[float, float] = (0.38, 0.55)
    georef_shift_m: tuple[float, float] = (0.5, 2.0)
    georef_rotation_deg: tuple[float, float] = (0.05, 0.4)
    georef_rotation_max_m: float = 8.0  # largest displacement the rotation causes (image corners)
    blur_sigma_px: tuple[float, float] = (0.35, 0.7)
    jpeg_quality: tuple[int, int] = (55, 85)
    texture: float = 1.0
    colour_variation: float = 1.0
    season: tuple[float, float] = (0.0, 1.0)

    @staticmethod
    def ideal() -> SatelliteConfig:
        """Nadir view, exact georeference, no blur or compression (for tests and debugging)."""
        return SatelliteConfig(
            off_nadir_deg=(0.0, 0.0),
            georef_shift_m=(0.0, 0.0),
            georef_rotation_deg=(0.0, 0.0),
            blur_sigma_px=(0.0, 0.0),
            jpeg_quality=(100, 100),
            colour_variation=0.0,
        )


@dataclass(frozen=True)
class ViewParams:
    """One image's conditions. Angles in radians, azimuths counter-clockwise from east."""

    off_nadir: float
    parallax_azimuth: float  # direction in which tall things appear displaced
    sun_azimuth: float  # direction towards the sun
    sun_elevation: float
    shadow_darkness: float
    georef_dx: float
    georef_dy: float
    georef_dtheta: float
    blur_sigma_px: float
    jpeg_quality: int
    season: float  # 0 lush summer .. 1 dry late summer / winter

    @property
    def parallax(self) -> np.ndarray:
        """Image displacement (east, north) per metre of height."""
        t = math.tan(self.off_nadir)
        return np.array([t * math.cos(self.parallax_azimuth), t * math.sin(self.parallax_azimuth)])

    @property
    def shadow(self) -> np.ndarray:
        """Ground displacement (east, north) of a shadow per metre of height."""
        k = 1.0 / math.tan(self.sun_elevation)
        return -k * np.array([math.cos(self.sun_azimuth), math.sin(self.sun_azimuth)])


def _draw_view(rng: np.random.Generator, cfg: SatelliteConfig) -> ViewParams:
    def u(r: tuple[float, float]) -> float:
        return float(rng.uniform(r[0], r[1])) if r[1] > r[0] else float(r[0])

    rot = math.radians(u(cfg.georef_rotation_deg)) * (1 if rng.random() < 0.5 else -1)
    shift, shift_dir = u(cfg.georef_shift_m), rng.uniform(0, 2 * np.pi)
    return ViewParams(
        off_nadir=math.radians(u(cfg.off_nadir_deg)),
        parallax_azimuth=float(rng.uniform(-np.pi, np.pi)),
        # Northern hemisphere: the sun is to the south (azimuth -90 deg = south, +-60 deg).
        sun_azimuth=float(-np.pi / 2 + rng.uniform(-np.pi / 3, np.pi / 3)),
        sun_elevation=math.radians(u(cfg.sun_elevation_deg)),
        shadow_darkness=u(cfg.shadow_darkness),
        georef_dx=shift * math.cos(shift_dir),
        georef_dy=shift * math.sin(shift_dir),
        georef_dtheta=rot,
        blur_sigma_px=u(cfg.blur_sigma_px),
        jpeg_quality=int(round(u((float(cfg.jpeg_quality[0]), float(cfg.jpeg_quality[1]))))),
        season=u(cfg.season),
    )


def max_georef_rotation(bounds: tuple[float, float, float, float], max_displacement_m: float) -> float:
    """The largest georeferencing rotation (rad) about the centre of a world of ``bounds``
    (x0, y0, x1, y1) m that moves none of its points by more than ``max_displacement_m``."""
    half_diagonal = 0.5 * math.hypot(bounds[2] - bounds[0], bounds[3] - bounds[1])
    return float(2.0 * math.asin(min(1.0, max_displacement_m / (2.0 * half_diagonal)))) if half_diagonal > 0 else 0.0


def world_to_image_point(map_: SatelliteMap, xy: np.ndarray, height: float | np.ndarray = 0.0) -> np.ndarray:
    """Where world points (..., 2) at ``height`` m truly appear in a rendered map, as (row, col)
    pixels of its georeference (parallax and georeferencing error applied)."""
    m = map_.meta
    xy = np.asarray(xy, dtype=np.float64) + np.asarray(height, dtype=np.float64)[..., None] * np.asarray(
        m["parallax_m_per_m"]
    )
    err = m["georef_error"]
    c = np.asarray(err["centre_xy"])
    ct, st = math.cos(err["dtheta_rad"]), math.sin(err["dtheta_rad"])
    d = xy - c
    shown = c + np.stack([ct * d[..., 0] - st * d[..., 1], st * d[..., 0] + ct * d[..., 1]], -1)
    shown = shown + (err["dx_m"], err["dy_m"])
    return map_.georef.pixel_from_world(shown)


def _value_noise(shape: tuple[int, int], cell_px: float, rng: np.random.Generator) -> np.ndarray:
    """Smooth noise of unit standard deviation with features ~``cell_px`` pixels across."""
    h, w = shape
    gh, gw = max(2, int(h / cell_px) + 3), max(2, int(w / cell_px) + 3)
    grid = rng.standard_normal((gh, gw)).astype(np.float32)
    big = cv2.resize(grid, (int(gw * cell_px), int(gh * cell_px)), interpolation=cv2.INTER_CUBIC)
    out = big[:h, :w]
    if out.shape != (h, w):
        out = cv2.resize(grid, (w, h), interpolation=cv2.INTER_CUBIC)
    return out / max(float(out.std()), 1e-6)


def _finish(
    rgb: np.ndarray, tex: np.ndarray, view: ViewParams, cfg: SatelliteConfig, rng: np.random.Generator
) -> np.ndarray:
    """Texture, lighting, colour grading, blur and JPEG at the output resolution."""
    h, w = rgb.shape[:2]
    fine = cv2.GaussianBlur(rng.standard_normal((h, w)).astype(np.float32), (0, 0), 0.6)
    fine /= max(float(fine.std()), 1e-6)
    patches = _value_noise((h, w), 7.0, rng)
    grain = 0.55 * fine + 0.45 * patches
    light = _value_noise((h, w), 70.0, rng)
    img = rgb * (1.0 + 0.32 * cfg.texture * tex * grain)[..., None]
    img *= (1.0 + 0.05 * cfg.colour_variation * light)[..., None]
    v = cfg.colour_variation
    gains = 1.0 + v * rng.normal(0.0, 0.04, 3)
    exposure = 1.0 + v * rng.uniform(-0.1, 0.1)
    gamma = 1.0 + v * rng.uniform(-0.1, 0.1)
    saturation = 1.0 + v * rng.uniform(-0.2, 0.1)
    haze = v * rng.uniform(0.0, 0.1)
    img = np.clip(img * (gains * exposure).astype(np.float32), 0.0, 1.0) ** np.float32(gamma)
    lum = img.mean(axis=2, keepdims=True)
    img = lum + np.float32(saturation) * (img - lum)
    img = img * np.float32(1 - haze) + np.float32(haze) * np.array([0.72, 0.74, 0.78], np.float32)
    if view.blur_sigma_px > 0:
        img = cv2.GaussianBlur(img, (0, 0), view.blur_sigma_px)
    img = np.clip(img, 0.0, 1.0)
    if view.jpeg_quality < 100:
        u8 = np.round(img[..., ::-1] * 255).astype(np.uint8)
        ok, buf = cv2.imencode(".jpg", u8, [cv2.IMWRITE_JPEG_QUALITY, view.jpeg_quality])
        if ok:
            img = cv2.imdecode(buf, cv2.IMREAD_COLOR)[..., ::-1].astype(np.float32) / 255.0
    return np.ascontiguousarray(img, dtype=np.float32)


def render_satellite(
    world: World, resolution: float = 0.8665, seed: int | None = None, config: SatelliteConfig | None = None
) -> SatelliteMap:
    """Render ``world`` as a north-up RGB SatelliteMap at ``resolution`` m/px (crs "local").

    ``seed`` (default: derived from ``world.seed``) draws the view, sun, colours, noise and
    georeferencing error; everything drawn is recorded in the map's ``meta``.
    """
    cfg = config or SatelliteConfig()
    start = time.perf_counter()
    seed = int(seed) if seed is not None else int(np.random.SeedSequence([world.seed, 7411]).generate_state(1)[0])
    rng = np.random.default_rng(seed)
    view = _draw_view(rng, cfg)
    x0, y0, x1, y1 = world.bounds
    cap = max_georef_rotation((x0, y0, x1, y1), cfg.georef_rotation_max_m)
    if abs(view.georef_dtheta) > cap:
        view = replace(view, georef_dtheta=math.copysign(cap, view.georef_dtheta))
    width = int(math.ceil((x1 - x0) / resolution - 1e-6))
    height = int(math.ceil((y1 - y0) / resolution - 1e-6))
    georef = RasterGeoref(float(x0), float(y1), float(resolution), height, width)
    ss = max(1, int(cfg.supersample))
    centre = np.array([(x0 + x1) / 2, (y0 + y1) / 2])
    painter = Painter((height * ss, width * ss), georef, ss, view, centre)
    draw_world(painter, world, view, rng, cfg)
    rgb = cv2.resize(painter.rgb, (width, height), interpolation=cv2.INTER_AREA).astype(np.float32) / 255.0
    tex = cv2.resize(painter.tex, (width, height), interpolation=cv2.INTER_AREA).astype(np.float32) / 255.0
    rgb *= (cv2.resize(painter.mod, (width, height), interpolation=cv2.INTER_AREA).astype(np.float32) / 128.0)[
        ..., None
    ]
    image = _finish(rgb, tex, view, cfg, rng)
    meta = {
        "sim_version": SIM_VERSION,
        "world_kind": world.kind,
        "world_seed": int(world.seed),
        "seed": seed,
        "resolution_m": float(resolution),
        "view": asdict(view),
        "parallax_m_per_m": view.parallax.tolist(),
        "shadow_m_per_m": view.shadow.tolist(),
        "georef_error": {
            "dx_m": view.georef_dx,
            "dy_m": view.georef_dy,
            "dtheta_rad": view.georef_dtheta,
            "centre_xy": centre.tolist(),
        },
        "tree_radius_scale": 1.0 / world.tree_growth,
        "config": asdict(cfg),
        "render_seconds": time.perf_counter() - start,
    }
    log.debug("rendered %s satellite %dx%d in %.2f s", world.kind, width, height, meta["render_seconds"])
    return SatelliteMap(image, georef, crs="local", source=f"sim:{world.kind}:{world.seed}:sat{seed}", meta=meta)
