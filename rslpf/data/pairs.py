"""Training pairs for RSL-Net, as the paper trains on them (offsets as ``docs/design.md`` defines them).

For a frame with true pose (x, y, theta) one pair holds:

- ``radar``: the Cartesian radar image at the true pose, forward up, (N, N);
- ``satellite``: a north-up crop (C, N, N) centred on the perturbed prior position p0 = p - d;
- ``prior_heading`` = theta + delta0, delta0 uniform in [-max_heading_offset, max_heading_offset];
- ``offset`` d = p_true - p_prior (m, east/north), uniform in [-max_offset_m, max_offset_m]^2;
- ``target_rotated`` I_R*: the radar rotated north-up by the true heading;
- ``target_shifted`` I: I_R* translated by d into the crop's frame (zero-filled, never
  re-simulated): the true vehicle position lies at crop pixel c + (-d_y, d_x) / res.

With ``label_frame="map"`` the true pose is first taken into the map's frame by the map's
recorded georeferencing error (``meta["georef_error"]``, simulated maps): the offset and the
headings are then where the map shows the vehicle, which is what the network can see. With
``"world"`` (the shipped weights' banks) each training map's own error of metres is label noise
that is constant within a world, and the network can learn it world by world.

Simulating scans is the slow part, so several pairs (different offsets) share a scan, and a
bank of pairs is generated once and cached as uint8 arrays (``PairBank``).
"""

from __future__ import annotations

import json
import logging
import time
import zipfile
import zlib
from collections.abc import Sequence
from dataclasses import asdict, dataclass
from pathlib import Path

import cv2
import numpy as np
import torch
from torch.utils.data import Dataset

from ..cache import atomic_path
from ..errors import ConfigError, DataFormatError
from ..maps.alignment import known_map_alignment
from ..radar.scan import polar_to_cartesian, rotate_north_up
from .drive import Drive

__all__ = ["PairConfig", "make_pairs", "cartesian_radar", "shift_image", "PairBank", "PairDataset"]

log = logging.getLogger(__name__)

LABEL_FRAMES = ("world", "map")


@dataclass(frozen=True)
class PairConfig:
    """Image geometry and offset distribution of training pairs (metres, radians)."""

    size: int = 128
    resolution: float = 1.3
    max_offset_m: float = 21.66
    max_heading_offset: float = float(np.pi / 8)
    pairs_per_scan: int = 3
    motion_compensation: bool = True
    label_frame: str = "world"  # "world" or "map" (see the module docstring)
    map_kind: str = "imagery"  # the map the crops come from: "imagery" or "osm" (rslpf.data.maps.MAP_CHOICES)

    def __post_init__(self) -> None:
        if self.label_frame not in LABEL_FRAMES:
            raise ConfigError(f"PairConfig: label_frame must be one of {LABEL_FRAMES}, got {self.label_frame!r}")
        if self.map_kind not in ("imagery", "osm"):
            raise ConfigError(f"PairConfig: map_kind must be 'imagery' or 'osm', got {self.map_kind!r}")


def cartesian_radar(drive: Drive, frame: int, size: int, resolution: float, motion: bool = True) -> np.ndarray:
    """Frame ``frame``'s radar as an (N, N) forward-up Cartesian image, motion-compensated with
    the drive's odometry when ``motion`` and odometry are available."""
    scan = drive.scan(frame)
    velocity = None
    if motion and len(drive) > 1:
        from ..radar.motion import velocity_from_odometry

        j = frame if frame > 0 else 1
        dt = (drive.timestamps[j] - drive.timestamps[j - 1]) * 1e-6
        velocity = velocity_from_odometry(drive.odometry[j], dt)
        if not np.all(np.isfinite(velocity)):
            velocity = None
    return polar_to_cartesian(scan, size, resolution, velocity=velocity).image


def shift_image(image: np.ndarray, offset_m: np.ndarray, resolution: float) -> np.ndarray:
    """Translate a north-up image (N, N) so that its centre content moves by ``offset_m``
    (east, north) metres: columns by +d_x / res, rows by -d_y / res; zero-filled."""
    m = np.array([[1.0, 0.0, offset_m[0] / resolution], [0.0, 1.0, -offset_m[1] / resolution]])
    return cv2.warpAffine(
        image,
        m,
        (image.shape[1], image.shape[0]),
        flags=cv2.INTER_LINEAR,
        borderMode=cv2.BORDER_CONSTANT,
        borderValue=0.0,
    )


