"""SensorModel: RSL-Net as a sensor model for any estimator (``docs/design.md``, the sensor
model contract).

``SensorModel.pretrained().measure(radar, satellite_map, prior_pose)`` crops the map north-up
around the prior position, runs RSL-Net with the heading grid centred on the prior heading,
and returns a :class:`~rslpf.sensor.measurement.Measurement`: rotation probabilities and the
correlation surface as log-densities (per radian, per m^2) with calibrated temperatures.
"""

from __future__ import annotations

import logging
import time
from collections.abc import Sequence
from pathlib import Path

import numpy as np
import torch

from ..errors import ConfigError, ShapeError
from ..geometry import image_centre
from ..maps.raster import MapRaster
from ..net.checkpoint import load_model
from ..net.rescore import HeadingMode
from ..net.rslnet import RSLNet, RSLNetOutput
from ..radar.scan import CartesianImage, RadarScan, polar_to_cartesian, without_near_returns
from .calibration import Calibration, default_heading_mode, stored_calibration
from .inputs import as_prior, as_priors, as_velocity, check_batch, check_map
from .measurement import Measurement

__all__ = [
    "SensorModel",
    "Measurement",
    "DEFAULT_WEIGHTS",
    "Calibration",
    "HeadingMode",
    "stored_calibration",
    "default_heading_mode",
]

log = logging.getLogger(__name__)

WEIGHTS_DIR = Path(__file__).resolve().parent.parent / "weights"
DEFAULT_WEIGHTS = WEIGHTS_DIR / "rslnet_cpu.pt"
#: The shipped weights for each kind of map (``MapRaster.kind``).
WEIGHTS_FOR_MAP = {"imagery": DEFAULT_WEIGHTS, "osm": WEIGHTS_DIR / "rslnet_cpu_osm.pt"}


