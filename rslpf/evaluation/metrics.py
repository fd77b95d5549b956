"""Localisation errors as every rslpf table and JSON reports them (``docs/design.md``, "Errors").

With p the estimate and g the truth: (e_x, e_y) = R(theta_g)^T (p_xy - g_xy) in the true
vehicle frame (longitudinal, lateral), e_theta = wrap(p_theta - g_theta); tables give means
of absolute values (as the paper's Table I) and medians; e_xy = |p_xy - g_xy|.
"""

from __future__ import annotations

import numpy as np

from ..geometry import as_poses, vehicle_frame_errors

__all__ = ["pose_errors", "summarise", "ratio_under_threshold", "METRIC_KEYS"]

METRIC_KEYS = (
    "e_x_mean",
    "e_y_mean",
    "e_theta_mean_deg",
    "e_x_median",
    "e_y_median",
    "e_theta_median_deg",
    "e_xy_mean",
    "e_xy_median",
    "e_xy_max",
    "within_2m",
    "within_5m",
)


def pose_errors(estimate: np.ndarray, truth: np.ndarray) -> np.ndarray:
    """(F, 4) errors (e_x, e_y, e_theta, e_xy): metres, metres, radians, metres.

    A NaN heading in ``estimate`` (e.g. GNSS without a course yet) gives a NaN e_theta.
    """
    est, gt = as_poses(estimate, "estimate"), as_poses(truth, "truth")
    e = vehicle_frame_errors(est, gt)
    exy = np.hypot(est[..., 0] - gt[..., 0], est[..., 1] - gt[..., 1])
    return np.concatenate([e, exy[..., None]], -1)


def _stat(fn, a: np.ndarray) -> float | None:
    a = a[np.isfinite(a)]
    return float(fn(a)) if a.size else None


def summarise(estimate: np.ndarray, truth: np.ndarray, valid: np.ndarray | None = None) -> dict:
    """The table's figures for a trajectory: the METRIC_KEYS plus ``frames``.

    ``valid`` (F,) masks frames to score (e.g. frames an estimator produced). Frames whose
    estimate is NaN in x or y count as missing (``frames_missing``); heading statistics are
    None when no heading was estimated.
    """
    err = pose_errors(estimate, truth)
    mask = np.ones(err.shape[0], bool) if valid is None else np.asarray(valid, bool)
    have = mask & np.isfinite(err[:, 0]) & np.isfinite(err[:, 1])
    e = err[have]
    ax, ay, at, exy = np.abs(e[:, 0]), np.abs(e[:, 1]), np.degrees(np.abs(e[:, 2])), e[:, 3]
    out = {
        "e_x_mean": _stat(np.mean, ax),
        "e_y_mean": _stat(np.mean, ay),
        "e_theta_mean_deg": _stat(np.mean, at),
        "e_x_median": _stat(np.median, ax),
        "e_y_median": _stat(np.median, ay),
        "e_theta_median_deg": _stat(np.median, at),
        "e_xy_mean": _stat(np.mean, exy),
        "e_xy_median": _stat(np.median, exy),
        "e_xy_max": _stat(np.max, exy),
        "within_2m": float(np.mean(exy <= 2.0)) if exy.size else None,
        "within_5m": float(np.mean(exy <= 5.0)) if exy.size else None,
        "frames": int(have.sum()),
        "frames_missing": int((mask & ~have).sum()),
    }
    return out


def ratio_under_threshold(
    estimate: np.ndarray, truth: np.ndarray, thresholds_m: np.ndarray, max_heading_deg: float = 5.0
) -> np.ndarray:
    """Share of frames with |e_x| and |e_y| under each threshold and |e_theta| under
    ``max_heading_deg`` (the paper's Figure 5). Frames without an estimate count as failures."""
    err = pose_errors(estimate, truth)
    ok_theta = np.where(np.isfinite(err[:, 2]), np.degrees(np.abs(err[:, 2])) < max_heading_deg, False)
    worst = np.maximum(np.abs(err[:, 0]), np.abs(err[:, 1]))
    worst = np.where(np.isfinite(worst), worst, np.inf)
    t = np.asarray(thresholds_m, dtype=np.float64)
    return ((worst[None, :] < t[:, None]) & ok_theta[None, :]).mean(1)


def format_table(rows: dict[str, dict]) -> str:
    """A text table of mean and median errors per method (the product, not debug output)."""

    def f(v, w=7):
        return f"{'-':>{w}}" if v is None else f"{v:{w}.2f}"

    head = f"{'method':<22}{'e_th mean':>10}{'e_x mean':>9}{'e_y mean':>9}{'e_th med':>9}{'e_x med':>8}"
    head += f"{'e_y med':>8}{'e_xy mean':>10}{'e_xy med':>9}{'e_xy max':>9}{'<2m':>6}{'<5m':>6}"
    lines = [head, "-" * len(head)]
    for name, m in rows.items():
        line = f"{name:<22}{f(m['e_theta_mean_deg'], 10)}{f(m['e_x_mean'], 9)}{f(m['e_y_mean'], 9)}"
        line += f"{f(m['e_theta_median_deg'], 9)}{f(m['e_x_median'], 8)}{f(m['e_y_median'], 8)}"
        line += f"{f(m['e_xy_mean'], 10)}{f(m['e_xy_median'], 9)}{f(m['e_xy_max'], 9)}"
        line += f"{f(m['within_2m'], 6)}{f(m['within_5m'], 6)}"
        lines.append(line)
    return "\n".join(lines)