def make_pairs(drive: Drive, frame: int, rng: np.random.Generator, config: PairConfig) -> list[dict]:
    """``config.pairs_per_scan`` pairs for one frame (one simulated scan, several priors)."""
    if drive.satellite is None:
        raise DataFormatError(f"{drive.name}: training pairs need a map")
    if drive.satellite.kind != config.map_kind:
        raise ConfigError(
            f"{drive.name}: its map is {drive.satellite.kind}, the pair config asks for {config.map_kind}"
        )
    pose = drive.poses[frame]
    if config.label_frame == "map":
        alignment = known_map_alignment(drive.satellite)
        if alignment is not None:
            pose = alignment.to_map(pose)
    radar = cartesian_radar(drive, frame, config.size, config.resolution, config.motion_compensation)
    rotated = rotate_north_up(radar, float(pose[2]))
    out = []
    for _ in range(config.pairs_per_scan):
        d = rng.uniform(-config.max_offset_m, config.max_offset_m, size=2)
        delta0 = rng.uniform(-config.max_heading_offset, config.max_heading_offset)
        crop = drive.satellite.crop(pose[:2] - d, config.size, config.resolution, allow_partial=True)
        out.append(
            dict(
                radar=radar,
                satellite=crop.image,
                prior_heading=float(pose[2] + delta0),
                true_heading=float(pose[2]),
                offset=d.astype(np.float32),
                target_rotated=rotated,
                target_shifted=shift_image(rotated, d, config.resolution),
            )
        )
    return out


def _to_u8(a: np.ndarray) -> np.ndarray:
    return np.clip(np.round(a * 255.0), 0, 255).astype(np.uint8)


BANK_ARRAYS = ("radar", "satellite", "prior_heading", "true_heading", "offset")
#: What numpy and zipfile raise on a file that is not a complete .npz.
_UNREADABLE_NPZ = (OSError, ValueError, EOFError, zipfile.BadZipFile, zlib.error, KeyError)


def _read_bank(path: Path) -> tuple[dict[str, np.ndarray], dict]:
    """The arrays and metadata of a bank file, checked: every array of ``BANK_ARRAYS`` with one
    row per pair (at least one), and JSON metadata."""
    try:
        z = np.load(path, allow_pickle=False)
        if not isinstance(z, np.lib.npyio.NpzFile):
            raise DataFormatError(f"{path}: a single .npy array, not a pair bank (.npz)")
        with z:
            arrays = {k: z[k] for k in z.files if k != "meta"}
            meta_text = str(z["meta"]) if "meta" in z.files else None
    except _UNREADABLE_NPZ as exc:
        reason = str(exc).splitlines()[0][:120] if str(exc) else type(exc).__name__
        if "pickled" in reason:  # numpy's guess for a file with no .npz/.npy header (never load that)
            reason = "no .npz (zip) or .npy header"
        raise DataFormatError(f"{path}: not a readable pair bank (.npz): {reason}") from exc
    missing = [k for k in BANK_ARRAYS if k not in arrays] + (["meta"] if meta_text is None else [])
    if missing:
        raise DataFormatError(f"{path}: not a pair bank: no {', '.join(missing)} (build it with rslpf.data.bank)")
    try:
        meta = json.loads(meta_text)
    except json.JSONDecodeError as exc:
        raise DataFormatError(f"{path}: pair bank metadata is not valid JSON ({exc})") from exc
    rows = {k: arrays[k].shape[0] if arrays[k].ndim else 0 for k in BANK_ARRAYS}
    if len(set(rows.values())) != 1 or rows["offset"] == 0:
        raise DataFormatError(f"{path}: pair bank arrays disagree or are empty (rows {rows})")
    if not isinstance(meta, dict):
        raise DataFormatError(f"{path}: pair bank metadata is not a JSON object")
    return arrays, meta


