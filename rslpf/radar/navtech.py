"""Decoder of the Navtech polar PNG layout shared by Oxford Radar RobotCar and Boreas.

Each image row is one azimuth: bytes 0-7 the int64 little-endian UNIX timestamp (us),
bytes 8-9 the uint16 encoder count (azimuth = count / 5600 * 2 pi), byte 10 a flag
(Oxford: 255 when the azimuth is a real reading), bytes 11.. the uint8 power per bin.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import cv2
import numpy as np

from ..errors import DataFormatError
from .scan import RadarScan

__all__ = ["ENCODER_TICKS", "HEADER_BYTES", "ScanFiles", "decode_navtech_png", "encode_navtech_png"]

ENCODER_TICKS = 5600
HEADER_BYTES = 11


def decode_navtech_png(
    path: str | Path,
    range_resolution: float,
    first_bin_range: float,
    expected_bins: int | None = None,
) -> tuple[RadarScan, np.ndarray]:
    """Read a Navtech PNG into a RadarScan; also returns the raw flag byte per azimuth.

    Raises DataFormatError naming the file when it is unreadable, not 8-bit greyscale, too
    narrow, of an unexpected width, or its timestamps or encoder counts are inconsistent.
    """
    path = Path(path)
    if not path.is_file():
        raise DataFormatError(f"{path}: no such radar scan file")
    raw = cv2.imread(str(path), cv2.IMREAD_UNCHANGED)
    if raw is None:
        raise DataFormatError(f"{path}: not a readable PNG (corrupt or truncated)")
    if raw.dtype != np.uint8 or raw.ndim != 2:
        raise DataFormatError(f"{path}: expected an 8-bit greyscale PNG, got dtype {raw.dtype} with shape {raw.shape}")
    if raw.shape[1] <= HEADER_BYTES:
        raise DataFormatError(f"{path}: {raw.shape[1]} columns is too narrow for the 11-byte header")
    bins = raw.shape[1] - HEADER_BYTES
    if expected_bins is not None and bins != expected_bins:
        raise DataFormatError(f"{path}: {bins} range bins per azimuth (width {raw.shape[1]}), expected {expected_bins}")
    timestamps = np.ascontiguousarray(raw[:, :8]).view("<i8")[:, 0].astype(np.int64)
    counts = np.ascontiguousarray(raw[:, 8:10]).view("<u2")[:, 0].astype(np.int64)
    if np.any(counts >= ENCODER_TICKS):
        row = int(np.flatnonzero(counts >= ENCODER_TICKS)[0])
        raise DataFormatError(f"{path}: row {row}: encoder count {counts[row]} >= {ENCODER_TICKS}")
    if np.any(np.diff(timestamps) < 0):
        row = int(np.flatnonzero(np.diff(timestamps) < 0)[0]) + 1
        raise DataFormatError(f"{path}: row {row}: azimuth timestamps go backwards")
    azimuths = counts.astype(np.float64) / ENCODER_TICKS * 2.0 * np.pi
    flags = raw[:, 10].copy()
    power = raw[:, HEADER_BYTES:].astype(np.float32) / 255.0
    scan = RadarScan(
        timestamps=timestamps,
        azimuths=azimuths,
        valid=flags == 255,
        power=power,
        range_resolution=float(range_resolution),
        first_bin_range=float(first_bin_range),
        source=str(path),
    )
    return scan, flags


def encode_navtech_png(scan: RadarScan, path: str | Path, flag: int = 255) -> None:
    """Write a scan in the Navtech PNG layout (used by the tests and by exported sim drives)."""
    a = scan.num_azimuths
    raw = np.zeros((a, HEADER_BYTES + scan.num_bins), dtype=np.uint8)
    raw[:, :8] = scan.timestamps.astype("<i8").view(np.uint8).reshape(a, 8)
    counts = np.round(scan.azimuths / (2.0 * np.pi) * ENCODER_TICKS).astype("<u2") % ENCODER_TICKS
    raw[:, 8:10] = counts.astype("<u2").view(np.uint8).reshape(a, 2)
    raw[:, 10] = flag
    raw[:, HEADER_BYTES:] = np.clip(np.round(scan.power * 255.0), 0, 255).astype(np.uint8)
    if not cv2.imwrite(str(path), raw):
        raise DataFormatError(f"{path}: could not write PNG")


@dataclass(frozen=True)
class ScanFiles:
    """A drive's scan source: decodes frame i's PNG on demand with ``decode`` (a module-level
    function, so this stays picklable, unlike a closure); errors name the frame."""

    paths: tuple[Path, ...]
    decode: Callable[[Path], RadarScan]

    def __call__(self, i: int) -> RadarScan:
        try:
            return self.decode(self.paths[i])
        except DataFormatError as exc:
            raise DataFormatError(f"frame {i}: {exc}") from exc
