"""What urban plots are built from: roof colours, the ``PlotContext`` that collects what is
built (with the shared random generator and occupancy raster), a street side's ``Frontage``, and
the small steps every plot takes (a free lot, a garden colour, a boundary wall, fence or hedge).
"""

from __future__ import annotations

import math

import numpy as np

from .occupancy import Occupancy
from .polyline import cumulative_length, polyline_normals
from .types import Area, Building, LineFeature, PointSet

__all__ = [
    "FLAT_ROOFS",
    "HOUSE_ROOFS",
    "ROOFS",
    "Frontage",
    "PlotContext",
    "FRONT_BOUNDARY",
    "add_boundary",
    "boundary_spec",
    "garden_colour",
    "take_lot",
]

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
HOUSE_ROOFS = (["slate", "red_tile", "brown_tile", "dark"], [0.45, 0.25, 0.2, 0.1])
FLAT_ROOFS = (["concrete", "bitumen", "gravel", "light_metal"], [0.35, 0.3, 0.25, 0.1])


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
        for part in self.occ.split_free(np.asarray(pts, float), Occupancy.ROAD | Occupancy.BUILDING, 0.5, 1.0):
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
        removed = sorted(int(v) for v in rng.choice(pool, min(n_removed, len(pool)), replace=False)) if pool else []
        new: list[Building] = []
        for i in removed[: (len(removed) + 1) // 2]:  # redevelopment on the same site
            old = self.buildings[i]
            c = old.footprint.mean(0)
            poly = c + (old.footprint - c) * rng.uniform(0.75, 0.95)
            new.append(Building(poly, old.height * rng.uniform(0.8, 1.4), self.roof(FLAT_ROOFS), "flat", "concrete"))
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
                new.append(Building(poly, rng.uniform(3, 9), self.roof(HOUSE_ROOFS), "gable", "brick"))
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


class Frontage:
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
        n = np.array([np.interp(s, self.s, self.normal_out[:, 0]), np.interp(s, self.s, self.normal_out[:, 1])])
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


def take_lot(ctx: PlotContext, f: _Frame, w: float, depths: list[float]) -> float | None:
    """The deepest of ``depths`` whose plot (width ``w``) is free; the plot is then taken."""

    def free(depth: float) -> bool:
        # Checked 0.35 m inset so that neighbouring plots may share a boundary.
        return ctx.occ.polygon_is_free(f.rect(0.35, w - 0.35, 0.35, depth - 0.35), Occupancy.ROAD | Occupancy.LOT)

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


def garden_colour(rng: np.random.Generator) -> tuple[float, float, float]:
    c = np.array([0.33, 0.42, 0.22]) * rng.uniform(0.85, 1.15) + rng.normal(0, 0.02, 3)
    return tuple(float(v) for v in np.clip(c, 0, 1))


#: a house's front boundary along the footway (kind -> weight)
FRONT_BOUNDARY = {"wall": 0.65, "hedge": 0.2, "none": 0.15}


def boundary_spec(rng: np.random.Generator, weights: dict[str, float]) -> tuple[str, float, float] | None:
    """A property boundary drawn from ``weights`` (kind -> weight; "none" for no boundary): its
    (kind, height m, thickness m), or None."""
    kinds, p = list(weights), np.array(list(weights.values()))
    kind = rng.choice(kinds, p=p / p.sum())
    spec = {
        "wall": (rng.uniform(0.8, 2.0), 0.3),
        "fence": (rng.uniform(1.2, 1.9), 0.06),
        "hedge": (rng.uniform(1.0, 2.5), rng.uniform(0.6, 1.2)),
        "none": None,
    }[kind]
    return None if spec is None else (str(kind), *spec)


def add_boundary(ctx: PlotContext, a: np.ndarray, b: np.ndarray, weights: dict[str, float]) -> None:
    spec = boundary_spec(ctx.rng, weights)
    if spec:
        ctx.add_line(np.stack([a, b]), *spec)
