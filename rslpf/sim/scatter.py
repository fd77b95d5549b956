"""Rasterising a World into radar scatter layers (what the Navtech simulator marches rays over).

The layers are a north-up raster (pixel-is-area, as ``RasterGeoref``) over a window of the
world, stored as uint8 to keep memory small (a 470 m window at 0.25 m/px is ~24 MB):

- ``layers[..., 0]``: extinction alpha (1/m of power along a ray), ``EXTINCTION_SCALE`` per unit;
- ``layers[..., 1]``: diffuse backscatter of the intercepted power, ``REFLECTIVITY_SCALE`` per unit;
- ``layers[..., 2]``: specular backscatter (at normal incidence, falls with incidence angle);
- ``layers[..., 3]``: relative backscatter of the ground and low clutter (``GROUND_SCALE`` per
  unit): the cover's value times a log-normal texture fixed to the world (a hash of a 1 m
  lattice and the world's seed), so clutter is patchy and the same in every frame;
- ``shape[..., 0:2]``: (cos 2n, sin 2n) of the surface normal angle n of hard surfaces
  (walls, fences, facades) mapped from [-1, 1] to [0, 255]; the doubled angle makes the
  normal's sign irrelevant and interpolates safely (undefined normals shrink towards 0);
- ``shape[..., 2]``: height of the structure (m, ``HEIGHT_SCALE`` per m; 0 on open ground);
- ``shape[..., 3]``: 255 where the structure is opaque (buildings, walls, barriers): those
  occlude by line of sight over their top (a horizon), not by extinction, so a low wall hides
  little of a house well behind it; partial occluders (hedges, fences, canopies) attenuate.

Facades reflect only within ``FACADE_BAND`` of a footprint's outline, so nothing seen
through a building (the weak leak the simulator allows) lights up its interior.

Vehicles, poles and tree trunks are not rasterised: the simulator treats them analytically
(ray-box intersection, point scatterers), so thin or moving objects are never missed.
"""

from __future__ import annotations

import logging
from dataclasses import dataclass

import cv2
import numpy as np

from ..geometry import RasterGeoref
from .types import LineFeature, World

__all__ = [
    "Material",
    "BUILDING_MATERIALS",
    "LINE_MATERIALS",
    "GROUND_BACKSCATTER",
    "EXTINCTION_SCALE",
    "REFLECTIVITY_SCALE",
    "HEIGHT_SCALE",
    "GROUND_SCALE",
    "clutter_texture",
    "remap_coordinate",
    "WINDOW_GUARD_M",
    "ScatterWindow",
    "ScatterRaster",
]

log = logging.getLogger(__name__)

EXTINCTION_SCALE = 20.0  # uint8 units per 1/m: alpha up to 12.75 /m
HEIGHT_SCALE = 5.0  # uint8 units per m: heights up to 51 m
FACADE_BAND = 0.6  # m inside a footprint's outline that reflects
GROUND_SCALE = 60.0  # uint8 units per unit ground backscatter: up to 4.25
CLUTTER_LATTICE = 1.0  # m between the texture's random values
CLUTTER_SIGMA = 1.6  # std of the texture's log
STRUCTURE_LATTICE = 0.6  # m: the same for the reflectivity of structure
STRUCTURE_SIGMA = 1.6
REFLECTIVITY_SCALE = 50.0  # uint8 units per unit reflectivity: up to 5.1
_SHIFT = 4  # cv2 sub-pixel bits for drawing
_SUB = float(1 << _SHIFT)
_REMAP_STEPS = 32  # cv2.remap's bilinear weights come in 1/32 px steps (INTER_TAB_SIZE)
_BLOCK = 1 << 16  # elements per block of the pixel-map arithmetic
# A window is reused for a box only this far inside its edges: blurs and erosions near a
# window's edge see its border, not the world.
WINDOW_GUARD_M = 3.0


@dataclass(frozen=True)
class Material:
    """Radar behaviour of a vertical structure.

    ``transmission``: one-way power transmission through the object at normal incidence,
    within its shadow (ignored for opaque kinds: buildings, walls, barriers);
    ``diffuse``/``specular``: backscattered fraction of the intercepted power, isotropic and
    at normal incidence (falls as cos^m of the incidence).
    """

    transmission: float
    diffuse: float
    specular: float


