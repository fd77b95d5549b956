"""Maps: georeferenced north-up rasters cropped around a pose (overhead imagery), and the
map-alignment value type (a map's georeferencing error as an SE(2) transform)."""

from .satellite import SatelliteCrop, SatelliteMap

__all__ = ["SatelliteMap", "SatelliteCrop"]
