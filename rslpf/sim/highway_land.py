"""The land along the highway: lay-bys with parked lorries, farms with barns and yards, and
fields in bands either side with hedgerows, hedgerow trees, tree belts and small woods.
"""

from __future__ import annotations

import math

import numpy as np

from .highway_road import HighwaySite, MainLine, line_feature
from .occupancy import Occupancy
from .plot_context import ROOFS, PlotContext
from .polyline import points_in_polygon, polyline_length
from .types import Area

__all__ = ["add_farms", "add_fields", "add_laybys"]


def add_laybys(site: HighwaySite, centres: np.ndarray) -> tuple[list[np.ndarray], list[float]]:
    """Lay-bys clear of the junctions at ``centres`` (s, m); returns the lorry slots (xy, yaw)."""
    rng, ml, areas, length, hw = site.rng, site.ml, site.areas, site.length, site.params.half_width
    lay_xy, lay_yaw = [], []
    for side in (1, -1):
        for _ in range(int(rng.integers(0, 3))):
            s_l = rng.uniform(500, length - 600)
            if len(centres) and np.min(np.abs(centres - s_l)) < 600:
                continue
            areas.append(Area(ml.strip(s_l, s_l + 90, side * hw, side * (hw + 4.0), 5.0), "car_park"))
            for sv in np.arange(s_l + 10, s_l + 85, 16.0):
                tan, _ = ml.frame(sv)
                lay_xy.append(ml.at(sv, side * (hw + 2.0)))
                lay_yaw.append(math.atan2(tan[1], tan[0]) + (0 if side > 0 else math.pi))

    return lay_xy, lay_yaw


