"""Simulated worlds: ``generate_world`` and the geometry helpers its generators share.

A world is vector geometry in metres (x east, y north; see ``rslpf.sim.types``). The urban
(north/central Oxford-like) and highway (rural dual carriageway) generators live in
``rslpf.sim.urban`` and ``rslpf.sim.highway``, their shared helpers in ``rslpf.sim.polyline``,
``rslpf.sim.occupancy``, ``rslpf.sim.road_graph`` and ``rslpf.sim.cars``; both draw every
random number from the one ``np.random.Generator`` made from the seed, so a seed gives the same
world on any machine.

Per-edge road-graph metadata that ``RoadGraph`` has no field for is kept in ``world.meta``:
``edge_kind`` (road class: "street", "main", "ring", "roundabout", "carriageway", "slip"),
``lane_offset_m`` (left offset of the driving lane's centre from
the edge's polyline, in the direction of travel), ``one_way`` (if true, legal only from
``edges[e, 0]`` to ``edges[e, 1]``).
"""

from __future__ import annotations

import logging
import math
import time

import numpy as np

from ..errors import ConfigError
from . import SIM_VERSION
from .highway import generate_highway
from .types import World
from .urban import generate_urban

__all__ = ["WORLD_KINDS", "generate_world"]

log = logging.getLogger(__name__)

WORLD_KINDS = ("urban", "highway")


def generate_world(kind: str, seed: int, route_length_m: float | None = None, extent_m: float | None = None) -> World:
    """Generate a world of ``kind`` ("urban" or "highway") from ``seed``.

    ``route_length_m``: the urban road graph holds a simple cycle at least this long
    (default 2800 m, listed in ``meta["loop_nodes"]``); the highway's main line allows a
    one-way drive at least this long (default 6000 m, ``meta["route_nodes"]``).
    ``extent_m``: urban side length / highway lateral width in metres (default: what the
    route needs, at least 1400 m urban and 640 m highway). Raises ConfigError on a bad kind
    or an extent too small for the route.
    """
    if kind not in WORLD_KINDS:
        raise ConfigError(f"generate_world: unknown world kind {kind!r}; expected one of {WORLD_KINDS}")
    if route_length_m is not None and not (math.isfinite(route_length_m) and route_length_m > 0):
        raise ConfigError(f"generate_world: route_length_m must be positive, got {route_length_m}")
    if extent_m is not None and not (math.isfinite(extent_m) and extent_m > 0):
        raise ConfigError(f"generate_world: extent_m must be positive, got {extent_m}")
    start = time.perf_counter()
    rng = np.random.default_rng(seed)
    if kind == "urban":
        world = generate_urban(rng, int(seed), route_length_m, extent_m)
    else:
        world = generate_highway(rng, int(seed), route_length_m, extent_m)
    world.meta["sim_version"] = SIM_VERSION
    world.meta["seed"] = int(seed)
    world.meta["generation_seconds"] = time.perf_counter() - start
    log.debug("generated %s world seed %d in %.2f s", kind, seed, world.meta["generation_seconds"])
    return world