class PairBank:
    """A cached bank of training pairs: uint8 images plus float offsets and headings.

    Only the radar image, the crop, the headings and the offset are stored; the targets are
    derived when read (rotation and shift are exact functions of them).
    """

    def __init__(self, path: str | Path) -> None:
        """Read a bank file; DataFormatError (one line naming the file) when it is missing, not
        an .npz, truncated or corrupt, or lacks the arrays and metadata of a pair bank."""
        self.path = Path(path)
        if self.path.is_dir():
            raise DataFormatError(f"{self.path}: a folder, not a pair bank file (.npz)")
        if not self.path.is_file():
            raise DataFormatError(f"{self.path}: no pair bank here (build it with python -m rslpf.data.bank)")
        self.arrays, self.meta = _read_bank(self.path)
        try:
            self.config = PairConfig(**self.meta["config"])
        except (KeyError, TypeError) as exc:
            raise DataFormatError(f"{self.path}: pair bank metadata has no valid pair config ({exc})") from exc

    def __len__(self) -> int:
        return int(self.arrays["offset"].shape[0])

    @staticmethod
    def open(paths: str | Path | Sequence[str | Path]) -> PairBank:
        """One bank file, or several of the same pair geometry merged in memory (their
        drives and samples listed together; ``path`` is the first file's)."""
        if isinstance(paths, (str, Path)):
            return PairBank(paths)
        banks = [PairBank(p) for p in paths]
        if not banks:
            raise DataFormatError("PairBank.open: no bank given")
        if len(banks) == 1:
            return banks[0]
        for b in banks[1:]:
            if b.config != banks[0].config:
                raise DataFormatError(f"{b.path}: pair config {b.config} differs from {banks[0].path}'s")
        merged = object.__new__(PairBank)
        merged.path, merged.config = banks[0].path, banks[0].config
        merged.arrays = {k: np.concatenate([b.arrays[k] for b in banks]) for k in banks[0].arrays}
        merged.meta = dict(
            banks[0].meta,
            files=[str(b.path) for b in banks],
            seed=[b.meta.get("seed") for b in banks],
            drives=[d for b in banks for d in b.meta.get("drives", [])],
            samples=sum(len(b) for b in banks),
        )
        return merged

    @staticmethod
    def build(
        drives: list[Drive],
        frames_per_drive: int,
        path: str | Path,
        config: PairConfig,
        seed: int,
        progress: bool = True,
    ) -> PairBank:
        """Generate pairs from ``frames_per_drive`` evenly spaced frames of each drive and write
        them atomically to ``path`` (.npz). Logs samples per second."""
        from tqdm import tqdm

        rng = np.random.default_rng(seed)
        cols: dict[str, list] = {k: [] for k in ("radar", "satellite", "prior_heading", "true_heading", "offset")}
        jobs = []
        for drive in drives:
            step = max(1, len(drive) // frames_per_drive)
            jobs += [(drive, f) for f in range(0, len(drive), step)[:frames_per_drive]]
        t0 = time.perf_counter()
        for drive, f in tqdm(jobs, desc="pairs", unit="scan", disable=not progress):
            for p in make_pairs(drive, f, rng, config):
                cols["radar"].append(_to_u8(p["radar"]))
                cols["satellite"].append(_to_u8(p["satellite"]))
                for k in ("prior_heading", "true_heading", "offset"):
                    cols[k].append(p[k])
        seconds = time.perf_counter() - t0
        arrays = {k: np.stack(v) for k, v in cols.items()}
        n = len(arrays["offset"])
        meta = dict(
            config=asdict(config),
            seed=seed,
            drives=[d.name for d in drives],
            drive_meta=[{k: v for k, v in d.meta.items() if isinstance(v, (int, float, str))} for d in drives],
            map_channels=list(drives[0].satellite.channel_names) if drives and drives[0].satellite is not None else [],
            frames_per_drive=frames_per_drive,
            samples=n,
            seconds=seconds,
            samples_per_second=n / max(seconds, 1e-9),
        )
        path = Path(path)
        with atomic_path(path) as tmp:
            np.savez(tmp, meta=np.array(json.dumps(meta)), **arrays)
        log.info("pair bank %s: %d samples, %.2f samples/s generating", path, n, meta["samples_per_second"])
        return PairBank(path)


class PairDataset(Dataset):
    """Torch view of a PairBank: float32 tensors in [0, 1] with the derived targets.

    Items: ``radar`` (1, N, N), ``satellite`` (C, N, N), ``prior_heading`` (), ``true_heading``
    (), ``offset`` (2,) m, ``target_rotated`` (1, N, N), ``target_shifted`` (1, N, N).
    """

    def __init__(self, bank: PairBank, indices: np.ndarray | None = None) -> None:
        self.bank = bank
        self.indices = np.arange(len(bank)) if indices is None else np.asarray(indices)

    def __len__(self) -> int:
        return int(self.indices.shape[0])

    def __getitem__(self, k: int) -> dict[str, torch.Tensor]:
        i = int(self.indices[k])
        a, res = self.bank.arrays, self.bank.config.resolution
        radar = a["radar"][i].astype(np.float32) / 255.0
        rotated = rotate_north_up(radar, float(a["true_heading"][i]))
        shifted = shift_image(rotated, a["offset"][i], res)
        return dict(
            radar=torch.from_numpy(radar)[None],
            satellite=torch.from_numpy(a["satellite"][i].astype(np.float32) / 255.0),
            prior_heading=torch.tensor(float(a["prior_heading"][i])),
            true_heading=torch.tensor(float(a["true_heading"][i])),
            offset=torch.from_numpy(a["offset"][i].astype(np.float32)),
            target_rotated=torch.from_numpy(rotated)[None],
            target_shifted=torch.from_numpy(shifted)[None],
        )
