"""Vehicles of a world: parked cars on the drive's and the imagery's day, traffic frozen in time."""

from __future__ import annotations

import numpy as np

from .polyline import cumulative_length
from .types import CarSet

__all__ = ["random_cars", "parked_car_sets", "traffic_cars", "concat_cars", "clear_of"]


# Car paint as seen from above (UK fleet: many white, black, grey, silver).
_CAR_COLOURS = np.array(
    [
        [0.92, 0.92, 0.92],
        [0.08, 0.08, 0.09],
        [0.55, 0.56, 0.58],
        [0.75, 0.76, 0.78],
        [0.12, 0.2, 0.45],
        [0.6, 0.08, 0.07],
        [0.25, 0.27, 0.3],
        [0.2, 0.35, 0.25],
        [0.75, 0.6, 0.25],
    ]
)
_CAR_COLOUR_P = np.array([0.22, 0.18, 0.16, 0.14, 0.1, 0.08, 0.06, 0.03, 0.03])


def random_cars(rng: np.random.Generator, xy: np.ndarray, yaw: np.ndarray, lorry_share: float = 0.0) -> CarSet:
    """Cars (and a share of vans/lorries) at the given centres (N, 2) and yaws (N,)."""
    n = len(xy)
    lorry = rng.random(n) < lorry_share
    van = ~lorry & (rng.random(n) < 0.1)
    length = np.where(
        lorry, rng.uniform(10.0, 16.5, n), np.where(van, rng.uniform(5.0, 6.5, n), rng.uniform(3.9, 4.9, n))
    )
    width = np.where(lorry, 2.5, np.where(van, rng.uniform(1.95, 2.1, n), rng.uniform(1.72, 1.9, n)))
    height = np.where(
        lorry, rng.uniform(3.2, 4.0, n), np.where(van, rng.uniform(2.0, 2.6, n), rng.uniform(1.4, 1.65, n))
    )
    colour = _CAR_COLOURS[rng.choice(len(_CAR_COLOURS), n, p=_CAR_COLOUR_P)]
    colour = np.clip(colour * rng.uniform(0.9, 1.1, (n, 1)), 0.0, 1.0)
    colour[lorry] = np.clip(rng.uniform(0.55, 0.95, (int(lorry.sum()), 1)) * [1.0, 1.0, 1.0], 0, 1)
    return CarSet(np.asarray(xy, float).reshape(n, 2), np.asarray(yaw, float), length, width, height, colour)


def _concat_cars(parts: list[CarSet]) -> CarSet:
    parts = [p for p in parts if len(p)]
    if not parts:
        return CarSet.empty()
    return CarSet(
        *(np.concatenate([getattr(p, f) for p in parts]) for f in ("xy", "yaw", "length", "width", "height", "colour"))
    )


def parked_car_sets(
    rng: np.random.Generator,
    slot_xy: np.ndarray,
    slot_yaw: np.ndarray,
    occupancy: float = 0.55,
    same_car: float = 0.33,
    lorry_share: float = 0.0,
) -> tuple[CarSet, CarSet]:
    """(cars on the drive's day, parked cars on the imagery's day) over parking slots.

    Each slot is taken with probability ``occupancy`` on each day; a car present on the
    drive's day is the very same car in the imagery with probability ``same_car``.
    Cars may face either way along a slot's yaw.
    """
    n = len(slot_xy)
    if n == 0:
        return CarSet.empty(), CarSet.empty()
    flip = np.where(rng.random(n) < 0.5, 0.0, np.pi)
    yaw = np.asarray(slot_yaw) + flip
    jitter = rng.normal(0.0, 0.25, (n, 2))
    all_cars = random_cars(rng, np.asarray(slot_xy) + jitter, yaw, lorry_share)
    on_drive = rng.random(n) < occupancy
    kept = on_drive & (rng.random(n) < same_car)
    # Slots not kept from the drive's day fill so that the imagery holds ~as many cars.
    p_other = max(0.0, occupancy - occupancy * same_car) / max(1e-9, 1.0 - occupancy * same_car)
    other = ~kept & (rng.random(n) < p_other)
    redrawn = random_cars(
        rng,
        np.asarray(slot_xy) + rng.normal(0.0, 0.25, (n, 2)),
        np.asarray(slot_yaw) + np.where(rng.random(n) < 0.5, 0.0, np.pi),
        lorry_share,
    )

    def pick(cs: CarSet, m: np.ndarray) -> CarSet:
        return CarSet(cs.xy[m], cs.yaw[m], cs.length[m], cs.width[m], cs.height[m], cs.colour[m])

    drive = pick(all_cars, on_drive)
    imagery = _concat_cars([pick(all_cars, kept), pick(redrawn, other)])
    return drive, imagery


def traffic_cars(
    rng: np.random.Generator,
    lanes: list[tuple[np.ndarray, float]],
    per_metre: float,
    lorry_share: float = 0.05,
    clear_ends_m: float = 12.0,
) -> CarSet:
    """Moving vehicles frozen in time: Poisson along each lane, given as (polyline, signed
    left offset); a negative offset drives against the polyline's direction."""
    xy, yaw = [], []
    for p, offset in lanes:
        s = cumulative_length(p)
        if s[-1] <= 2 * clear_ends_m:
            continue
        k = rng.poisson(per_metre * (s[-1] - 2 * clear_ends_m))
        if k == 0:
            continue
        q = np.sort(rng.uniform(clear_ends_m, s[-1] - clear_ends_m, k))
        pts = np.stack([np.interp(q, s, p[:, 0]), np.interp(q, s, p[:, 1])], -1)
        t = np.stack(
            [
                np.interp(q + 0.5, s, p[:, 0]) - np.interp(q - 0.5, s, p[:, 0]),
                np.interp(q + 0.5, s, p[:, 1]) - np.interp(q - 0.5, s, p[:, 1]),
            ],
            -1,
        )
        heading = np.arctan2(t[:, 1], t[:, 0])
        normal = np.stack([-np.sin(heading), np.cos(heading)], -1)
        xy.append(pts + abs(offset) * np.sign(offset) * normal)
        yaw.append(heading + (np.pi if offset < 0 else 0.0))
    if not xy:
        return CarSet.empty()
    return random_cars(rng, np.concatenate(xy), np.concatenate(yaw), lorry_share)


def concat_cars(parts: list[CarSet]) -> CarSet:
    """One CarSet holding all of ``parts`` in order."""
    return _concat_cars(parts)


def clear_of(cars: CarSet, xy: np.ndarray, radius_m: float) -> CarSet:
    """The vehicles of ``cars`` whose centres lie farther than ``radius_m`` (m) from ``xy`` (2,):
    what a radar at ``xy`` can have around it without a collision."""
    keep = np.hypot(*(cars.xy - np.asarray(xy, np.float64)[:2]).T) > radius_m
    return CarSet(*(getattr(cars, f)[keep] for f in ("xy", "yaw", "length", "width", "height", "colour")))
