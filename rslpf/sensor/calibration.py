"""The sensor model's calibration: temperatures that make its likelihood honest.

The network's surface and rotation probabilities are sharpened or broadened as p ** (1 / T);
T_xy and T_theta minimise the negative log-likelihood of the true offset and heading on a
validation bank (worlds never used for training or testing), so that a 95% region holds the
truth about 95% of the time. A checkpoint stores one calibration per heading mode.
"""

from __future__ import annotations

import logging
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np
import torch
from scipy.optimize import minimize_scalar

from ..data.pairs import PairBank, PairDataset
from ..net.rescore import HeadingMode

if TYPE_CHECKING:
    from .model import SensorModel

__all__ = [
    "Calibration",
    "default_heading_mode",
    "stored_calibration",
    "collect",
    "fit_temperature",
    "coverage",
    "argmax_errors",
    "calibrate",
]

log = logging.getLogger(__name__)


@dataclass(frozen=True)
class Calibration:
    """Temperatures applied to the network's log-probabilities: p ~ p_net ** (1 / T).
    T > 1 broadens an over-confident surface. ``floor`` is the uniform mixture weight."""

    temperature_xy: float = 1.0
    temperature_theta: float = 1.0
    floor: float = 0.02


def default_heading_mode(meta: dict) -> HeadingMode:
    """The heading mode a checkpoint was exported with: ``meta["heading_mode"]``, else the
    legacy ``heading_candidates`` count, else the paper's argmax."""
    return HeadingMode.parse(meta.get("heading_mode", meta.get("heading_candidates", 0)))


def stored_calibration(meta: dict, heading_mode: HeadingMode | str | int) -> Calibration:
    """The calibration a checkpoint's metadata holds for a heading mode: ``calibrations[key]``
    (or the legacy key str(k)), else the single legacy ``calibration`` (fitted for the default
    mode), else none."""
    mode = HeadingMode.parse(heading_mode)
    by_mode = meta.get("calibrations") or {}
    cal = by_mode.get(mode.key) or (by_mode.get(str(mode.candidates)) if not mode.volume else None)
    if cal is None:
        cal = meta.get("calibration") or {}
        if by_mode or (cal and mode != default_heading_mode(meta)):
            log.warning(
                "checkpoint has no calibration for heading mode %s; using %s",
                mode.key,
                "the stored one" if cal else "none",
            )
    return Calibration(**{k: float(v) for k, v in cal.items() if k in Calibration.__dataclass_fields__})


@torch.inference_mode()
def collect(sensor: SensorModel, bank: PairBank, max_samples: int = 400, batch_size: int = 8) -> dict:
    """Surfaces (M, S, S) (rows north), heading log-probs (M, K), grids and the truths."""
    ds = PairDataset(bank)
    n = min(max_samples, len(ds))
    surf, lalpha, d_true, h_true, deltas = [], [], [], [], []
    for start in range(0, n, batch_size):
        items = [ds[i] for i in range(start, min(start + batch_size, n))]
        radar = np.stack([it["radar"][0].numpy() for it in items])
        sat = np.stack([it["satellite"].numpy() for it in items])
        prior_h = np.array([float(it["prior_heading"]) for it in items])
        out = sensor.forward(radar, sat, prior_h)
        surf.append(out.surface.cpu().double().numpy()[:, ::-1, :])
        lalpha.append(np.log(np.maximum(out.alpha.cpu().double().numpy(), 1e-300)))
        deltas.append(out.deltas.cpu().double().numpy())
        d_true += [it["offset"].numpy() for it in items]
        h_true += [float(it["true_heading"]) - p for it, p in zip(items, prior_h, strict=True)]
    return dict(
        surface=np.concatenate(surf),
        log_alpha=np.concatenate(lalpha),
        deltas=np.concatenate(deltas),
        grid_x=out.offsets_east.cpu().double().numpy(),
        grid_y=out.offsets_north.cpu().double().numpy()[::-1].copy(),
        offset=np.array(d_true),
        delta=np.angle(np.exp(1j * np.array(h_true))),
    )


