"""Plots along an urban street side: terraces, houses with gardens, quads, shops, open land.

``fill_frontage`` walks one side of a street centreline and lays plots one after another,
each checked against an ``Occupancy`` raster (roads, pavements and earlier plots), so that
nothing built overlaps a road or another plot. A ``PlotContext`` collects what is built.
"""

from __future__ import annotations

import math

import numpy as np

from .types import Area, Building, LineFeature, PointSet
from .world import Occupancy, cumulative_length, polyline_normals

__all__ = ["PlotContext", "fill_frontage"]

ROOFS = {
    "slate": (0.33, 0.35, 0.39),
    "red_tile": (0.54, 0.34, 0.27),
    "brown_tile": (0.42, 0.31, 0.26),
    "dark": (0.24, 0.25, 0.27),
    "lead": (0.56, 0.57, 0.56),
    "stone_slate": (0.47, 0.45, 0.41),
    "concrete": (0.64, 0.63, 0.6),
    "bitumen": (0.23, 0.23, 0.24),
    "gravel": (0.52, 0.5, 0.45),
    "green_metal": (0.36, 0.46, 0.4),
    "light_metal": (0.72, 0.74, 0.74),
}
_HOUSE_ROOFS = (["slate", "red_tile", "brown_tile", "dark"], [0.45, 0.25, 0.2, 0.1])
_FLAT_ROOFS = (["concrete", "bitumen", "gravel", "light_metal"], [0.35, 0.3, 0.25, 0.1])