# Footprints are filled: their extinction is a property of the facade plus interior.
BUILDING_MATERIALS: dict[str, Material] = {
    "brick": Material(0.0, 0.45, 1.6),
    "concrete": Material(0.0, 0.35, 1.8),
    "glass": Material(0.0, 0.15, 3.0),
    "metal": Material(0.0, 0.6, 4.0),
}
BUILDING_EXTINCTION = 8.0  # 1/m inside a footprint: opaque after ~0.5 m
LINE_MATERIALS: dict[str, Material] = {
    "wall": Material(0.05, 0.45, 1.2),
    "fence": Material(0.65, 0.45, 0.4),
    "hedge": Material(0.5, 0.45, 0.0),
    "barrier": Material(0.25, 0.5, 3.0),
    "kerb": Material(0.95, 0.15, 0.3),
}
CANOPY = Material(0.0, 0.015, 0.0)
CANOPY_EXTINCTION = 0.06  # 1/m of (winter, leafless) crown within the beam
CANOPY_BEAM_FRACTION = 0.6  # share of the fan beam a canopy blocks (the rest passes under it)
# Relative backscatter of flat ground (x the simulator's ground gain); smooth surfaces at
# grazing incidence return almost nothing.
GROUND_BACKSCATTER: dict[str, float] = {
    "road": 0.002,
    "pavement": 0.02,
    "car_park": 0.02,
    "courtyard": 0.1,
    "grass": 0.3,
    "field": 0.35,
    "garden": 1.0,  # shrubs, bins, bicycles: low clutter
    "water": 0.01,
    "default": 0.3,
}
_HARD_KINDS = ("wall", "fence", "barrier")
_OPAQUE_KINDS = ("wall", "barrier")


