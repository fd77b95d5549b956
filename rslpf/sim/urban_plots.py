"""Plots along an urban street side: terraces, houses with gardens, quads, shops, open land.

``fill_frontage`` walks one side of a street centreline and lays plots one after another,
each checked against an ``Occupancy`` raster (roads, pavements and earlier plots), so that
nothing built overlaps a road or another plot. A ``PlotContext`` (``rslpf.sim.plot_context``)
collects what is built.
"""

from __future__ import annotations

import math

import numpy as np

from .occupancy import Occupancy
from .plot_context import (
    FLAT_ROOFS,
    FRONT_BOUNDARY,
    HOUSE_ROOFS,
    Frontage,
    PlotContext,
    add_boundary,
    garden_colour,
    take_lot,
)

__all__ = ["fill_frontage"]


def _terrace(ctx: PlotContext, fr: Frontage, s: float, s1: float) -> float | None:
    rng = ctx.rng
    wh = rng.uniform(4.6, 6.2)
    n = min(int(rng.integers(3, 11)), int((s1 - s) // wh))
    if n < 2:
        return s1
    w, setback, d, g = n * wh, rng.uniform(0.8, 3.5), rng.uniform(8.0, 10.5), rng.uniform(14, 40)
    f = fr.frame(s, w)
    depth = take_lot(ctx, f, w, [setback + d + g * k for k in (1.0, 0.75, 0.5, 0.3)] + [setback + d + 4]) if f else None
    if depth is None:
        return None
    roof = ctx.roof(HOUSE_ROOFS)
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
        ctx.add_area(f.rect(0, w, 0, setback), "garden", garden_colour(rng))
    ctx.add_area(f.rect(0, w, setback + d, depth), "garden", garden_colour(rng))
    add_boundary(ctx, f.pt(0, 0.3), f.pt(w, 0.3), FRONT_BOUNDARY)
    for k in range(n + 1):
        ctx.add_line(np.stack([f.pt(k * wh, setback + d + 0.2), f.pt(k * wh, depth - 0.2)]), "fence", 1.8, 0.06)
    add_boundary(ctx, f.pt(0, depth - 0.2), f.pt(w, depth - 0.2), {"wall": 0.4, "fence": 0.35, "hedge": 0.25})
    if back > 6:
        for k in range(n):
            if rng.random() < 0.45:
                ctx.add_tree(
                    f.pt(rng.uniform(k * wh + 1, (k + 1) * wh - 1), rng.uniform(setback + d + 4, depth - 1)),
                    rng.uniform(1.5, 4.0),
                    rng.uniform(4, 12),
                )
    return s + w + (rng.uniform(1.5, 4.0) if rng.random() < 0.5 else 0.0)


def _detached(ctx: PlotContext, fr: Frontage, s: float, s1: float) -> float | None:
    rng = ctx.rng
    semi = rng.random() < 0.35
    wh = rng.uniform(11, 15) if semi else rng.uniform(8, 15)
    gl, gr = rng.uniform(1.5, 5.0), rng.uniform(1.5, 5.0)
    w = gl + wh + gr
    if s + w > s1:
        return s1
    setback, d, g = rng.uniform(4, 10), rng.uniform(8, 13), rng.uniform(18, 45)
    f = fr.frame(s, w)
    depth = take_lot(ctx, f, w, [setback + d + g * k for k in (1.0, 0.75, 0.5, 0.3)] + [setback + d + 6]) if f else None
    if depth is None:
        return None
    style = "hip" if rng.random() < 0.45 else "gable"
    ctx.add_building(
        f.rect(gl, gl + wh, setback, setback + d),
        rng.uniform(7, 10.5),
        ctx.roof(HOUSE_ROOFS),
        style,
        check=False,
    )
    ctx.add_area(f.rect(0, w, 0, setback), "garden", garden_colour(rng))
    ctx.add_area(f.rect(0, w, setback + d, depth), "garden", garden_colour(rng))
    drive_u = (0.2, gl - 0.2) if gl >= gr else (gl + wh + 0.2, w - 0.2)
    if drive_u[1] - drive_u[0] >= 2.6:
        drive = f.rect(drive_u[0], drive_u[1], 0, setback + d * 0.7)
        ctx.add_area(drive, "pavement", tuple(float(v) for v in rng.uniform(0.5, 0.68) * np.array([1, 0.97, 0.92])))
        ctx.occ.stamp_polygon(drive, Occupancy.BUILDING)  # keeps later buildings off the drive
        if rng.random() < 0.7:
            c = f.pt(0.5 * (drive_u[0] + drive_u[1]), max(2.6, setback * 0.55))
            ctx.add_slot("driveway", c, math.atan2(f.n[1], f.n[0]))
    if rng.random() < 0.7:
        add_boundary(
            ctx,
            f.pt(0, 0.3),
            f.pt(drive_u[0], 0.3) if drive_u[0] > 1 else f.pt(drive_u[1], 0.3),
            {"hedge": 0.5, "wall": 0.35, "fence": 0.15},
        )
    for u in (0.1, w - 0.1):
        add_boundary(ctx, f.pt(u, setback + d * 0.5), f.pt(u, depth - 0.2), {"fence": 0.6, "hedge": 0.3, "wall": 0.1})
    add_boundary(ctx, f.pt(0, depth - 0.2), f.pt(w, depth - 0.2), {"hedge": 0.45, "fence": 0.4, "wall": 0.15})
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


def _college(ctx: PlotContext, fr: Frontage, s: float, s1: float) -> float | None:
    rng = ctx.rng
    fw = min(rng.uniform(40, 95), s1 - s)
    if fw < 35:
        return None
    t, h, sb = rng.uniform(8, 12), rng.uniform(11, 18), rng.uniform(0, 4)
    f = fr.frame(s, fw)
    depth = take_lot(ctx, f, fw, [sb + rng.uniform(45, 75), sb + 38, sb + 30]) if f else None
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


def _shops(ctx: PlotContext, fr: Frontage, s: float, s1: float) -> float | None:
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
    depth = take_lot(ctx, f, total, [dmax + yard, dmax + 3]) if f else None
    if depth is None:
        return None
    for u0, u1, d in units:
        style = "flat" if rng.random() < 0.6 else "gable"
        roof = ctx.roof(FLAT_ROOFS if style == "flat" else HOUSE_ROOFS)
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
    add_boundary(ctx, f.pt(0, depth - 0.2), f.pt(total, depth - 0.2), {"wall": 0.6, "fence": 0.4})
    return s + total + rng.uniform(0, 4)


def _flats(ctx: PlotContext, fr: Frontage, s: float, s1: float) -> float | None:
    rng = ctx.rng
    fw = min(rng.uniform(22, 48), s1 - s)
    if fw < 15:
        return None
    d, sb, back = rng.uniform(12, 20), rng.uniform(5, 12), rng.uniform(10, 28)
    f = fr.frame(s, fw)
    depth = take_lot(ctx, f, fw, [sb + d + back, sb + d + 4]) if f else None
    if depth is None:
        return None
    ctx.add_building(
        f.rect(2, fw - 2, sb, sb + d),
        rng.uniform(11, 24),
        ctx.roof(FLAT_ROOFS),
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
    add_boundary(ctx, f.pt(0, 0.3), f.pt(fw, 0.3), {"fence": 0.4, "hedge": 0.3, "none": 0.3})
    return s + fw + rng.uniform(4, 12)


def _open(ctx: PlotContext, fr: Frontage, s: float, s1: float) -> float | None:
    rng = ctx.rng
    fw = min(rng.uniform(30, 90), s1 - s)
    if fw < 20:
        return None
    f = fr.frame(s, fw)
    depth = take_lot(ctx, f, fw, [rng.uniform(40, 100), 30, 20]) if f else None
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
        add_boundary(ctx, f.pt(0, 0.3), f.pt(fw, 0.3), {"fence": 0.4, "wall": 0.3, "none": 0.3})
        return s + fw
    ctx.add_area(f.rect(0, fw, 0, depth), "grass", garden_colour(rng))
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
        ctx.add_tree(f.pt(rng.uniform(1, fw - 1), rng.uniform(2, depth - 1)), rng.uniform(2.5, 7), rng.uniform(6, 20))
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
    fr = Frontage(q, offset, side)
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
