"""The radar sensor: polar scans and their Cartesian images, motion compensation of a sweep,
and the Navtech PNG format."""

from .scan import CartesianImage, RadarScan, polar_to_cartesian, rotate_north_up

__all__ = ["RadarScan", "CartesianImage", "polar_to_cartesian", "rotate_north_up"]