@dataclass(frozen=True)
class ScatterWindow:
    """uint8 scatter layers (H, W, 4) and shape layers (H, W, 4) over ``georef``'s extent."""

    layers: np.ndarray
    shape: np.ndarray
    georef: RasterGeoref

    def contains(self, x_min: float, y_min: float, x_max: float, y_max: float) -> bool:
        """Whether the box (world m) lies inside the window, ``WINDOW_GUARD_M`` from its edges."""
        bx0, by0, bx1, by1 = self.georef.bounds
        g = WINDOW_GUARD_M
        return bx0 + g <= x_min and by0 + g <= y_min and x_max <= bx1 - g and y_max <= by1 - g

    def pixel_maps(self, x: np.ndarray, y: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """float32 (col, row) maps for cv2.remap of world points x, y (m), the same sub-pixel
        position of a world point whatever the window's origin."""
        g = self.georef
        res = g.resolution
        x, y = np.asarray(x), np.asarray(y)
        col, row = np.empty(x.shape, np.float32), np.empty(y.shape, np.float32)
        x_origin, y_origin = round(g.x_left / res), -round(g.y_top / res)
        # remap_coordinate(x / res - 0.5, ...) elementwise, in blocks that stay in cache
        flat = (x.reshape(-1), y.reshape(-1), col.reshape(-1), row.reshape(-1))
        for i in range(0, x.size, _BLOCK):
            xb, yb, cb, rb = (a[i : i + _BLOCK] for a in flat)
            u = np.array(xb, np.float64)
            u /= res
            u -= 0.5
            _remap_coordinate_inplace(u, x_origin, cb)
            u = np.negative(yb, dtype=np.float64)
            u /= res
            u -= 0.5
            _remap_coordinate_inplace(u, y_origin, rb)
        return col, row


def remap_coordinate(u: np.ndarray, origin: int) -> np.ndarray:
    """float32 remap coordinates u - origin of coordinates ``u`` (float64, px of a grid fixed in
    the world), rounded to cv2.remap's 1/32 px so that the float32 value is exact: a world
    point gets the same interpolation weights in every window (float32 rounding of u - origin
    would depend on the origin)."""
    u = np.array(u, np.float64)
    return _remap_coordinate_inplace(u, origin, np.empty(u.shape, np.float32))


def _remap_coordinate_inplace(u: np.ndarray, origin: int, out: np.ndarray) -> np.ndarray:
    """``remap_coordinate`` of a float64 array it may overwrite, into float32 ``out``."""
    u *= _REMAP_STEPS
    np.rint(u, out=u)
    u -= origin * _REMAP_STEPS
    # the float64 quotient rounded to float32 on output, as (u / steps).astype(float32)
    return np.divide(u, _REMAP_STEPS, out=out)


def _line_material(line: LineFeature, beam_height: float) -> tuple[float, float, float]:
    """(tau at normal incidence, diffuse, specular) of a partial line; its shadow follows
    from its height (line of sight), its reflection from the share of the beam it fills."""
    m = LINE_MATERIALS.get(line.kind, LINE_MATERIALS["wall"])
    share = float(min(max(line.height / beam_height, 0.05), 1.0))
    return -np.log(max(m.transmission, 1e-3)), share * m.diffuse, share * m.specular


def clutter_texture(
    georef: RasterGeoref, seed: int, sigma: float = CLUTTER_SIGMA, lattice: float = CLUTTER_LATTICE
) -> np.ndarray:
    """(H, W) float32 log-normal texture of mean ~1 over the raster, bilinear between random
    values on a world-fixed lattice (hash of the lattice indices and ``seed``): the same
    world point gets the same value whatever window it is rasterised in."""
    from scipy.special import ndtri

    lat = lattice
    x0, y0, x1, y1 = georef.bounds
    i0, i1 = int(np.floor(x0 / lat)) - 1, int(np.ceil(x1 / lat)) + 1
    j0, j1 = int(np.floor(y0 / lat)) - 1, int(np.ceil(y1 / lat)) + 1
    jj, ii = np.meshgrid(
        np.arange(j1, j0 - 1, -1, dtype=np.int64), np.arange(i0, i1 + 1, dtype=np.int64), indexing="ij"
    )  # rows run south, as the raster
    key = (
        (ii & 0xFFFFFFFF).astype(np.uint64) * np.uint64(0x9E3779B97F4A7C15)
        ^ (jj & 0xFFFFFFFF).astype(np.uint64) * np.uint64(0xC2B2AE3D27D4EB4F)
        ^ np.uint64(((seed & 0xFFFFFFFF) * 0x165667B19E3779F9) & 0xFFFFFFFFFFFFFFFF)
    )
    for shift, mult in ((33, 0xFF51AFD7ED558CCD), (33, 0xC4CEB9FE1A85EC53)):
        key ^= key >> np.uint64(shift)
        key *= np.uint64(mult)
    key ^= key >> np.uint64(33)
    u = ((key >> np.uint64(11)).astype(np.float64) + 0.5) / float(1 << 53)
    values = np.exp(sigma * ndtri(u) - 0.5 * sigma**2).astype(np.float32)
    res = georef.resolution
    cols = remap_coordinate((x0 + (np.arange(georef.width) + 0.5) * res) / lat, i0)
    rows = remap_coordinate(-(y1 - (np.arange(georef.height) + 0.5) * res) / lat, -j1)
    map_x = np.ascontiguousarray(np.broadcast_to(cols[None, :], (georef.height, georef.width)))
    map_y = np.ascontiguousarray(np.broadcast_to(rows[:, None], (georef.height, georef.width)))
    return cv2.remap(values, map_x, map_y, cv2.INTER_LINEAR, borderMode=cv2.BORDER_REPLICATE)


class ScatterRaster:
    """Lazily rasterises a World's radar scatter layers around a region, caching the last
    window (consecutive frames of a drive reuse it until the vehicle leaves its margin)."""

    def __init__(self, world: World, resolution: float = 0.25, margin: float = 60.0, beam_height: float = 2.0) -> None:
        self.world = world
        self.resolution = float(resolution)
        self.margin = float(margin)
        self.beam_height = float(beam_height)
        self._window: ScatterWindow | None = None
        self._index: dict[str, tuple[list, np.ndarray]] | None = None
        self.windows_built = 0  # windows rasterised so far (a benchmark tells scans that built one)

    # --- spatial index: (objects, (N, 4) bounding boxes) per layer, built on first use ---
    def _build_index(self) -> dict[str, tuple[list, np.ndarray]]:
        def boxes(arrays: list[np.ndarray], pad: list[float]) -> np.ndarray:
            if not arrays:
                return np.zeros((0, 4))
            lo = np.array([a.min(0) for a in arrays]) - np.asarray(pad)[:, None]
            hi = np.array([a.max(0) for a in arrays]) + np.asarray(pad)[:, None]
            return np.concatenate([lo, hi], 1)

        w = self.world
        buildings = list(w.buildings_at_drive())
        lines = list(w.lines)
        roads = list(w.roads)
        areas = list(w.areas)
        return {
            "buildings": (buildings, boxes([b.footprint for b in buildings], [0.0] * len(buildings))),
            "lines": (lines, boxes([ln.points for ln in lines], [ln.thickness for ln in lines])),
            "roads": (roads, boxes([r.centreline for r in roads], [r.width / 2 for r in roads])),
            "areas": (areas, boxes([a.polygon for a in areas], [0.0] * len(areas))),
        }

    def _select(self, name: str, bbox: tuple[float, float, float, float]) -> list:
        assert self._index is not None
        objects, b = self._index[name]
        if not objects:
            return []
        x0, y0, x1, y1 = bbox
        keep = (b[:, 0] <= x1) & (b[:, 2] >= x0) & (b[:, 1] <= y1) & (b[:, 3] >= y0)
        return [objects[i] for i in np.flatnonzero(keep)]

    def window(self, x_min: float, y_min: float, x_max: float, y_max: float) -> ScatterWindow:
        """Scatter layers covering the box (world m), from the cache when it already does."""
        if self._window is not None and self._window.contains(x_min, y_min, x_max, y_max):
            return self._window
        if self._index is None:
            self._index = self._build_index()
        res = self.resolution
        x_left = np.floor((x_min - self.margin) / res) * res
        y_top = np.ceil((y_max + self.margin) / res) * res
        width = int(np.ceil((x_max + self.margin - x_left) / res))
        height = int(np.ceil((y_top - (y_min - self.margin)) / res))
        georef = RasterGeoref(float(x_left), float(y_top), res, height, width)
        self._window = None  # free the old window before allocating the new one
        self._window = self._rasterise(georef)
        self.windows_built += 1
        log.debug("rasterised scatter window %d x %d px at %.2f m/px", width, height, res)
        return self._window

    # --- drawing ---
    def _pts(self, georef: RasterGeoref, xy: np.ndarray) -> np.ndarray:
        rc = georef.pixel_from_world(xy)
        return np.round(rc[:, ::-1] * _SUB).astype(np.int32)  # (col, row) fixed point

    def _rasterise(self, georef: RasterGeoref) -> ScatterWindow:
        res, h, w = georef.resolution, georef.height, georef.width
        bbox = georef.bounds
        cover = np.full((h, w), GROUND_BACKSCATTER["default"], np.float32)
        for area in self._select("areas", bbox):
            value = GROUND_BACKSCATTER.get(area.kind, GROUND_BACKSCATTER["default"])
            cv2.fillPoly(cover, [self._pts(georef, area.polygon)], value, cv2.LINE_8, _SHIFT)
        for road in self._select("roads", bbox):
            cv2.polylines(
                cover,
                [self._pts(georef, road.centreline)],
                False,
                GROUND_BACKSCATTER["road"],
                max(1, int(round(road.width / res))),
                cv2.LINE_8,
                _SHIFT,
            )
        cover *= clutter_texture(georef, self.world.seed)
        ground = np.clip(np.rint(cover * GROUND_SCALE), 0, 255).astype(np.uint8)

        struct = np.zeros((h, w, 3), np.uint8)  # extinction, diffuse, specular
        height = np.zeros((h, w), np.uint8)
        hard = np.zeros((h, w), np.uint8)
        opaque = np.zeros((h, w), np.uint8)
        self._draw_canopies(struct, height, georef)
        for line in self._select("lines", bbox):
            thick_px = max(1, int(round(line.thickness / res)))
            pts = [self._pts(georef, line.points)]
            if line.kind in _OPAQUE_KINDS:
                m = LINE_MATERIALS[line.kind]
                colour = self._colour(BUILDING_EXTINCTION, m.diffuse, m.specular)
                cv2.polylines(opaque, pts, False, 255, thick_px, cv2.LINE_8, _SHIFT)
            else:
                tau, diffuse, specular = _line_material(line, self.beam_height)
                colour = self._colour(tau / (thick_px * res), diffuse, specular)
            cv2.polylines(struct, pts, False, colour, thick_px, cv2.LINE_8, _SHIFT)
            cv2.polylines(height, pts, False, self._height(line.height), thick_px, cv2.LINE_8, _SHIFT)
            if line.kind in _HARD_KINDS:
                cv2.polylines(hard, pts, False, 255, thick_px, cv2.LINE_8, _SHIFT)
        footprints = np.zeros((h, w), np.uint8)
        facade = np.zeros((h, w, 3), np.uint8)
        for b in self._select("buildings", bbox):
            m = BUILDING_MATERIALS.get(b.material, BUILDING_MATERIALS["brick"])
            poly = [self._pts(georef, b.footprint)]
            cv2.fillPoly(facade, poly, self._colour(BUILDING_EXTINCTION, m.diffuse, m.specular), cv2.LINE_8, _SHIFT)
            cv2.fillPoly(height, poly, self._height(b.height), cv2.LINE_8, _SHIFT)
            cv2.fillPoly(footprints, poly, 255, cv2.LINE_8, _SHIFT)
        band = max(1, int(round(FACADE_BAND / res)))
        inner = cv2.erode(footprints, np.ones((2 * band + 1, 2 * band + 1), np.uint8))
        facade[..., 1:][inner > 0] = 0
        inside = footprints > 0
        struct[inside] = facade[inside]
        hard |= footprints
        opaque |= footprints
        # structure is not uniform: windows, doors, pipes, corners, gaps in hedges
        texture = clutter_texture(georef, self.world.seed + 7919, STRUCTURE_SIGMA, STRUCTURE_LATTICE)
        for ch in (1, 2):
            struct[..., ch] = np.clip(np.rint(struct[..., ch] * texture), 0, 255).astype(np.uint8)
        layers = np.concatenate([struct, ground[..., None]], axis=2)
        shape = np.concatenate([self._normals(hard), height[..., None], opaque[..., None]], axis=2)
        return ScatterWindow(layers, shape, georef)

    @staticmethod
    def _height(h: float) -> int:
        return int(min(max(round(h * HEIGHT_SCALE), 1), 255))  # np.clip's overhead per object

    def _draw_canopies(self, struct: np.ndarray, height: np.ndarray, georef: RasterGeoref) -> None:
        trees = self.world.trees
        if len(trees) == 0:
            return
        radius = trees.radius * self.world.tree_growth
        x0, y0, x1, y1 = georef.bounds
        keep = (
            (trees.xy[:, 0] + radius >= x0)
            & (trees.xy[:, 0] - radius <= x1)
            & (trees.xy[:, 1] + radius >= y0)
            & (trees.xy[:, 1] - radius <= y1)
        )
        colour = self._colour(CANOPY_EXTINCTION * CANOPY_BEAM_FRACTION, CANOPY.diffuse * CANOPY_BEAM_FRACTION, 0.0)
        centres = self._pts(georef, trees.xy[keep])
        radii = np.maximum(np.round(radius[keep] / georef.resolution * _SUB), _SUB).astype(int)
        for (cx, cy), r, h in zip(centres, radii, trees.height[keep], strict=True):
            cv2.circle(struct, (int(cx), int(cy)), int(r), colour, -1, cv2.LINE_8, _SHIFT)
            cv2.circle(height, (int(cx), int(cy)), int(r), self._height(h), -1, cv2.LINE_8, _SHIFT)

    @staticmethod
    def _colour(extinction: float, diffuse: float, specular: float) -> tuple[int, int, int]:
        def q(v: float, scale: float) -> int:
            return int(min(max(round(v * scale), 0), 255))

        return (q(extinction, EXTINCTION_SCALE), q(diffuse, REFLECTIVITY_SCALE), q(specular, REFLECTIVITY_SCALE))

    @staticmethod
    def _normals(hard: np.ndarray) -> np.ndarray:
        """Doubled-angle normals (H, W, 2) uint8 from the gradient of the hard-surface mask."""
        m = cv2.GaussianBlur(hard.astype(np.float32) * (1.0 / 255.0), (0, 0), 1.0)
        gx = cv2.Sobel(m, cv2.CV_32F, 1, 0, ksize=3)  # d/dcol = d/dx (east)
        gy = -cv2.Sobel(m, cv2.CV_32F, 0, 1, ksize=3)  # -d/drow = d/dy (north)
        g2 = gx * gx + gy * gy
        inv = np.where(g2 > 1e-4, 1.0 / np.maximum(g2, 1e-12), 0.0).astype(np.float32)
        c2 = (gx * gx - gy * gy) * inv
        s2 = 2.0 * gx * gy * inv
        out = np.empty(hard.shape + (2,), np.uint8)
        out[..., 0] = np.clip(np.rint((c2 + 1.0) * 127.5), 0, 255)
        out[..., 1] = np.clip(np.rint((s2 + 1.0) * 127.5), 0, 255)
        return out
