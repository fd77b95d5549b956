"""rslpf.maps: north-up crops of a georeferenced map."""

from __future__ import annotations

import numpy as np
import pytest

from rslpf.errors import OutsideMapError
from rslpf.geometry import RasterGeoref, crop_pixel_from_world
from rslpf.maps.satellite import SatelliteMap


def dot_map(x: float, y: float, res: float = 0.5) -> tuple[SatelliteMap, np.ndarray]:
    """A map with a 3 x 3 px dot near (x, y); also returns the dot's exact world centre."""
    g = RasterGeoref(x_left=1000.0, y_top=2000.0, resolution=res, height=400, width=600)
    img = np.zeros((g.height, g.width, 3), np.float32)
    r, c = np.round(g.pixel_from_world(np.array([x, y]))).astype(int)
    img[r - 1 : r + 2, c - 1 : c + 2] = 1.0
    return SatelliteMap(img, g, source="test-map"), g.world_from_pixel(np.array([r, c], float))


class TestCrop:
    @pytest.mark.parametrize("size", [64, 65])
    def test_point_lands_at_the_convention_pixel(self, size: int) -> None:
        m, dot = dot_map(1150.0, 1900.0)
        centre = np.array([1140.25, 1905.5])
        crop = m.crop(centre, size, resolution=0.5)
        assert crop.image.shape == (3, size, size)
        img = crop.image[0]
        rr, cc = np.mgrid[:size, :size]
        peak = np.array([(img * rr).sum(), (img * cc).sum()]) / img.sum()
        np.testing.assert_allclose(peak, crop_pixel_from_world(dot, centre, size, 0.5), atol=0.05)

    def test_coarser_resolution(self) -> None:
        m, dot = dot_map(1150.0, 1900.0)
        crop = m.crop(dot, 33, resolution=2.0)
        img = crop.image[0]
        assert np.unravel_index(np.argmax(img), img.shape) == (16, 16)

    def test_outside_raises_with_source(self) -> None:
        m, _ = dot_map(1150.0, 1900.0)
        with pytest.raises(OutsideMapError, match="test-map"):
            m.crop((1010.0, 1900.0), 64)
        partial = m.crop((1010.0, 1900.0), 64, allow_partial=True)
        assert partial.image[:, :, 0].max() == 0.0
