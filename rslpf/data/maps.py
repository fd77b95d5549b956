"""A drive's map from a file or a kind: overhead imagery or an OpenStreetMap extract.

``load_map`` reads either kind into a ``rslpf.maps.raster.MapRaster`` in a drive's CRS:
``.osm``, ``.osm.pbf``, ``.pbf``, ``.osm.gz`` and ``.osm.bz2`` files are OpenStreetMap
(``rslpf.data.osm``, rasterised by ``rslpf.maps.osm`` at ``OSM_RESOLUTION``), anything else
imagery (``rslpf.data.imagery``). ``map_in_crs`` places a map already loaded.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from ..errors import ConfigError, DataFormatError
from ..maps.osm import OsmMap, render_osm_map
from ..maps.raster import MapRaster

__all__ = ["OSM_SUFFIXES", "OSM_RESOLUTION", "MAP_CHOICES", "is_osm_path", "load_map", "map_in_crs", "drive_map"]

OSM_SUFFIXES = (".osm", ".pbf", ".osm.pbf", ".osm.gz", ".osm.bz2")
#: m/px of OSM rasters: the shipped network's resolution, so that its crops are exact shifts.
OSM_RESOLUTION = 1.3
#: What ``--map`` takes besides a file: the kind of map a simulated drive renders.
MAP_CHOICES = ("imagery", "osm")


def is_osm_path(path: str | Path) -> bool:
    """Whether ``path`` names an OpenStreetMap file (by its suffix)."""
    name = Path(path).name.lower()
    return any(name.endswith(s) for s in OSM_SUFFIXES)


def load_map(path: str | Path, crs: str | None = None, resolution: float | None = None) -> MapRaster:
    """The map in ``path``, in ``crs`` (None: the file's own, or its UTM zone for OSM).
    ``resolution`` (m/px): the OSM raster's (default ``OSM_RESOLUTION``) or the imagery's
    after reprojection (default: its own)."""
    path = Path(path).expanduser()
    if not path.exists():
        raise DataFormatError(f"{path}: no such map file")
    if is_osm_path(path):
        from .osm import load_osm

        data = load_osm(path, crs=crs or "utm")
        return render_osm_map(data, float(resolution or OSM_RESOLUTION))
    from .imagery import load_imagery

    return load_imagery(path, crs=crs)


def map_in_crs(map_: MapRaster | str | Path | None, crs: str) -> MapRaster | None:
    """A drive's map in the drive's CRS: a path is loaded (``load_map``), a map in another CRS
    reprojected (imagery) or refused (an OSM raster: load its file in the drive's CRS)."""
    if map_ is None or map_ is False:
        return None
    if not isinstance(map_, MapRaster):
        return load_map(map_, crs=crs)
    if map_.crs == crs:
        return map_
    if map_.crs == "local":
        raise ConfigError(f"{map_.source}: a 'local' map cannot be placed in the drive's {crs}")
    if isinstance(map_, OsmMap):
        raise ConfigError(f"{map_.source}: an OSM map in {map_.crs}; load its file in the drive's {crs} instead")
    from .reproject import reproject_map

    return reproject_map(map_, crs)


def drive_map(
    map_: MapRaster | str | Path | None, crs: str, poses: np.ndarray, name: str, allow_partial: bool = False
) -> MapRaster | None:
    """A real drive's map in its CRS, refused (OutsideMapError naming both extents) when it does
    not cover the drive's poses (N, 3), or covers only some of them without ``allow_partial``."""
    placed = map_in_crs(map_, crs)
    if placed is not None:
        placed.check_covers(np.asarray(poses)[:, :2], f"drive {name}", allow_partial=allow_partial)
    return placed
