"""SatelliteMap: overhead imagery (RGB or single-band) as a MapRaster.

The in-memory map is the common form; loaders for GeoTIFF, world-file images and XYZ tile
folders (``rslpf.data.imagery``) build one.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import ClassVar

from .raster import MapCrop, MapRaster

__all__ = ["SatelliteMap", "SatelliteCrop"]

#: A crop of any map; the name of its imagery days.
SatelliteCrop = MapCrop


@dataclass
class SatelliteMap(MapRaster):
    """A north-up overhead image: ``image`` (H, W, C) float32 in [0, 1], C = 3 (RGB) or 1."""

    kind: ClassVar[str] = "imagery"

    @property
    def channel_names(self) -> tuple[str, ...]:
        return ("red", "green", "blue") if self.channels == 3 else tuple(f"band{i}" for i in range(self.channels))
