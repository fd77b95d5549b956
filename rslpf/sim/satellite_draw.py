"""Drawing a World onto a supersampled canvas (used by ``rslpf.sim.satellite``).

``Painter`` holds three uint8 canvases: RGB, a texture-strength mask (how much grain the
finishing step adds) and a shadow mask. Every world point goes through one affine map that
includes the image's georeferencing error; points at height z are first displaced by
z x parallax. Draw order: ground cover, roads, markings, parked cars, low walls/hedges,
shadows (applied at once), then buildings and tree canopies from the lowest to the tallest,
then poles.
"""

from __future__ import annotations

import math

import cv2
import numpy as np

from ..geometry import RasterGeoref
from .types import Building, World

__all__ = ["Painter", "draw_world"]

SHIFT = 3
ONE = 1 << SHIFT

_AREA_ORDER = ("field", "grass", "garden", "courtyard", "water", "car_park", "pavement")
_AREA_COLOUR = {
    "field": (0.4, 0.46, 0.26),
    "grass": (0.31, 0.39, 0.22),
    "garden": (0.3, 0.36, 0.21),
    "courtyard": (0.31, 0.46, 0.22),
    "water": (0.12, 0.2, 0.22),
    "car_park": (0.38, 0.38, 0.39),
    "pavement": (0.52, 0.51, 0.49),
}
_AREA_TEXTURE = {
    "field": 0.3,
    "grass": 0.35,
    "garden": 0.45,
    "courtyard": 0.2,
    "water": 0.05,
    "car_park": 0.15,
    "pavement": 0.15,
}
_GREEN_KINDS = ("field", "grass", "garden", "courtyard")
_ASPHALT = {"street": 0.31, "main": 0.27, "ring": 0.27, "carriageway": 0.33, "slip": 0.32, "roundabout": 0.29}
_FACADE = {
    "brick": (0.5, 0.34, 0.27),
    "concrete": (0.6, 0.59, 0.56),
    "glass": (0.27, 0.33, 0.39),
    "metal": (0.6, 0.6, 0.6),
}


def _u8(c) -> tuple[int, int, int]:
    r, g, b = (min(255, max(0, int(float(v) * 255.0))) for v in c)
    return (r, g, b)


def _seasonal(c: np.ndarray, season: float) -> np.ndarray:
    """Greens drift towards straw and brown as ``season`` goes from 0 to 1."""
    c = np.asarray(c, dtype=np.float64)
    dry = c.mean() * np.array([1.25, 1.12, 0.8])
    return (1 - 0.55 * season) * c + 0.55 * season * dry


