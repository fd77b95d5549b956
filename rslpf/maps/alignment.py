"""A map's georeferencing error as one SE(2) transform between the world and the map.

Overhead imagery (and an OpenStreetMap map) is misregistered against the world frame that
GNSS reports in: shifts of metres, small rotations. With A the map alignment,

    p_map = o + R(phi) (p_world - o) + t,        heading_map = heading_world + phi,

o a fixed pivot near the drive (keeps phi and t decoupled; a rotation about a far origin would
look like a huge shift). The estimators (``rslpf.estimators.map_alignment``) estimate A; a
simulated map records its true A in ``meta["georef_error"]``.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np

from ..errors import ShapeError
from ..geometry import wrap_angle

__all__ = ["MapAlignment", "alignment_from_georef_error", "known_map_alignment"]


@dataclass(frozen=True)
class MapAlignment:
    """p_map = pivot + R(rotation) (p_world - pivot) + shift (m, world east/north; rad)."""

    pivot: np.ndarray = field(default_factory=lambda: np.zeros(2))
    shift: np.ndarray = field(default_factory=lambda: np.zeros(2))
    rotation: float = 0.0

    def __post_init__(self) -> None:
        if np.shape(self.pivot) != (2,) or np.shape(self.shift) != (2,) or not np.isfinite(self.rotation):
            raise ShapeError(f"MapAlignment: pivot and shift must be (2,), rotation finite; got {self}")

    def _rot(self, angle: float) -> np.ndarray:
        c, s = np.cos(angle), np.sin(angle)
        return np.array([[c, -s], [s, c]])

    def to_map(self, poses: np.ndarray) -> np.ndarray:
        """World poses (..., 3) or positions (..., 2) in the map's nominal frame."""
        p = np.asarray(poses, np.float64)
        out = p.copy()
        out[..., :2] = self.pivot + (p[..., :2] - self.pivot) @ self._rot(self.rotation).T + self.shift
        if p.shape[-1] == 3:
            out[..., 2] = wrap_angle(p[..., 2] + self.rotation)
        return out

    def to_world(self, poses: np.ndarray) -> np.ndarray:
        """Map-frame poses (..., 3) or positions (..., 2) in the world frame (inverse of to_map)."""
        p = np.asarray(poses, np.float64)
        out = p.copy()
        out[..., :2] = self.pivot + (p[..., :2] - self.pivot - self.shift) @ self._rot(-self.rotation).T
        if p.shape[-1] == 3:
            out[..., 2] = wrap_angle(p[..., 2] - self.rotation)
        return out

    def at_pivot(self, pivot: np.ndarray) -> MapAlignment:
        """The same transform written about another pivot."""
        pivot = np.asarray(pivot, np.float64)
        return MapAlignment(pivot, self.to_map(pivot) - pivot, self.rotation)

    def as_dict(self) -> dict:
        return {
            "pivot": self.pivot.tolist(),
            "shift_m": self.shift.tolist(),
            "rotation_deg": float(np.degrees(self.rotation)),
        }


def alignment_from_georef_error(error: dict) -> MapAlignment:
    """The alignment a simulated map's ``meta["georef_error"]`` describes (rslpf.sim.satellite)."""
    return MapAlignment(
        np.asarray(error["centre_xy"], np.float64), np.array([error["dx_m"], error["dy_m"]]), float(error["dtheta_rad"])
    )


def known_map_alignment(map_: Any) -> MapAlignment | None:
    """The true alignment of a map that records its georeferencing error (simulated maps), else None."""
    error = (getattr(map_, "meta", None) or {}).get("georef_error") if map_ is not None else None
    return alignment_from_georef_error(error) if error else None
