"""Front boundaries along a mapped street: the walls and hedges between footway and house.

OpenStreetMap maps the buildings of a street but seldom the low walls, hedges and railings at
the back of its footways, and a radar at 2 m sees them first: they are most of what lies 10-20 m
from it in a street of front gardens. The urban generator gives every house front one
(``rslpf.sim.plot_context.FRONT_BOUNDARY``); ``front_boundaries`` gives them to a street built
from a map the same way, one per plot along both footways of every carriageway, except where a
mapped building stands at the footway (its facade is the frontage).
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np

from .occupancy import Occupancy
from .plot_context import FRONT_BOUNDARY, boundary_spec
from .polyline import cumulative_length, offset_polyline, resample_polyline
from .types import LineFeature

__all__ = ["FrontageConfig", "Carriageway", "front_boundaries"]

#: (centreline (N, 2) m, carriageway width m): one road as the frontage sees it
Carriageway = tuple[np.ndarray, float]


@dataclass(frozen=True)
class FrontageConfig:
    """Where a street built from a map gets its front boundaries."""

    footway_m: tuple[float, float] = (1.9, 2.8)  # the urban generator's street pavements
    plot_width_m: tuple[float, float] = (6.0, 14.0)  # one boundary per plot
    #: none this near a mapped building: a facade this close to the footway is the frontage
    facade_clear_m: float = 3.0


def front_boundaries(
    roads: list[Carriageway],
    bounds: tuple[float, float, float, float],
    rng: np.random.Generator,
    cfg: FrontageConfig,
    buildings: Occupancy | None = None,
) -> list[LineFeature]:
    """Front boundaries at the back of both footways of every carriageway (local metres): one
    per plot, a wall, a hedge or none as the urban generator draws a house's; cut where they
    meet another street, or come within ``cfg.facade_clear_m`` of a building of ``buildings``."""
    streets = Occupancy(bounds)
    footways = rng.uniform(*cfg.footway_m, len(roads))
    for (q, w), pav in zip(roads, footways, strict=True):
        streets.stamp_polyline(np.asarray(q, np.float64), w / 2.0 + pav, Occupancy.ROAD)
    if buildings is not None:
        r = int(round(cfg.facade_clear_m / buildings.res))
        disc = cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (2 * r + 1, 2 * r + 1))
        streets.grid |= cv2.dilate(buildings.grid & np.uint8(Occupancy.BUILDING), disc)
    out = []
    for (q0, w), pav in zip(roads, footways, strict=True):
        q = resample_polyline(np.asarray(q0, np.float64), 1.0)
        s = cumulative_length(q)
        for side in (1.0, -1.0):
            edge = offset_polyline(q, side * (w / 2.0 + pav + 0.6))  # just behind the footway's stamp
            cuts = np.cumsum(rng.uniform(*cfg.plot_width_m, int(s[-1] / cfg.plot_width_m[0]) + 2))
            cuts = np.concatenate([[0.0], cuts[cuts < s[-1]], [s[-1]]])
            for a, b in zip(cuts[:-1], cuts[1:], strict=True):
                spec = boundary_spec(rng, FRONT_BOUNDARY)
                if spec is None or b - a < 2.0:
                    continue
                si = np.linspace(a, b, max(2, int(b - a) + 1))
                xy = np.stack([np.interp(si, s, edge[:, 0]), np.interp(si, s, edge[:, 1])], -1)
                for part in streets.split_free(xy, Occupancy.ROAD | Occupancy.BUILDING, 0.5, 2.0):
                    out.append(LineFeature(part, *spec))
    return out