class Painter:
    """Supersampled canvases and the world -> canvas map (with the georeferencing error)."""

    def __init__(self, shape: tuple[int, int], georef: RasterGeoref, ss: int, view, centre: np.ndarray):
        h, w = shape
        self.rgb = np.zeros((h, w, 3), np.uint8)
        self.tex = np.zeros((h, w), np.uint8)
        self.shade = np.zeros((h, w), np.uint8)
        self.mod = np.full((h, w), 128, np.uint8)  # brightness modulation, 128 = none
        rs = georef.resolution / ss
        self.px_per_m = 1.0 / rs
        ct, st = math.cos(view.georef_dtheta), math.sin(view.georef_dtheta)
        rot = np.array([[ct, -st], [st, ct]])
        scale = np.array([[1 / rs, 0.0], [0.0, -1 / rs]])
        shift = centre - rot @ centre + (view.georef_dx, view.georef_dy)
        self.A = scale @ rot
        self.b = scale @ shift + np.array([-georef.x_left / rs - 0.5, georef.y_top / rs - 0.5])

    def pts(self, xy: np.ndarray) -> np.ndarray:
        """Fixed-point canvas coordinates (col, row) x 2**SHIFT of world points (..., 2)."""
        return np.round((np.asarray(xy) @ self.A.T + self.b) * ONE).astype(np.int32)

    def px(self, metres: float) -> int:
        return max(1, int(round(metres * self.px_per_m)))

    def fill(self, poly: np.ndarray, colour, tex: float | None = None, convex: bool = False) -> None:
        q = self.pts(poly)
        if convex:
            cv2.fillConvexPoly(self.rgb, q, _u8(colour), cv2.LINE_AA, SHIFT)
            if tex is not None:
                cv2.fillConvexPoly(self.tex, q, int(tex * 255), cv2.LINE_8, SHIFT)
        else:
            cv2.fillPoly(self.rgb, [q], _u8(colour), cv2.LINE_AA, SHIFT)
            if tex is not None:
                cv2.fillPoly(self.tex, [q], int(tex * 255), cv2.LINE_8, SHIFT)

    def line(self, pts: np.ndarray, colour, width_m: float, tex: float | None = None) -> None:
        q = self.pts(pts)
        t = self.px(width_m)
        cv2.polylines(self.rgb, [q], False, _u8(colour), t, cv2.LINE_AA, SHIFT)
        if tex is not None:
            cv2.polylines(self.tex, [q], False, int(tex * 255), t, cv2.LINE_8, SHIFT)

    def lines(self, segs: list[np.ndarray], colour, width_m: float) -> None:
        if segs:
            cv2.polylines(
                self.rgb,
                [self.pts(s) for s in segs],
                False,
                _u8(colour),
                self.px(width_m),
                cv2.LINE_AA,
                SHIFT,
            )

    def disc(self, xy: np.ndarray, r_m: float, colour, tex: float | None = None) -> None:
        c = self.pts(xy)
        r = max(ONE // 2, int(round(r_m * self.px_per_m * ONE)))
        cv2.circle(self.rgb, (int(c[0]), int(c[1])), r, _u8(colour), -1, cv2.LINE_AA, SHIFT)
        if tex is not None:
            cv2.circle(self.tex, (int(c[0]), int(c[1])), r, int(tex * 255), -1, cv2.LINE_8, SHIFT)

    def shadow_poly(self, poly: np.ndarray, value: int = 255, convex: bool = True) -> None:
        q = self.pts(poly)
        if convex:
            cv2.fillConvexPoly(self.shade, q, value, cv2.LINE_AA, SHIFT)
        else:
            cv2.fillPoly(self.shade, [q], value, cv2.LINE_AA, SHIFT)

    def shadow_line(self, pts: np.ndarray, width_m: float, value: int) -> None:
        cv2.polylines(self.shade, [self.pts(pts)], False, value, self.px(width_m), cv2.LINE_AA, SHIFT)

    def apply_shadows(self, darkness: float) -> None:
        """Darken (and blue-shift) the canvas under the shadow mask, then clear the mask."""
        channels = list(cv2.split(self.rgb))
        for c, tint in enumerate((1.0, 0.96, 0.84)):
            keep = cv2.convertScaleAbs(self.shade, alpha=-darkness * tint, beta=255.0)
            channels[c] = cv2.multiply(channels[c], keep, scale=1.0 / 255.0)
        self.rgb[:] = cv2.merge(channels)
        self.shade[:] = 0


def _hull(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    pts = np.concatenate([a, b]).astype(np.float32)
    return cv2.convexHull(pts)[:, 0, :].astype(np.float64)


def _dashes(p: np.ndarray, dash: float, gap: float, clear: float) -> list[np.ndarray]:
    d = np.linalg.norm(np.diff(p, axis=0), axis=1)
    s = np.concatenate([[0.0], np.cumsum(d)])
    if s[-1] <= 2 * clear + dash:
        return []
    out = []
    for a in np.arange(clear, s[-1] - clear - dash, dash + gap):
        t = np.linspace(a, a + dash, max(2, int(dash / 2) + 2))
        out.append(np.stack([np.interp(t, s, p[:, 0]), np.interp(t, s, p[:, 1])], -1))
    return out


def _offset(p: np.ndarray, d: float) -> np.ndarray:
    t = np.gradient(p, axis=0)
    t /= np.maximum(np.linalg.norm(t, axis=1, keepdims=True), 1e-12)
    return p + d * np.stack([-t[:, 1], t[:, 0]], -1)


def _field_stripes(pt: Painter, poly: np.ndarray, rng: np.random.Generator) -> None:
    """Crop rows and tractor tramlines across a field, parallel to its longest edge."""
    q = poly @ pt.A.T + pt.b
    c0, r0 = np.maximum(np.floor(q.min(0)).astype(int), 0)
    c1 = min(int(np.ceil(q[:, 0].max())) + 1, pt.rgb.shape[1])
    r1 = min(int(np.ceil(q[:, 1].max())) + 1, pt.rgb.shape[0])
    if c1 - c0 < 2 or r1 - r0 < 2:
        return
    e = np.diff(np.concatenate([q, q[:1]]), axis=0)
    k = int(np.argmax(np.linalg.norm(e, axis=1)))
    d = e[k] / max(float(np.linalg.norm(e[k])), 1e-9)
    d = np.array([d[0] - 0.03 * rng.normal() * d[1], d[1] + 0.03 * rng.normal() * d[0]])
    across = np.array([-d[1], d[0]])
    size = float(np.hypot(c1 - c0, r1 - r0))
    mid = np.array([(c1 - c0) / 2, (r1 - r0) / 2])
    stripes = np.zeros((r1 - r0, c1 - c0), np.uint8)
    period = rng.uniform(2.5, 9.0) * pt.px_per_m
    amp = rng.uniform(0.02, 0.08) * 127

    def lines(img: np.ndarray, spacing: float, width: float, value: int) -> None:
        for o in np.arange(-size / 2, size / 2, spacing) + rng.uniform(0, spacing):
            a, b = mid + o * across - size * d, mid + o * across + size * d
            cv2.line(
                img,
                tuple(np.round(a * ONE).astype(int).tolist()),
                tuple(np.round(b * ONE).astype(int).tolist()),
                value,
                max(1, int(round(width))),
                cv2.LINE_AA,
                SHIFT,
            )

    lines(stripes, period, 0.5 * period, 255)
    stripes = cv2.convertScaleAbs(stripes, alpha=2 * amp / 255.0, beta=128 - amp)
    lines(stripes, rng.uniform(20, 26) * pt.px_per_m, 0.7 * pt.px_per_m, int(128 - 2 * amp))
    mask = np.zeros_like(stripes)
    cv2.fillPoly(mask, [np.round((q - (c0, r0)) * ONE).astype(np.int32)], 255, cv2.LINE_8, SHIFT)
    cv2.copyTo(stripes, mask, pt.mod[r0:r1, c0:c1])


def _draw_ground(pt: Painter, world: World, view, rng: np.random.Generator, var: float) -> None:
    base = np.array([0.31, 0.34, 0.23] if world.kind == "urban" else [0.36, 0.42, 0.24])
    pt.rgb[:] = _u8(_seasonal(base * (1 + var * rng.normal(0, 0.03, 3)), view.season))
    pt.tex[:] = int(0.45 * 255)
    tone = {k: np.array(v) * (1 + var * rng.normal(0, 0.04, 3)) for k, v in _AREA_COLOUR.items()}
    by_kind = {k: [] for k in _AREA_ORDER}
    for a in world.areas:
        by_kind.setdefault(a.kind, []).append(a)
    for kind in list(_AREA_ORDER) + [k for k in by_kind if k not in _AREA_ORDER]:
        for a in by_kind.get(kind, []):
            c = np.array(a.colour) if a.colour is not None else tone.get(kind, tone["grass"]) * rng.uniform(0.95, 1.05)
            if kind in _GREEN_KINDS:
                c = _seasonal(c, view.season)
            pt.fill(a.polygon, c, _AREA_TEXTURE.get(kind, 0.3))
            if kind == "field" and rng.random() < 0.7:  # crops show rows; pasture does not
                _field_stripes(pt, a.polygon, rng)


def _draw_roads(pt: Painter, world: World, rng: np.random.Generator, var: float) -> None:
    order = {"carriageway": 0, "slip": 1, "street": 2, "main": 3, "roundabout": 4}
    roads = sorted(world.roads, key=lambda r: order.get(r.kind, 2))
    for r in roads:
        grey = _ASPHALT.get(r.kind, 0.3) * rng.uniform(0.9, 1.1)
        pt.line(
            r.centreline,
            np.array([grey, grey, grey * 1.04]) * (1 + var * rng.normal(0, 0.02, 3)),
            r.width,
            0.12,
        )
    white = np.array([0.82, 0.82, 0.8])
    for r in roads:
        if not r.markings:
            continue
        grey = _ASPHALT.get(r.kind, 0.3)
        paint = 0.45 * np.array([grey] * 3) + 0.55 * white
        c = r.centreline
        if r.kind in ("street", "main") and r.width >= 7.0:
            pt.lines(_dashes(c, 4.0, 5.0, 9.0), paint, 0.15)
            if r.kind == "main" and r.width >= 11.0 and rng.random() < 0.5:  # cycle lanes
                for side in (1, -1):
                    pt.lines(_dashes(_offset(c, side * (r.width / 2 - 1.6)), 40.0, 0.5, 9.0), paint, 0.15)
        elif r.kind in ("carriageway", "slip"):
            edge = r.width / 2 - 0.6
            for side in (1, -1):
                pt.lines(_dashes(_offset(c, side * edge), 500.0, 0.0, 2.0), paint, 0.2)
            lane_w = 2 * edge / max(r.lanes, 1)
            for k in range(1, r.lanes):
                pt.lines(_dashes(_offset(c, -edge + k * lane_w), 3.0, 6.0, 2.0), paint, 0.15)


def _car_parts(cars, k: int, lift: np.ndarray) -> list[tuple[np.ndarray, float]]:
    """(polygon, brightness factor) parts of car k seen from above: body, roof, glass."""
    L, W = cars.length[k], cars.width[k]
    c, s = math.cos(cars.yaw[k]), math.sin(cars.yaw[k])

    def box(x0: float, x1: float, hw: float) -> np.ndarray:
        loc = np.array([[x1, hw], [x0, hw], [x0, -hw], [x1, -hw]])
        return cars.xy[k] + lift + loc @ np.array([[c, s], [-s, c]])

    if L > 9:  # lorry: cab and box body
        return [(box(-L / 2, L / 2, W / 2), 1.0), (box(L / 2 - 2.2, L / 2, W / 2 - 0.05), 0.75)]
    return [
        (box(-L / 2, L / 2, W / 2), 1.0),
        (box(-0.33 * L, 0.12 * L, 0.42 * W), 1.08),
        (box(0.12 * L, 0.3 * L, 0.44 * W), 0.18),
        (box(-0.42 * L, -0.33 * L, 0.42 * W), 0.25),
    ]


def _draw_cars(pt: Painter, cars, view) -> None:
    for k in range(len(cars)):
        lift = 0.9 * cars.height[k] * view.parallax
        for poly, f in _car_parts(cars, k, lift):
            col = cars.colour[k] * f if f >= 0.5 else np.full(3, 0.08) + 0.15 * cars.colour[k]
            pt.fill(poly, col, 0.0, convex=True)


def _draw_lines(pt: Painter, world: World, view, rng: np.random.Generator) -> None:
    for ln in world.lines:
        top = ln.points + ln.height * view.parallax
        if ln.kind == "hedge":
            pt.line(
                ln.points + 0.6 * ln.height * view.parallax,
                _seasonal([0.17, 0.26, 0.11], view.season) * rng.uniform(0.85, 1.15),
                ln.thickness,
                0.6,
            )
        elif ln.kind == "wall":
            pt.line(top, np.array([0.56, 0.5, 0.44]) * rng.uniform(0.9, 1.1), max(ln.thickness, 0.3), 0.1)
        elif ln.kind == "barrier":
            pt.line(top, (0.62, 0.62, 0.6), max(ln.thickness, 0.3), 0.05)


def _cast_shadows(pt: Painter, world: World, view) -> None:
    sv = view.shadow
    for b in world.buildings:
        pt.shadow_poly(_hull(b.footprint, b.footprint + b.height * sv))
    growth = world.tree_growth
    for k in range(len(world.trees)):
        r, h = world.trees.radius[k] / growth, world.trees.height[k]
        base = world.trees.xy[k]
        centre = base + max(h - r, 0.5 * h) * sv
        along = -sv / max(np.linalg.norm(sv), 1e-9)
        stretch = math.sqrt(1.0 + 1.0 / math.tan(view.sun_elevation) ** 2)
        a = np.linspace(0, 2 * np.pi, 18, endpoint=False)[:, None]
        pts = centre + r * (np.cos(a) * stretch * along + np.sin(a) * np.array([-along[1], along[0]]))
        pt.shadow_poly(pts, 235)
        pt.shadow_line(np.stack([base, centre]), max(2 * world.trees.trunk[k], 0.3), 200)
    strength = {"wall": 255, "hedge": 215, "fence": 90, "barrier": 170, "kerb": 0}
    for ln in world.lines:
        v = strength.get(ln.kind, 150)
        if v == 0:
            continue
        off = ln.height * sv
        for a, b in zip(ln.points[:-1], ln.points[1:], strict=True):
            pt.shadow_poly(np.stack([a, b, b + off, a + off]), v)
    cars = world.cars_imagery
    corners = cars.corners() if len(cars) else np.zeros((0, 4, 2))
    for k in range(len(cars)):
        pt.shadow_poly(_hull(corners[k], corners[k] + 0.8 * cars.height[k] * sv), 230)
    for k in range(len(world.poles)):
        base = world.poles.xy[k]
        pt.shadow_line(np.stack([base, base + world.poles.height[k] * sv]), 0.2, 190)


def _roof_facets(b: Building, pitch: float) -> list[tuple[list[tuple[np.ndarray, float]], np.ndarray | None]]:
    """Roof facets as ([(xy, z), ...], downslope unit vector or None for flat)."""
    fp, h = b.footprint, b.height
    if b.roof_style not in ("gable", "hip") or len(fp) != 4:
        return [([(p, h) for p in fp], None)]
    if np.linalg.norm(fp[1] - fp[0]) < np.linalg.norm(fp[2] - fp[1]):
        fp = np.roll(fp, -1, axis=0)
    p0, p1, p2, p3 = fp
    u = (p1 - p0) / max(np.linalg.norm(p1 - p0), 1e-9)
    short = float(np.linalg.norm(p2 - p1))
    he = max(h - math.tan(pitch) * short / 2, 0.6 * h)
    ma, mb = (p3 + p0) / 2, (p1 + p2) / 2
    d1 = (p0 - ma) / max(np.linalg.norm(p0 - ma), 1e-9)
    if b.roof_style == "gable":
        return [([(p0, he), (p1, he), (mb, h), (ma, h)], d1), ([(p2, he), (p3, he), (ma, h), (mb, h)], -d1)]
    inset = min(short / 2, 0.45 * float(np.linalg.norm(p1 - p0)))
    ra, rb = ma + u * inset, mb - u * inset
    return [
        ([(p0, he), (p1, he), (rb, h), (ra, h)], d1),
        ([(p2, he), (p3, he), (ra, h), (rb, h)], -d1),
        ([(p1, he), (p2, he), (rb, h)], u),
        ([(p3, he), (p0, he), (ra, h)], -u),
    ]


def _draw_building(pt: Painter, b: Building, view, rng: np.random.Generator) -> None:
    pv = view.parallax
    pitch = math.radians(rng.uniform(28, 42))
    facets = _roof_facets(b, pitch)
    eave = min(z for f, _ in facets for _, z in f)
    facade = np.array(_FACADE.get(b.material, _FACADE["brick"])) * 0.7
    pt.fill(_hull(b.footprint, b.footprint + eave * pv), facade, 0.05, convex=True)
    ce, se = math.cos(view.sun_elevation), math.sin(view.sun_elevation)
    sun_h = ce * np.array([math.cos(view.sun_azimuth), math.sin(view.sun_azimuth)])
    roof = np.array(b.roof_colour) * rng.uniform(0.95, 1.05)
    flat_light = 0.25 + 0.75 * se
    for facet, down in facets:
        poly = np.array([p + z * pv for p, z in facet])
        if down is None:
            pt.fill(poly, roof, 0.1)
            cv2.polylines(pt.rgb, [pt.pts(poly)], True, _u8(roof * 0.8), 1, cv2.LINE_AA, SHIFT)
            x, y = poly[:, 0], poly[:, 1]
            area = 0.5 * abs(float(np.dot(x, np.roll(y, -1)) - np.dot(y, np.roll(x, -1))))
            if area > 250 and len(poly) == 4:
                _rooftop_units(pt, poly, roof, rng)
        else:
            light = math.sin(pitch) * float(down @ sun_h) + math.cos(pitch) * se
            f = float(np.clip((0.25 + 0.75 * max(light, 0.0)) / flat_light, 0.45, 1.45))
            pt.fill(poly, roof * f, 0.16, convex=True)


def _rooftop_units(pt: Painter, roof: np.ndarray, colour: np.ndarray, rng: np.random.Generator) -> None:
    c = roof.mean(0)
    u = (roof[1] - roof[0]) / max(np.linalg.norm(roof[1] - roof[0]), 1e-9)
    n = np.array([-u[1], u[0]])
    half_u = 0.35 * np.linalg.norm(roof[1] - roof[0])
    half_n = 0.35 * np.linalg.norm(roof[3] - roof[0])
    for _ in range(rng.integers(1, 4)):
        o = c + u * rng.uniform(-half_u, half_u) + n * rng.uniform(-half_n, half_n)
        a, b = rng.uniform(1.0, 2.5), rng.uniform(1.0, 2.0)
        box = np.stack([o - a * u - b * n, o + a * u - b * n, o + a * u + b * n, o - a * u + b * n])
        pt.fill(box, np.clip(colour * 1.3, 0, 1), 0.05, convex=True)


class _TreeSprites:
    """Every canopy's blobs (dark body, sunlit highlights, bright specks), precomputed in
    canvas fixed-point so that drawing one tree is a handful of cv2.circle calls."""

    def __init__(self, pt: Painter, world: World, view, rng: np.random.Generator):
        t = world.trees
        n = len(t)
        r = t.radius / world.tree_growth
        h = t.height
        conifer = t.kind == "conifer"
        centre = t.xy + np.maximum(h - 0.4 * r, 0.5 * h)[:, None] * view.parallax
        base = np.where(conifer[:, None], [0.13, 0.2, 0.11], [0.2, 0.3, 0.13])
        base = base * np.sqrt(rng.uniform(0.8, 1.2, (n, 3))) * rng.uniform(0.85, 1.15, (n, 1))
        base = (1 - 0.22 * view.season) * base + 0.22 * view.season * base.mean(1, keepdims=True) * [
            1.25,
            1.12,
            0.8,
        ]
        sun = np.array([math.cos(view.sun_azimuth), math.sin(view.sun_azimuth)])
        k = 5
        nb = np.where(conifer, 1, rng.integers(3, k + 1, n))
        off = rng.normal(0, 0.22, (n, k, 2)) * r[:, None, None]
        off[conifer] = 0.0
        rad = np.where(conifer[:, None], 0.95, rng.uniform(0.62, 0.82, (n, k))) * r[:, None]
        body = centre[:, None] + off
        light = body + 0.22 * rad[..., None] * sun
        m = 6
        specks = centre[:, None] + rng.normal(0, 0.35, (n, m, 2)) * r[:, None, None] + 0.3 * r[:, None, None] * sun
        self.nb, self.ns = nb, np.minimum(r.astype(int), m)
        self.body, self.light, self.specks = (
            pt.pts(body).tolist(),
            pt.pts(light).tolist(),
            pt.pts(specks).tolist(),
        )
        s = pt.px_per_m * ONE
        self.r_body = np.maximum(np.round(rad * s), ONE // 2).astype(int).tolist()
        self.r_light = np.maximum(np.round(0.62 * rad * s), ONE // 2).astype(int).tolist()
        self.r_speck = np.maximum(np.round(rng.uniform(0.3, 0.6, (n, m)) * s), ONE // 2).astype(int).tolist()
        to8 = lambda c: np.clip(c * 255, 0, 255).astype(int).tolist()  # noqa: E731
        self.c_body, self.c_light, self.c_speck = to8(base * 0.85), to8(base * 1.25), to8(base * 1.5)
        self.tex = int(0.7 * 255)

    def draw(self, pt: Painter, i: int) -> None:
        rgb, tex, aa = pt.rgb, pt.tex, cv2.LINE_AA
        for j in range(int(self.nb[i])):
            c, r = self.body[i][j], self.r_body[i][j]
            cv2.circle(rgb, c, r, self.c_body[i], -1, aa, SHIFT)
            cv2.circle(tex, c, r, self.tex, -1, cv2.LINE_8, SHIFT)
        for j in range(int(self.nb[i])):
            cv2.circle(rgb, self.light[i][j], self.r_light[i][j], self.c_light[i], -1, aa, SHIFT)
        for j in range(int(self.ns[i])):
            cv2.circle(rgb, self.specks[i][j], self.r_speck[i][j], self.c_speck[i], -1, aa, SHIFT)


def _draw_tall(pt: Painter, world: World, view, rng: np.random.Generator) -> None:
    items = [(b.height, 0, i) for i, b in enumerate(world.buildings)]
    items += [(float(h), 1, k) for k, h in enumerate(world.trees.height)]
    sprites = _TreeSprites(pt, world, view, rng)
    for _, what, i in sorted(items):
        if what == 0:
            _draw_building(pt, world.buildings[i], view, rng)
        else:
            sprites.draw(pt, i)


def _draw_poles(pt: Painter, world: World, view) -> None:
    for k in range(len(world.poles)):
        base = world.poles.xy[k]
        top = base + world.poles.height[k] * view.parallax
        pt.line(np.stack([base, top]), (0.38, 0.38, 0.38), 0.15)
        if world.poles.kind[k] == "lamp":
            pt.disc(top, 0.35, (0.6, 0.6, 0.58))


def draw_world(pt: Painter, world: World, view, rng: np.random.Generator, cfg) -> None:
    """Draw everything the imagery shows of ``world`` onto ``pt``'s canvases."""
    var = cfg.colour_variation
    _draw_ground(pt, world, view, rng, var)
    _draw_roads(pt, world, rng, var)
    _draw_cars(pt, world.cars_imagery, view)
    _draw_lines(pt, world, view, rng)
    _cast_shadows(pt, world, view)
    pt.apply_shadows(view.shadow_darkness)
    _draw_tall(pt, world, view, rng)
    _draw_poles(pt, world, view)