def add_farms(site: HighwaySite) -> list[np.ndarray]:
    """Farms (one per 1.5 km) where the land is free; returns the parked-vehicle slots in their yards."""
    rng, ml, ctx, areas, length, lateral = site.rng, site.ml, site.ctx, site.areas, site.length, site.lateral
    occ = ctx.occ
    farm_slots = []
    for _ in range(max(1, int(length // 1500))):
        for _attempt in range(30):
            side = 1 if rng.random() < 0.5 else -1
            s_f, n_f = rng.uniform(200, length - 200), side * rng.uniform(90, max(100, lateral - 70))
            yard_c = ml.at(s_f, n_f)
            tan, _ = ml.frame(s_f)
            yaw = math.atan2(tan[1], tan[0]) + rng.uniform(-0.3, 0.3)
            ux = np.array([math.cos(yaw), math.sin(yaw)])
            uy = np.array([-ux[1], ux[0]])
            a, b = rng.uniform(40, 70), rng.uniform(30, 50)
            yard = _box(yard_c, ux, uy, a / 2, b / 2)
            if not occ.polygon_is_free(_box(yard_c, ux, uy, a / 2 + 35, b / 2 + 35), Occupancy.ROAD | Occupancy.LOT):
                continue
            occ.stamp_polygon(_box(yard_c, ux, uy, a / 2 + 8, b / 2 + 8), Occupancy.LOT)
            areas.append(
                Area(
                    yard,
                    "car_park",
                    tuple(float(v) for v in rng.uniform(0.5, 0.6) * np.array([1, 0.98, 0.94])),
                )
            )
            along = -a / 2
            for _ in range(int(rng.integers(2, 5))):
                ln, wd = rng.uniform(12, 32), rng.uniform(8, 16)
                if along + ln > a / 2:
                    break
                c_b = yard_c + ux * (along + ln / 2) + uy * (b / 2 - wd / 2)
                roof = ROOFS[str(rng.choice(["light_metal", "green_metal", "dark", "concrete"]))]
                ctx.add_building(
                    _box(c_b, ux, uy, ln / 2, wd / 2), rng.uniform(5, 9), roof, "gable", "metal", tag="barn"
                )
                along += ln + rng.uniform(3, 8)
            house_c = yard_c - uy * (b / 2 + 9) + ux * rng.uniform(-a / 3, a / 3)
            ctx.add_building(
                _box(house_c, ux, uy, rng.uniform(5, 7), rng.uniform(4, 5)),
                rng.uniform(7, 9),
                ctx.roof((["slate", "red_tile"], [0.6, 0.4])),
                "gable",
                "brick",
                tag="house",
            )
            for _ in range(int(rng.integers(3, 9))):
                ctx.add_tree(house_c + rng.normal(0, 12, 2), rng.uniform(3, 6), rng.uniform(8, 16))
            for _ in range(int(rng.integers(2, 6))):
                farm_slots.append(yard_c + ux * rng.uniform(-a / 3, a / 3) - uy * (b / 2 - 4))
            break

    return farm_slots


def add_fields(site: HighwaySite, verge: dict[int, float]) -> None:
    """Fields in bands either side beyond the verges (``verge``: width per side, m)."""
    rng, ml, ctx, areas, length, lateral = site.rng, site.ml, site.ctx, site.areas, site.length, site.lateral
    hw = site.params.half_width
    field_colours = np.array(
        [
            [0.33, 0.43, 0.22],
            [0.4, 0.5, 0.24],
            [0.7, 0.64, 0.4],
            [0.46, 0.39, 0.3],
            [0.62, 0.56, 0.4],
            [0.36, 0.46, 0.27],
        ]
    )
    n_max = lateral + float(np.ptp(ml.xy[:, 1])) + 80.0
    for side in (1, -1):
        n_verge = hw + verge[side]
        ctx.add_line(
            ml.at(ml.s, side * (n_verge + 0.4)),
            "hedge" if rng.random() < 0.6 else "fence",
            rng.uniform(1.5, 3.0),
            rng.uniform(1.0, 2.0),
        )
        s_belt = rng.uniform(0, 300)
        while s_belt < length:  # belts of trees planted along the road
            run = rng.uniform(80, 400)
            if rng.random() < 0.35:
                for sv in np.arange(s_belt, min(s_belt + run, length), rng.uniform(5, 8)):
                    for _ in range(int(rng.integers(1, 3))):
                        q = ml.at(sv + rng.normal(0, 1.5), side * (n_verge + rng.uniform(1.5, 9)))
                        ctx.add_tree(q, rng.uniform(2.5, 5), rng.uniform(7, 16), kind="broad")
            s_belt += run
        lo = n_verge
        lo_wobble = (0.0, 1.0, 0.0)
        while lo < n_max:
            hi = lo + rng.uniform(90, 230)
            hi_wobble = (rng.uniform(0, 12), rng.uniform(300, 900), rng.uniform(0, 2 * np.pi))
            breaks = np.cumsum(np.concatenate([[-60.0], rng.uniform(110, 330, int(length / 100) + 4)]))
            breaks = breaks[breaks < length + 400]
            slant = rng.uniform(-0.3, 0.3, len(breaks))
            for k in range(len(breaks) - 1):
                poly, top, right = _field(
                    ml, breaks[k], breaks[k + 1], slant[k], slant[k + 1], lo, hi, lo_wobble, hi_wobble, side
                )
                wood = rng.random() < 0.07
                colour = field_colours[rng.integers(len(field_colours))] * rng.uniform(0.9, 1.1, 3) ** 0.5
                areas.append(
                    Area(
                        poly,
                        "grass" if wood else "field",
                        (0.2, 0.27, 0.14) if wood else tuple(float(v) for v in colour),
                    )
                )
                if wood:
                    _wood(ctx, poly, rng)
                for edge in (top, right):
                    _hedgerow(ctx, edge, rng)
            lo, lo_wobble = hi, hi_wobble


def _box(c: np.ndarray, ux: np.ndarray, uy: np.ndarray, hx: float, hy: float) -> np.ndarray:
    return np.stack([c - hx * ux - hy * uy, c + hx * ux - hy * uy, c + hx * ux + hy * uy, c - hx * ux + hy * uy])


def _field(
    ml: MainLine,
    s_a: float,
    s_b: float,
    slant_a: float,
    slant_b: float,
    lo: float,
    hi: float,
    lo_w: tuple[float, float, float],
    hi_w: tuple[float, float, float],
    side: int,
):
    """A field between two band boundaries (wobbly lines n(s)) and two slanted break lines."""

    def n_of(s: np.ndarray, base: float, w: tuple[float, float, float]) -> np.ndarray:
        return base + w[0] * np.sin(2 * np.pi * s / w[1] + w[2])

    depth = hi - lo
    sa_lo, sb_lo = s_a, s_b
    sa_hi, sb_hi = s_a + slant_a * depth, s_b + slant_b * depth
    s_bottom = np.linspace(sa_lo, sb_lo, max(2, int((sb_lo - sa_lo) / 15) + 1))
    s_top = np.linspace(sb_hi, sa_hi, max(2, int(abs(sb_hi - sa_hi) / 15) + 1))
    bottom = ml.at(s_bottom, side * n_of(s_bottom, lo, lo_w))
    top = ml.at(s_top, side * n_of(s_top, hi, hi_w))
    poly = np.concatenate([bottom, top])
    right = np.stack([bottom[-1], top[0]])
    return poly, top, right


def _hedgerow(ctx: PlotContext, edge: np.ndarray, rng: np.random.Generator) -> None:
    kind = rng.choice(["hedge", "fence", "none"], p=[0.78, 0.1, 0.12])
    if kind == "none":
        return
    length = polyline_length(edge)
    parts = [edge]
    if length > 40 and rng.random() < 0.5:  # a field gate
        s = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(edge, axis=0), axis=1))])
        g = rng.uniform(10, length - 15)

        def cut(a: float, b: float) -> np.ndarray:
            t = np.linspace(a, b, max(2, int((b - a) / 15) + 2))
            return np.stack([np.interp(t, s, edge[:, 0]), np.interp(t, s, edge[:, 1])], -1)

        parts = [cut(0, g), cut(g + 5, length)]
    bits = Occupancy.ROAD | Occupancy.LOT | Occupancy.BUILDING
    for part in parts:
        for piece in ctx.occ.split_free(part, bits, 1.0, 3.0):
            if kind == "hedge":
                ctx.lines.append(line_feature(piece, "hedge", rng.uniform(1.5, 3.5), rng.uniform(1.2, 2.5)))
            else:
                ctx.lines.append(line_feature(piece, "fence", 1.2, 0.05))
            if kind == "hedge":
                spacing = rng.uniform(7, 10) if rng.random() < 0.15 else rng.uniform(15, 45)
                s = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(piece, axis=0), axis=1))])
                for sv in np.arange(rng.uniform(0, spacing), s[-1], spacing):
                    if rng.random() < 0.7:
                        xy = np.array([np.interp(sv, s, piece[:, 0]), np.interp(sv, s, piece[:, 1])])
                        ctx.add_tree(xy, rng.uniform(3, 7), rng.uniform(8, 20), check=True, kind="broad")


def _wood(ctx: PlotContext, poly: np.ndarray, rng: np.random.Generator) -> None:
    lo, hi = poly.min(0), poly.max(0)
    spacing = rng.uniform(6.5, 8.5)
    gx, gy = np.meshgrid(np.arange(lo[0], hi[0], spacing), np.arange(lo[1], hi[1], spacing))
    pts = np.stack([gx.ravel(), gy.ravel()], -1) + rng.uniform(-2.5, 2.5, (gx.size, 2))
    pts = pts[points_in_polygon(pts, poly)]
    pts = pts[ctx.occ.points_free(pts, Occupancy.ROAD | Occupancy.BUILDING)]
    conifer = rng.random() < 0.25
    for q in pts:
        ctx.add_tree(q, rng.uniform(3, 5.5), rng.uniform(10, 22), check=False, kind="conifer" if conifer else "broad")