class SensorModel:
    """RSL-Net as a likelihood. Construct with a loaded model, or ``SensorModel.pretrained()``."""

    def __init__(
        self,
        model: RSLNet,
        calibration: Calibration | None = None,
        meta: dict | None = None,
        channels_last: bool = False,
        heading_mode: HeadingMode | str = "argmax",
        min_range_m: float = 0.0,
    ) -> None:
        """``channels_last`` switches the model (in place) and its inputs to the channels-last
        memory format: on a 2-core x86-64 CPU 1.14x faster in benchmarks/speed.py (1.07x for
        ``forward`` on the shipped weights), surfaces equal to 1e-4. ``heading_mode``
        (``rslpf.net.rescore.HeadingMode`` or its key) picks how the heading is chosen:
        ``argmax`` is the paper's argmax of alpha, ``top3`` re-scores h's 3 best headings by the
        correlation, ``top3+volume`` also searches every heading in the embedding volume, and
        ``orient+volume6`` (the shipped weights' default) takes the edge orientations' best heading
        instead of h's and searches the volume within 6 degrees of it. ``min_range_m`` (m) blanks
        the radar's returns nearer than that before the network (0, the default: none; e.g. the
        vehicle's own returns, or a probe of what near-field clutter does)."""
        try:
            self.min_range_m = float(min_range_m)
        except (TypeError, ValueError):
            self.min_range_m = float("nan")
        if not (np.isfinite(self.min_range_m) and self.min_range_m >= 0.0):
            raise ConfigError(f"SensorModel: min_range_m must be a finite number >= 0, got {min_range_m!r}")
        self._near_mask: np.ndarray | None = None  # (N, N) bool: Cartesian pixels nearer than min_range_m
        self.heading_mode = HeadingMode.parse(heading_mode)
        self.model = model.eval()
        self.channels_last = channels_last
        if channels_last:
            self.model.to(memory_format=torch.channels_last)
        self.config = model.config
        self.calibration = calibration or Calibration()
        self.meta = dict(meta or {})

    @property
    def device(self) -> torch.device:
        return next(self.model.parameters()).device

    @staticmethod
    def pretrained(
        path: str | Path | None = None,
        device: str | torch.device = "cpu",
        channels_last: bool | None = None,
        heading_mode: HeadingMode | str | None = None,
        map_kind: str | MapRaster | None = None,
        min_range_m: float = 0.0,
    ) -> SensorModel:
        """Load the shipped weights for a kind of map, or a given checkpoint, with its
        calibration for the chosen heading mode. ``map_kind`` ("imagery", "osm", or a map whose
        kind it takes) picks the shipped weights: ``rslpf/weights/rslnet_cpu.pt`` for imagery
        (the default), ``rslnet_cpu_osm.pt`` for OpenStreetMap rasters. ``heading_mode``
        defaults to the one the checkpoint was exported with (argmax where it names none);
        ``channels_last`` to on for CPU."""
        kind = map_kind.kind if isinstance(map_kind, MapRaster) else (map_kind or "imagery")
        if path is None:
            if kind not in WEIGHTS_FOR_MAP:
                raise ConfigError(f"SensorModel.pretrained: no shipped weights for maps of kind {kind!r}")
            path = WEIGHTS_FOR_MAP[kind]
            if not path.is_file():
                raise ConfigError(
                    f"SensorModel.pretrained: no shipped weights for {kind} maps ({path.name} is missing)"
                )
        model, data = load_model(path, device=device)
        meta = data.get("meta") or {}
        mode = default_heading_mode(meta) if heading_mode is None else HeadingMode.parse(heading_mode)
        calibration = stored_calibration(meta, mode)
        if channels_last is None:
            channels_last = torch.device(device).type == "cpu"
        return SensorModel(model, calibration, meta, channels_last, mode, min_range_m)

    # -- inputs -----------------------------------------------------------------------------
    def radar_image(self, radar: RadarScan | CartesianImage, velocity: np.ndarray | None = None) -> np.ndarray:
        """The network's radar input (N, N): a polar scan is motion-compensated (when the body
        velocity (vx, vy, omega) is given) and converted; a Cartesian image must already have
        the network's size and resolution (no silent resizing)."""
        n, res = self.config.image_size, self.config.resolution
        velocity = as_velocity(velocity)
        if isinstance(radar, RadarScan):
            ok = velocity is not None and np.all(np.isfinite(velocity))
            radar = without_near_returns(radar, self.min_range_m)
            return polar_to_cartesian(radar, n, res, velocity=velocity if ok else None).image
        if isinstance(radar, CartesianImage):
            if radar.size != n or abs(radar.resolution - res) > 1e-6 * res:
                raise ShapeError(
                    f"SensorModel ({self.config.name}): radar image is {radar.size} px at "
                    f"{radar.resolution:.4g} m/px, the network needs {n} px at {res:.4g} m/px"
                )
            img = np.asarray(radar.image, np.float32)
            if not np.all(np.isfinite(img)):
                raise ShapeError("SensorModel: radar image contains NaN or inf")
            if self.min_range_m > 0.0:
                if self._near_mask is None:
                    rows, cols = np.ogrid[:n, :n]
                    self._near_mask = np.hypot(rows - image_centre(n), cols - image_centre(n)) * res < self.min_range_m
                img = np.where(self._near_mask, np.float32(0.0), img)
            return img
        raise ShapeError(f"SensorModel: radar must be a RadarScan or CartesianImage, got {type(radar).__name__}")

    def check_map_kind(self, map_: MapRaster) -> None:
        """ConfigError (one line) when the weights do not take this map: another kind (imagery
        weights on an OSM raster), or other channels."""
        cfg = self.config
        kind = getattr(map_, "kind", None)
        if kind != cfg.map_kind:
            raise ConfigError(
                f"{getattr(map_, 'source', map_)}: a map of kind {kind!r}, but the weights ({cfg.name}) take "
                f"{cfg.map_kind} maps; use SensorModel.pretrained(map_kind={kind!r}) or weights trained on {kind}"
            )
        names = tuple(getattr(map_, "channel_names", ()))
        if cfg.map_channels and names != tuple(cfg.map_channels):
            raise ConfigError(
                f"{map_.source}: channels {names}, but the weights ({cfg.name}) take {tuple(cfg.map_channels)}"
            )

    def satellite_crop(self, satellite_map: MapRaster, prior_xy: np.ndarray) -> np.ndarray:
        """The north-up crop (C, N, N) of the map at the prior position; single-band imagery is
        replicated to the network's channels. Raises ConfigError for a map the weights do not
        take (``check_map_kind``), OutsideMapError when the crop leaves the map."""
        self.check_map_kind(satellite_map)
        crop = satellite_map.crop(prior_xy, self.config.image_size, self.config.resolution).image
        c = self.config.satellite_channels
        if crop.shape[0] == 1 and c > 1:
            crop = np.repeat(crop, c, axis=0)
        if crop.shape[0] != c:
            raise ShapeError(f"{satellite_map.source}: {crop.shape[0]} bands, the network needs {c}")
        return crop

    # -- measuring --------------------------------------------------------------------------
    @torch.inference_mode()
    def forward(self, radar_images: np.ndarray, crops: np.ndarray, prior_headings: np.ndarray) -> RSLNetOutput:
        """Run the network on stacked inputs (B, N, N), (B, C, N, N), (B,) (radians)."""
        dev = self.device
        fmt = torch.channels_last if self.channels_last else torch.contiguous_format
        r = torch.from_numpy(np.ascontiguousarray(radar_images, np.float32))[:, None].to(dev, memory_format=fmt)
        s = torch.from_numpy(np.ascontiguousarray(crops, np.float32)).to(dev, memory_format=fmt)
        h = torch.as_tensor(np.asarray(prior_headings, np.float32), device=dev)
        return self.model(r, s, h, heading_mode=self.heading_mode)

    def measurements_from_output(self, out: RSLNetOutput, prior_poses: np.ndarray, extras: dict) -> list[Measurement]:
        """Convert a batched network output into Measurements (rows flipped to run north)."""
        cal = self.calibration
        grid_x = out.offsets_east.detach().cpu().double().numpy()
        grid_y = out.offsets_north.detach().cpu().double().numpy()[::-1].copy()
        surf = out.surface.detach().cpu().double().numpy()[:, ::-1, :]
        alpha = out.alpha.detach().cpu().double().numpy()
        deltas = out.deltas.detach().cpu().double().numpy()
        res = []
        for b, prior in enumerate(np.asarray(prior_poses, np.float64)):
            m = Measurement.from_scores(
                prior,
                grid_x,
                grid_y,
                surf[b],
                prior[2] + deltas[b],
                np.log(np.maximum(alpha[b], 1e-300)),
                cal.temperature_xy,
                cal.temperature_theta,
                cal.floor,
                extras={**extras, "offset_soft_net": out.offset_soft[b].detach().cpu().numpy()},
            )
            res.append(m)
        return res

    def measure(
        self,
        radar: RadarScan | CartesianImage,
        satellite_map: MapRaster,
        prior_pose: np.ndarray,
        velocity: np.ndarray | None = None,
    ) -> Measurement:
        """Localise one frame against the map around ``prior_pose`` (x0, y0, theta0; m, m, rad,
        world frame); ``velocity`` (vx, vy, omega) in the vehicle frame, or None. Bad arguments
        are one ShapeError naming the argument (``rslpf.sensor.inputs``)."""
        prior = as_prior(prior_pose)
        velocity = as_velocity(velocity)
        return self.measure_batch([radar], satellite_map, prior[None], None if velocity is None else [velocity])[0]

    def measure_batch(
        self,
        radars: Sequence[RadarScan | CartesianImage],
        satellite_map: MapRaster,
        prior_poses: np.ndarray,
        velocities: Sequence[np.ndarray | None] | None = None,
    ) -> list[Measurement]:
        """Batched ``measure`` over frames sharing one map; prior_poses (B, 3), velocities None
        or B entries (each (3,) or None)."""
        batch = check_batch(radars, velocities)
        check_map(satellite_map)
        prior = as_priors(prior_poses, batch)
        vels = [None] * batch if velocities is None else list(velocities)
        t0 = time.perf_counter()
        images = np.stack([self.radar_image(r, v) for r, v in zip(radars, vels, strict=True)])
        crops = np.stack([self.satellite_crop(satellite_map, p[:2]) for p in prior])
        t1 = time.perf_counter()
        out = self.forward(images, crops, prior[:, 2])
        t2 = time.perf_counter()
        extras = {"ms_inputs": 1e3 * (t1 - t0) / len(prior), "ms_network": 1e3 * (t2 - t1) / len(prior)}
        return self.measurements_from_output(out, prior, extras)
