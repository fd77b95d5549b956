"""The simulated world as vector geometry: the one truth both renderers see.

All coordinates are world metres (x east, y north); polygons are (K, 2) arrays,
counter-clockwise, not closed (the last vertex is not repeated). Heights are metres above
flat ground. Colours are RGB floats in [0, 1] as the satellite sees them.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

__all__ = [
    "Building",
    "LineFeature",
    "Road",
    "Area",
    "PointSet",
    "CarSet",
    "RoadGraph",
    "World",
    "LINE_KINDS",
    "AREA_KINDS",
    "POLE_KINDS",
    "MPH",
]

MPH = 0.44704  # metres per second in one mile per hour (UK speed limits)
# Vertical linear structures. Radar: walls block, fences and barriers reflect strongly and
# partly transmit, hedges scatter and transmit; kerbs are low (weak, grazing returns).
LINE_KINDS = ("wall", "fence", "hedge", "barrier", "kerb")
# Flat ground cover: no vertical structure, so almost no radar return.
AREA_KINDS = ("pavement", "grass", "field", "garden", "car_park", "water", "courtyard")
POLE_KINDS = ("lamp", "sign", "pole", "bollard")


@dataclass(frozen=True)
class Building:
    """A building: footprint polygon (K, 2) m, height m, roof appearance."""

    footprint: np.ndarray
    height: float
    roof_colour: tuple[float, float, float]
    roof_style: str = "flat"  # "flat" | "gable" | "hip"
    material: str = "brick"  # "brick" | "concrete" | "glass" | "metal" (radar reflectivity)


@dataclass(frozen=True)
class LineFeature:
    """A vertical linear structure along a polyline (K, 2) m."""

    points: np.ndarray
    kind: str  # one of LINE_KINDS
    height: float
    thickness: float = 0.3  # metres


@dataclass(frozen=True)
class Road:
    """A road: centreline polyline (K, 2) m, full width m, and its class."""

    centreline: np.ndarray
    width: float
    kind: str = "street"  # "street" | "main" | "carriageway" | "slip" | "roundabout"
    lanes: int = 2
    markings: bool = True


@dataclass(frozen=True)
class Area:
    """Flat ground cover: polygon (K, 2) m and its kind (one of AREA_KINDS)."""

    polygon: np.ndarray
    kind: str
    colour: tuple[float, float, float] | None = None


@dataclass(frozen=True)
class PointSet:
    """Point-like vertical objects (trees or poles) as parallel arrays of length N.

    ``radius``: canopy radius (trees) or pole radius (m); ``trunk``: trunk radius (m, trees);
    ``height``: m; ``kind``: per-object string label.
    """

    xy: np.ndarray
    radius: np.ndarray
    height: np.ndarray
    trunk: np.ndarray
    kind: np.ndarray

    @staticmethod
    def empty() -> PointSet:
        z = np.zeros(0)
        return PointSet(np.zeros((0, 2)), z, z.copy(), z.copy(), np.zeros(0, dtype="<U8"))

    def __len__(self) -> int:
        return int(self.xy.shape[0])


@dataclass(frozen=True)
class CarSet:
    """Vehicles as oriented boxes: centres (N, 2) m, yaw (N,) rad, length, width, height (N,) m,
    colour (N, 3) RGB."""

    xy: np.ndarray
    yaw: np.ndarray
    length: np.ndarray
    width: np.ndarray
    height: np.ndarray
    colour: np.ndarray

    @staticmethod
    def empty() -> CarSet:
        z = np.zeros(0)
        return CarSet(np.zeros((0, 2)), z, z.copy(), z.copy(), z.copy(), np.zeros((0, 3)))

    def __len__(self) -> int:
        return int(self.xy.shape[0])

    def corners(self) -> np.ndarray:
        """(N, 4, 2) box corners in the world, counter-clockwise."""
        hl, hw = self.length / 2.0, self.width / 2.0
        local = np.stack(
            [
                np.stack([hl, hw], -1),
                np.stack([-hl, hw], -1),
                np.stack([-hl, -hw], -1),
                np.stack([hl, -hw], -1),
            ],
            1,
        )
        c, s = np.cos(self.yaw)[:, None], np.sin(self.yaw)[:, None]
        x = self.xy[:, None, 0] + c * local[..., 0] - s * local[..., 1]
        y = self.xy[:, None, 1] + s * local[..., 0] + c * local[..., 1]
        return np.stack([x, y], -1)


@dataclass(frozen=True)
class RoadGraph:
    """The drivable network: nodes (N, 2) m and undirected edges (E, 2) node indices, each
    edge with its road's centreline polyline (K, 2) from its first node to its second, the
    road's full width (E,) m and speed limit (E,) m/s. Traffic drives on the left (UK):
    a lane centre is offset to the left of the direction of travel."""

    nodes: np.ndarray
    edges: np.ndarray
    polylines: tuple[np.ndarray, ...]
    widths: np.ndarray
    speed_limits: np.ndarray


@dataclass(frozen=True)
class World:
    """A simulated world. ``kind`` is "urban" or "highway"; ``bounds`` = (x_min, y_min,
    x_max, y_max) m. ``cars_drive`` are the vehicles parked on the drive's day (the radar sees
    them, the imagery does not); ``cars_imagery`` those on the day the image was taken.
    ``removed_building_ids`` are indices of buildings present in the imagery but gone by the
    drive; ``new_buildings`` were built after the imagery (radar only)."""

    kind: str
    seed: int
    bounds: tuple[float, float, float, float]
    buildings: tuple[Building, ...]
    roads: tuple[Road, ...]
    lines: tuple[LineFeature, ...]
    areas: tuple[Area, ...]
    trees: PointSet
    poles: PointSet
    cars_drive: CarSet
    cars_imagery: CarSet
    road_graph: RoadGraph
    new_buildings: tuple[Building, ...] = ()
    removed_building_ids: tuple[int, ...] = ()
    tree_growth: float = 1.0  # canopy radius on the drive's day / in the imagery
    meta: dict = field(default_factory=dict)

    @property
    def size(self) -> tuple[float, float]:
        x0, y0, x1, y1 = self.bounds
        return (x1 - x0, y1 - y0)

    def buildings_at_drive(self) -> tuple[Building, ...]:
        """The buildings standing on the drive's day (what the radar sees)."""
        gone = set(self.removed_building_ids)
        kept = tuple(b for i, b in enumerate(self.buildings) if i not in gone)
        return kept + self.new_buildings