class PlotContext:
    """What the plots build, and the shared random generator and occupancy raster."""

    def __init__(
        self,
        rng: np.random.Generator,
        occ: Occupancy,
        bounds: tuple[float, float, float, float],
        town_centre: np.ndarray,
        centre_sigma: float,
    ):
        self.rng, self.occ, self.bounds = rng, occ, bounds
        self.centre, self.sigma = np.asarray(town_centre, float), float(centre_sigma)
        self.buildings: list[Building] = []
        self.tags: list[str] = []
        self.lines: list[LineFeature] = []
        self.areas: list[Area] = []
        self._trees: list[tuple[float, float, float, float, float, str]] = []
        self._poles: list[tuple[float, float, float, float, str]] = []
        self._slots: dict[str, tuple[list, list]] = {}

    # ---- primitives
    def roof(self, palette: tuple[list[str], list[float]]) -> tuple[float, float, float]:
        name = self.rng.choice(palette[0], p=palette[1])
        c = np.clip(np.array(ROOFS[name]) * self.rng.uniform(0.9, 1.1) + self.rng.normal(0, 0.015, 3), 0, 1)
        return (float(c[0]), float(c[1]), float(c[2]))

    def add_building(
        self,
        poly: np.ndarray,
        height: float,
        roof: tuple[float, float, float],
        style: str,
        material: str = "brick",
        tag: str = "house",
        check: bool = True,
    ) -> bool:
        if check and not self.occ.polygon_is_free(poly, Occupancy.ROAD | Occupancy.BUILDING):
            return False
        self.occ.stamp_polygon(poly, Occupancy.BUILDING | Occupancy.LOT)
        self.buildings.append(Building(poly, float(height), roof, style, material))
        self.tags.append(tag)
        return True

    def add_area(self, poly: np.ndarray, kind: str, colour: tuple[float, float, float] | None = None) -> None:
        self.areas.append(Area(poly, kind, colour))

    def add_line(self, pts: np.ndarray, kind: str, height: float, thickness: float) -> None:
        for part in self.occ.split_free(
            np.asarray(pts, float), Occupancy.ROAD | Occupancy.BUILDING, 0.5, 1.0
        ):
            self.lines.append(LineFeature(part, kind, float(height), float(thickness)))

    def add_tree(
        self, xy: np.ndarray, radius: float, height: float, check: bool = True, kind: str | None = None
    ) -> None:
        x0, y0, x1, y1 = self.bounds
        if not (x0 < xy[0] < x1 and y0 < xy[1] < y1):
            return
        if check and not self.occ.points_free(np.asarray(xy)[None], Occupancy.ROAD | Occupancy.BUILDING)[0]:
            return
        if kind is None:
            kind = "conifer" if self.rng.random() < 0.15 else "broad"
        elif kind == "street":
            kind = "broad"
        trunk = max(0.1, 0.06 * radius * self.rng.uniform(0.8, 1.2))
        if kind == "conifer":
            radius *= 0.7
        self._trees.append((float(xy[0]), float(xy[1]), float(radius), float(height), trunk, kind))

    def add_pole(self, xy: np.ndarray, kind: str, height: float) -> None:
        x0, y0, x1, y1 = self.bounds
        if x0 < xy[0] < x1 and y0 < xy[1] < y1:
            radius = {"lamp": 0.1, "sign": 0.05, "bollard": 0.1}.get(kind, 0.06)
            self._poles.append((float(xy[0]), float(xy[1]), radius, float(height), kind))

    def add_slot(self, kind: str, xy: np.ndarray, yaw: float) -> None:
        lists = self._slots.setdefault(kind, ([], []))
        lists[0].append(np.asarray(xy, float))
        lists[1].append(float(yaw))

    def slots(self, kind: str) -> tuple[np.ndarray, np.ndarray]:
        xy, yaw = self._slots.get(kind, ([], []))
        return np.array(xy).reshape(-1, 2), np.array(yaw)

    def trees(self) -> PointSet:
        return _points(self._trees, trees=True)

    def poles(self) -> PointSet:
        return _points(self._poles, trees=False)

    def urbanity(self, xy: np.ndarray) -> float:
        return float(np.exp(-np.sum((xy - self.centre) ** 2) / (2 * self.sigma**2)))

    # ---- after the plots
    def add_backland_trees(self, n: float) -> None:
        """Trees in gardens and leftover ground, clear of roads and buildings."""
        x0, y0, x1, y1 = self.bounds
        k = self.rng.poisson(n)
        xy = np.stack([self.rng.uniform(x0, x1, k), self.rng.uniform(y0, y1, k)], -1)
        ok = self.occ.points_free(xy, Occupancy.ROAD | Occupancy.BUILDING)
        for dx, dy in ((1.5, 0), (-1.5, 0), (0, 1.5), (0, -1.5)):
            ok &= self.occ.points_free(xy + (dx, dy), Occupancy.ROAD | Occupancy.BUILDING)
        in_lot = ~self.occ.points_free(xy, Occupancy.LOT)
        ok &= self.rng.random(k) < np.where(in_lot, 0.5, 0.85)
        for p in xy[ok]:
            self.add_tree(p, self.rng.uniform(2.0, 6.0), self.rng.uniform(5, 16), check=False)

    def changes(self, n_removed: int, n_new: int) -> tuple[list[int], list[Building]]:
        """Buildings gone by the drive's day (indices) and buildings new since the imagery."""
        rng = self.rng
        pool = [i for i, t in enumerate(self.tags) if t in ("house", "shop", "flats")]
        removed = (
            sorted(int(v) for v in rng.choice(pool, min(n_removed, len(pool)), replace=False)) if pool else []
        )
        new: list[Building] = []
        for i in removed[: (len(removed) + 1) // 2]:  # redevelopment on the same site
            old = self.buildings[i]
            c = old.footprint.mean(0)
            poly = c + (old.footprint - c) * rng.uniform(0.75, 0.95)
            new.append(
                Building(poly, old.height * rng.uniform(0.8, 1.4), self.roof(_FLAT_ROOFS), "flat", "concrete")
            )
        x0, y0, x1, y1 = self.bounds
        for _ in range(400):
            if len(new) >= n_new + (len(removed) + 1) // 2:
                break
            c = np.array([rng.uniform(x0, x1), rng.uniform(y0, y1)])
            yaw = rng.uniform(0, np.pi)
            u = np.array([math.cos(yaw), math.sin(yaw)])
            ln, wd = rng.uniform(6, 14), rng.uniform(5, 9)
            poly = _rect(c - u * ln / 2 - np.array([-u[1], u[0]]) * wd / 2, u, ln, wd)
            big = _rect(c - u * (ln / 2 + 2) - np.array([-u[1], u[0]]) * (wd / 2 + 2), u, ln + 4, wd + 4)
            if self.occ.polygon_is_free(big, Occupancy.ROAD | Occupancy.BUILDING):
                self.occ.stamp_polygon(poly, Occupancy.BUILDING)
                new.append(Building(poly, rng.uniform(3, 9), self.roof(_HOUSE_ROOFS), "gable", "brick"))
        return removed, new


def _points(rows: list[tuple], trees: bool) -> PointSet:
    if not rows:
        return PointSet.empty()
    if trees:
        x, y, r, h, trunk, kind = zip(*rows, strict=True)
    else:
        x, y, r, h, kind = zip(*rows, strict=True)
        trunk = [0.0] * len(x)
    return PointSet(np.stack([x, y], -1), np.array(r), np.array(h), np.array(trunk), np.array(kind))


def _rect(o: np.ndarray, u: np.ndarray, length: float, depth: float) -> np.ndarray:
    n = np.array([-u[1], u[0]])
    return np.stack([o, o + length * u, o + length * u + depth * n, o + depth * n])


class _Frame:
    """Local plot coordinates: u along the street from ``o``, v away from it."""

    def __init__(self, o: np.ndarray, u: np.ndarray):
        self.o, self.u, self.n = o, u, np.array([-u[1], u[0]])

    def pt(self, a: float, b: float) -> np.ndarray:
        return self.o + a * self.u + b * self.n

    def rect(self, u0: float, u1: float, v0: float, v1: float) -> np.ndarray:
        return np.stack([self.pt(u0, v0), self.pt(u1, v0), self.pt(u1, v1), self.pt(u0, v1)])


class _Frontage:
    """The back of the pavement along one side of a centreline (resampled at 1 m)."""

    def __init__(self, q: np.ndarray, offset: float, side: int):
        self.s = cumulative_length(q)
        # 0.6 m clear of the pavement: the occupancy raster pads roads by 0.3 m.
        self.normal_out = side * polyline_normals(q)
        self.front = q + (offset + 0.6) * self.normal_out
        self.side, self.length = side, float(self.s[-1])

    def at(self, s: float) -> np.ndarray:
        return np.array([np.interp(s, self.s, self.front[:, 0]), np.interp(s, self.s, self.front[:, 1])])

    def probe(self, s: float, depth: float = 1.5) -> np.ndarray:
        """A point ``depth`` m behind the front line at ``s``."""
        n = np.array(
            [np.interp(s, self.s, self.normal_out[:, 0]), np.interp(s, self.s, self.normal_out[:, 1])]
        )
        return self.at(s) + depth * n

    def frame(self, s: float, w: float) -> _Frame | None:
        a, b = self.at(s), self.at(s + w)
        d = b - a
        if np.linalg.norm(d) < 0.5 * w:
            return None
        t = d / np.linalg.norm(d)
        f = _Frame(a, t) if self.side > 0 else _Frame(b, -t)
        mid = self.front[np.searchsorted(self.s, s, "right") : np.searchsorted(self.s, s + w, "left")]
        if len(mid):  # on a convex bend the chord cuts into the pavement: step back
            f.o = f.o + f.n * max(0.0, float(np.max((mid - f.o) @ f.n))) + f.n * 0.3
        return f


def _lot(ctx: PlotContext, f: _Frame, w: float, depths: list[float]) -> float | None:
    """The deepest of ``depths`` whose plot (width ``w``) is free; the plot is then taken."""

    def free(depth: float) -> bool:
        # Checked 0.35 m inset so that neighbouring plots may share a boundary.
        return ctx.occ.polygon_is_free(
            f.rect(0.35, w - 0.35, 0.35, depth - 0.35), Occupancy.ROAD | Occupancy.LOT
        )

    ordered = sorted(d for d in depths if d > 1)
    if not ordered or not free(ordered[0]):
        return None
    chosen = ordered[0]
    for depth in ordered[:0:-1]:
        if free(depth):
            chosen = depth
            break
    ctx.occ.stamp_polygon(f.rect(0, w, 0, chosen), Occupancy.LOT)
    return chosen


def _garden_colour(rng: np.random.Generator) -> tuple[float, float, float]:
    c = np.array([0.33, 0.42, 0.22]) * rng.uniform(0.85, 1.15) + rng.normal(0, 0.02, 3)
    return tuple(float(v) for v in np.clip(c, 0, 1))


def _boundary(ctx: PlotContext, a: np.ndarray, b: np.ndarray, weights: dict[str, float]) -> None:
    kinds, p = list(weights), np.array(list(weights.values()))
    kind = ctx.rng.choice(kinds, p=p / p.sum())
    spec = {
        "wall": (ctx.rng.uniform(0.8, 2.0), 0.3),
        "fence": (ctx.rng.uniform(1.2, 1.9), 0.06),
        "hedge": (ctx.rng.uniform(1.0, 2.5), ctx.rng.uniform(0.6, 1.2)),
        "none": None,
    }[kind]
    if spec:
        ctx.add_line(np.stack([a, b]), kind, *spec)


def _terrace(ctx: PlotContext, fr: _Frontage, s: float, s1: float) -> float | None:
    rng = ctx.rng
    wh = rng.uniform(4.6, 6.2)
    n = min(int(rng.integers(3, 11)), int((s1 - s) // wh))
    if n < 2:
        return s1
    w, setback, d, g = n * wh, rng.uniform(0.8, 3.5), rng.uniform(8.0, 10.5), rng.uniform(14, 40)
    f = fr.frame(s, w)
    depth = (
        _lot(ctx, f, w, [setback + d + g * k for k in (1.0, 0.75, 0.5, 0.3)] + [setback + d + 4])
        if f
        else None
    )
    if depth is None:
        return None
    roof = ctx.roof(_HOUSE_ROOFS)
    ctx.add_building(f.rect(0, w, setback, setback + d), rng.uniform(7.5, 10.5), roof, "gable", check=False)
    back = depth - setback - d
    if back > 8 and rng.random() < 0.6:  # rear outriggers
        od, ow, h = rng.uniform(3, min(5.5, back - 3)), rng.uniform(2.4, 3.2), rng.uniform(4.5, 6.0)
        for k in range(n):
            u0 = k * wh + (0.3 if k % 2 == 0 else wh - ow - 0.3)
            ctx.add_building(
                f.rect(u0, u0 + ow, setback + d, setback + d + od),
                h,
                roof,
                "gable",
                check=False,
                tag="outrigger",
            )
    if setback > 1.2:
        ctx.add_area(f.rect(0, w, 0, setback), "garden", _garden_colour(rng))
    ctx.add_area(f.rect(0, w, setback + d, depth), "garden", _garden_colour(rng))
    _boundary(ctx, f.pt(0, 0.3), f.pt(w, 0.3), {"wall": 0.65, "hedge": 0.2, "none": 0.15})
    for k in range(n + 1):
        ctx.add_line(
            np.stack([f.pt(k * wh, setback + d + 0.2), f.pt(k * wh, depth - 0.2)]), "fence", 1.8, 0.06
        )
    _boundary(ctx, f.pt(0, depth - 0.2), f.pt(w, depth - 0.2), {"wall": 0.4, "fence": 0.35, "hedge": 0.25})
    if back > 6:
        for k in range(n):
            if rng.random() < 0.45:
                ctx.add_tree(
                    f.pt(rng.uniform(k * wh + 1, (k + 1) * wh - 1), rng.uniform(setback + d + 4, depth - 1)),
                    rng.uniform(1.5, 4.0),
                    rng.uniform(4, 12),
                )
    return s + w + (rng.uniform(1.5, 4.0) if rng.random() < 0.5 else 0.0)


def _detached(ctx: PlotContext, fr: _Frontage, s: float, s1: float) -> float | None:
    rng = ctx.rng
    semi = rng.random() < 0.35
    wh = rng.uniform(11, 15) if semi else rng.uniform(8, 15)
    gl, gr = rng.uniform(1.5, 5.0), rng.uniform(1.5, 5.0)
    w = gl + wh + gr
    if s + w > s1:
        return s1
    setback, d, g = rng.uniform(4, 10), rng.uniform(8, 13), rng.uniform(18, 45)
    f = fr.frame(s, w)
    depth = (
        _lot(ctx, f, w, [setback + d + g * k for k in (1.0, 0.75, 0.5, 0.3)] + [setback + d + 6])
        if f
        else None
    )
    if depth is None:
        return None
    style = "hip" if rng.random() < 0.45 else "gable"
    ctx.add_building(
        f.rect(gl, gl + wh, setback, setback + d),
        rng.uniform(7, 10.5),
        ctx.roof(_HOUSE_ROOFS),
        style,
        check=False,
    )
    ctx.add_area(f.rect(0, w, 0, setback), "garden", _garden_colour(rng))
    ctx.add_area(f.rect(0, w, setback + d, depth), "garden", _garden_colour(rng))
    drive_u = (0.2, gl - 0.2) if gl >= gr else (gl + wh + 0.2, w - 0.2)
    if drive_u[1] - drive_u[0] >= 2.6:
        drive = f.rect(drive_u[0], drive_u[1], 0, setback + d * 0.7)
        ctx.add_area(
            drive, "pavement", tuple(float(v) for v in rng.uniform(0.5, 0.68) * np.array([1, 0.97, 0.92]))
        )
        ctx.occ.stamp_polygon(drive, Occupancy.BUILDING)  # keeps later buildings off the drive
        if rng.random() < 0.7:
            c = f.pt(0.5 * (drive_u[0] + drive_u[1]), max(2.6, setback * 0.55))
            ctx.add_slot("driveway", c, math.atan2(f.n[1], f.n[0]))
    if rng.random() < 0.7:
        _boundary(
            ctx,
            f.pt(0, 0.3),
            f.pt(drive_u[0], 0.3) if drive_u[0] > 1 else f.pt(drive_u[1], 0.3),
            {"hedge": 0.5, "wall": 0.35, "fence": 0.15},
        )
    for u in (0.1, w - 0.1):
        _boundary(
            ctx, f.pt(u, setback + d * 0.5), f.pt(u, depth - 0.2), {"fence": 0.6, "hedge": 0.3, "wall": 0.1}
        )
    _boundary(ctx, f.pt(0, depth - 0.2), f.pt(w, depth - 0.2), {"hedge": 0.45, "fence": 0.4, "wall": 0.15})
    back = depth - setback - d
    if back > 9 and rng.random() < 0.3:
        u0, v0 = rng.uniform(0.5, max(0.6, w - 4)), depth - rng.uniform(4.5, 6)
        ctx.add_building(
            f.rect(u0, u0 + rng.uniform(2.2, 3.5), v0, v0 + rng.uniform(2.5, 3.5)),
            rng.uniform(2.2, 2.8),
            ctx.roof((["green_metal", "dark", "light_metal"], [0.4, 0.4, 0.2])),
            "flat",
            "metal",
            tag="shed",
        )
    for _ in range(rng.poisson(2.2) if back > 6 else 0):
        ctx.add_tree(
            f.pt(rng.uniform(1, w - 1), rng.uniform(setback + d + 3, depth - 1)),
            rng.uniform(2.0, 6.0),
            rng.uniform(5, 16),
        )
    if setback > 5 and rng.random() < 0.35:
        ctx.add_tree(
            f.pt(rng.uniform(1, w - 1), rng.uniform(1.5, setback - 1.5)),
            rng.uniform(1.5, 3.5),
            rng.uniform(3, 9),
        )
    return s + w


def _college(ctx: PlotContext, fr: _Frontage, s: float, s1: float) -> float | None:
    rng = ctx.rng
    fw = min(rng.uniform(40, 95), s1 - s)
    if fw < 35:
        return None
    t, h, sb = rng.uniform(8, 12), rng.uniform(11, 18), rng.uniform(0, 4)
    f = fr.frame(s, fw)
    depth = _lot(ctx, f, fw, [sb + rng.uniform(45, 75), sb + 38, sb + 30]) if f else None
    if depth is None:
        return None
    dq = depth - sb
    roof = ctx.roof((["lead", "stone_slate", "slate"], [0.35, 0.4, 0.25]))
    for u0, u1, v0, v1 in ((0, fw, 0, t), (0, fw, dq - t, dq), (0, t, t, dq - t), (fw - t, fw, t, dq - t)):
        ctx.add_building(
            f.rect(u0, u1, sb + v0, sb + v1),
            h * rng.uniform(0.9, 1.1),
            roof,
            "gable",
            check=False,
            tag="college",
        )
    lawn = np.array([0.3, 0.5, 0.22]) * rng.uniform(0.9, 1.1)
    ctx.add_area(f.rect(t, fw - t, sb + t, sb + dq - t), "courtyard", tuple(float(v) for v in lawn))
    if rng.random() < 0.5:
        ctx.add_tree(
            f.pt(fw / 2 + rng.normal(0, 3), sb + dq / 2 + rng.normal(0, 3)),
            rng.uniform(3, 6),
            rng.uniform(8, 16),
            check=False,
        )
    return s + fw + rng.uniform(3, 10)


def _shops(ctx: PlotContext, fr: _Frontage, s: float, s1: float) -> float | None:
    rng = ctx.rng
    total = min(rng.uniform(20, 70), s1 - s)
    if total < 8:
        return None
    yard = rng.uniform(5, 22)
    units, u = [], 0.0
    while u < total - 4:
        wu = min(rng.uniform(5, 12), total - u)
        units.append((u, u + wu, rng.uniform(12, 22)))
        u += wu
    f = fr.frame(s, total)
    dmax = max(d for _, _, d in units)
    depth = _lot(ctx, f, total, [dmax + yard, dmax + 3]) if f else None
    if depth is None:
        return None
    for u0, u1, d in units:
        style = "flat" if rng.random() < 0.6 else "gable"
        roof = ctx.roof(_FLAT_ROOFS if style == "flat" else _HOUSE_ROOFS)
        ctx.add_building(
            f.rect(u0, u1, 0, d),
            rng.uniform(7, 13),
            roof,
            style,
            str(rng.choice(["brick", "concrete", "glass"], p=[0.6, 0.3, 0.1])),
            tag="shop",
            check=False,
        )
    if depth - dmax > 8:
        ctx.add_area(f.rect(0, total, dmax, depth), "car_park")
        for uu in np.arange(2.0, total - 2.0, 2.6):
            if rng.random() < 0.7:
                ctx.add_slot("car_park", f.pt(uu, depth - 3.0), math.atan2(f.n[1], f.n[0]))
    _boundary(ctx, f.pt(0, depth - 0.2), f.pt(total, depth - 0.2), {"wall": 0.6, "fence": 0.4})
    return s + total + rng.uniform(0, 4)


def _flats(ctx: PlotContext, fr: _Frontage, s: float, s1: float) -> float | None:
    rng = ctx.rng
    fw = min(rng.uniform(22, 48), s1 - s)
    if fw < 15:
        return None
    d, sb, back = rng.uniform(12, 20), rng.uniform(5, 12), rng.uniform(10, 28)
    f = fr.frame(s, fw)
    depth = _lot(ctx, f, fw, [sb + d + back, sb + d + 4]) if f else None
    if depth is None:
        return None
    ctx.add_building(
        f.rect(2, fw - 2, sb, sb + d),
        rng.uniform(11, 24),
        ctx.roof(_FLAT_ROOFS),
        "flat",
        str(rng.choice(["concrete", "glass", "brick"], p=[0.5, 0.2, 0.3])),
        tag="flats",
        check=False,
    )
    ctx.add_area(f.rect(0, fw, 0, sb), "grass")
    if depth - sb - d > 9:
        ctx.add_area(f.rect(0, fw, sb + d, depth), "car_park")
        for uu in np.arange(2.0, fw - 2.0, 2.6):
            ctx.add_slot("car_park", f.pt(uu, depth - 3.0), math.atan2(f.n[1], f.n[0]))
        ctx.add_pole(f.pt(fw / 2, sb + d + 5), "lamp", 6.0)
    for _ in range(rng.poisson(2)):
        ctx.add_tree(
            f.pt(rng.uniform(1, fw - 1), rng.uniform(1.5, max(1.6, sb - 1.5))),
            rng.uniform(2, 4),
            rng.uniform(5, 12),
        )
    _boundary(ctx, f.pt(0, 0.3), f.pt(fw, 0.3), {"fence": 0.4, "hedge": 0.3, "none": 0.3})
    return s + fw + rng.uniform(4, 12)


def _open(ctx: PlotContext, fr: _Frontage, s: float, s1: float) -> float | None:
    rng = ctx.rng
    fw = min(rng.uniform(30, 90), s1 - s)
    if fw < 20:
        return None
    f = fr.frame(s, fw)
    depth = _lot(ctx, f, fw, [rng.uniform(40, 100), 30, 20]) if f else None
    if depth is None:
        return None
    what = rng.choice(["park", "car_park", "church"], p=[0.5, 0.3, 0.2])
    if what == "car_park":
        ctx.add_area(f.rect(0, fw, 0, depth), "car_park")
        for v in np.arange(3.5, depth - 3, 16.0):
            for uu in np.arange(2.0, fw - 2.0, 2.5):
                for vv in (v, v + 5.2):
                    if vv < depth - 3:
                        ctx.add_slot("car_park", f.pt(uu, vv), math.atan2(f.n[1], f.n[0]))
        for uu in np.arange(8, fw - 4, 25):
            ctx.add_pole(f.pt(uu, depth / 2), "lamp", 8.0)
        _boundary(ctx, f.pt(0, 0.3), f.pt(fw, 0.3), {"fence": 0.4, "wall": 0.3, "none": 0.3})
        return s + fw
    ctx.add_area(f.rect(0, fw, 0, depth), "grass", _garden_colour(rng))
    if what == "church":
        ln, wd = min(fw - 6, rng.uniform(25, 40)), rng.uniform(10, 14)
        u0, v0 = (fw - ln) / 2, rng.uniform(5, max(5.5, depth - wd - 5))
        ctx.add_building(
            f.rect(u0, u0 + ln, v0, v0 + wd),
            rng.uniform(12, 16),
            ctx.roof((["slate", "lead"], [0.6, 0.4])),
            "gable",
            "brick",
            tag="church",
            check=False,
        )
        ctx.add_line(np.stack([f.pt(0, 0.3), f.pt(fw, 0.3)]), "wall", 1.5, 0.4)
    else:
        ctx.add_line(np.stack([f.pt(0, 0.3), f.pt(fw, 0.3)]), "fence", 1.2, 0.05)
    for _ in range(rng.poisson(fw * depth / 220)):
        ctx.add_tree(
            f.pt(rng.uniform(1, fw - 1), rng.uniform(2, depth - 1)), rng.uniform(2.5, 7), rng.uniform(6, 20)
        )
    return s + fw


_PLACERS = {
    "terrace": _terrace,
    "detached": _detached,
    "college": _college,
    "shops": _shops,
    "flats": _flats,
    "open": _open,
}


def _style(ctx: PlotContext, xy: np.ndarray, road_kind: str) -> str:
    u = ctx.urbanity(xy)
    if road_kind in ("main", "ring"):
        w = {
            "shops": 0.15 + 0.5 * u,
            "terrace": 0.3,
            "detached": 0.25 * (1 - u),
            "flats": 0.1,
            "college": 0.1 * u,
            "open": 0.05,
        }
    else:
        w = {
            "college": 0.22 * u,
            "terrace": 0.15 + 0.4 * u,
            "detached": 0.05 + 0.55 * (1 - u),
            "open": 0.08,
            "shops": 0.06 * u,
            "flats": 0.06,
        }
    p = np.array(list(w.values()))
    return str(ctx.rng.choice(list(w), p=p / p.sum()))


def fill_frontage(ctx: PlotContext, q: np.ndarray, offset: float, side: int, road_kind: str) -> None:
    """Lay plots along one side (+1 left, -1 right) of centreline ``q`` (resampled at 1 m),
    starting ``offset`` metres from it (half the carriageway plus the pavement)."""
    fr = _Frontage(q, offset, side)
    # Plots cannot start within a crossing road's half-width and pavement of a junction.
    cuts = [8.0, fr.length - 8.0]
    if fr.length > 110 and ctx.rng.random() < 0.5:
        cuts.insert(1, fr.length * ctx.rng.uniform(0.35, 0.65))
    for s0, s1 in zip(cuts[:-1], cuts[1:], strict=True):
        style = _style(ctx, fr.at(0.5 * (s0 + s1)), road_kind)
        fallback = _PLACERS["terrace" if ctx.urbanity(fr.at(0.5 * (s0 + s1))) > 0.5 else "detached"]
        s = s0 + ctx.rng.uniform(0, 3)
        while s < s1 - 4:
            probes = np.stack([fr.probe(s + 1.0), fr.probe(s + 6.0), fr.probe(s + 1.0, 7.0)])
            if not ctx.occ.points_free(probes, Occupancy.ROAD | Occupancy.LOT).all():
                s += 1.5  # cheap skip along frontage already taken
                continue
            placed = _PLACERS[style](ctx, fr, s, s1)
            if placed is None:
                placed = fallback(ctx, fr, s, s1)
            s = max(placed if placed is not None else s + 2.0, s + 1.0)