def _log_softmax(x: np.ndarray, axis: tuple[int, ...]) -> np.ndarray:
    m = x.max(axis=axis, keepdims=True)
    return x - m - np.log(np.exp(x - m).sum(axis=axis, keepdims=True))


def _true_cells(data: dict) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    gx, gy = data["grid_x"], data["grid_y"]
    j = np.clip(np.round((data["offset"][:, 0] - gx[0]) / (gx[1] - gx[0])).astype(int), 0, gx.size - 1)
    i = np.clip(np.round((data["offset"][:, 1] - gy[0]) / (gy[1] - gy[0])).astype(int), 0, gy.size - 1)
    k = np.argmin(np.abs(data["deltas"] - data["delta"][:, None]), axis=1)
    return i, j, k


def fit_temperature(scores: np.ndarray, truth_index: tuple[np.ndarray, ...], axes: tuple[int, ...]) -> float:
    """T minimising the mean NLL of the true cells under softmax(scores / T)."""
    idx = (np.arange(scores.shape[0]), *truth_index)

    def nll(log_t: float) -> float:
        return float(-_log_softmax(scores / np.exp(log_t), axes)[idx].mean())

    res = minimize_scalar(nll, bounds=(np.log(0.05), np.log(50.0)), method="bounded")
    return float(np.exp(res.x))


def coverage(scores: np.ndarray, truth_index: tuple[np.ndarray, ...], axes: tuple[int, ...], t: float) -> dict:
    """Share of samples whose true cell lies in the 68% / 95% highest-density region."""
    lp = _log_softmax(scores / t, axes)
    p = np.exp(lp).reshape(lp.shape[0], -1)
    true_p = np.exp(lp[(np.arange(lp.shape[0]), *truth_index)])
    mass_above = np.where(p > true_p[:, None], p, 0.0).sum(1)  # mass of cells denser than the truth
    return {"in_68": float(np.mean(mass_above < 0.68)), "in_95": float(np.mean(mass_above < 0.95))}


def argmax_errors(data: dict) -> dict:
    """Errors of the argmax estimates on collected data: heading (deg) and offset (m)."""
    b = np.arange(data["offset"].shape[0])
    est_delta = data["deltas"][b, data["log_alpha"].argmax(1)]
    e_theta = np.rad2deg(np.abs(np.angle(np.exp(1j * (est_delta - data["delta"])))))
    flat = data["surface"].reshape(b.size, -1).argmax(1)
    i, j = np.unravel_index(flat, data["surface"].shape[1:])
    est = np.stack([data["grid_x"][j], data["grid_y"][i]], 1)
    e_xy = np.linalg.norm(est - data["offset"], axis=1)
    return {
        "e_theta_mean_deg": float(e_theta.mean()),
        "e_theta_median_deg": float(np.median(e_theta)),
        "e_xy_mean": float(e_xy.mean()),
        "e_xy_median": float(np.median(e_xy)),
    }


def calibrate(sensor: SensorModel, bank: PairBank, max_samples: int = 400) -> tuple[Calibration, dict]:
    """Fitted calibration and a report of NLL-optimal temperatures, coverages and the argmax
    errors, for the sensor's heading mode (``sensor.heading_mode``)."""
    data = collect(sensor, bank, max_samples)
    i, j, k = _true_cells(data)
    t_xy = fit_temperature(data["surface"], (i, j), (1, 2))
    t_th = fit_temperature(data["log_alpha"], (k,), (1,))
    report = {
        "samples": int(data["offset"].shape[0]),
        "heading_mode": sensor.heading_mode.key,
        **argmax_errors(data),
        "temperature_xy": t_xy,
        "temperature_theta": t_th,
        "xy_before": coverage(data["surface"], (i, j), (1, 2), 1.0),
        "xy_after": coverage(data["surface"], (i, j), (1, 2), t_xy),
        "theta_before": coverage(data["log_alpha"], (k,), (1,), 1.0),
        "theta_after": coverage(data["log_alpha"], (k,), (1,), t_th),
    }
    return Calibration(t_xy, t_th, sensor.calibration.floor), report
