"""Figures: network stages (the paper's Figure 1), drive maps, error plots. Matplotlib with the
non-interactive Agg backend; every function writes a PNG and returns its path."""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from ..maps.satellite import SatelliteMap  # noqa: E402

__all__ = [
    "stage_figure",
    "trajectory_figure",
    "error_figure",
    "ratio_figure",
    "histogram_figure",
    "show_image",
    "curve_styles",
]


def _save(fig, path: str | Path) -> Path:
    fig.tight_layout()
    path = Path(path)
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def curve_styles(n: int) -> list[dict]:
    """``n`` matplotlib line styles (color, ls), distinct for up to 20 curves: tab20's dark shades
    solid first, then its light ones dashed (the default cycle repeats after 10)."""
    palette = plt.get_cmap("tab20").colors
    order = [divmod(k % 20, 10) for k in range(n)]  # (light, shade)
    return [dict(color=palette[2 * shade + light], ls="--" if light else "-") for light, shade in order]


def _rgb(image: np.ndarray) -> np.ndarray:
    """(C, N, N) or (N, N) in [0, 1] to something imshow shows as the image looks."""
    img = np.asarray(image)
    if img.ndim == 3 and img.shape[0] in (1, 3):
        img = img.transpose(1, 2, 0)
    if img.ndim == 3 and img.shape[2] == 1:
        img = img[..., 0]
    return np.clip(img, 0, 1)


def show_image(ax, image: np.ndarray, title: str, cmap: str = "gray", robust: bool = False, vmax: float = 1.0) -> None:
    """imshow without axes; ``robust`` stretches to the 1st-99th percentiles (embeddings),
    otherwise [0, ``vmax``] is shown black to white."""
    img = np.asarray(image, dtype=np.float64)
    if robust:
        img = img[0] if img.ndim == 3 else img
        lo, hi = np.percentile(img, [1, 99])
        ax.imshow(np.clip((img - lo) / max(hi - lo, 1e-12), 0, 1), cmap="magma")
    else:
        ax.imshow(_rgb(img), cmap=cmap, vmin=0, vmax=vmax)
    ax.set_title(title, fontsize=8)
    ax.set_axis_off()


def stage_figure(panels: Mapping[str, np.ndarray], path: str | Path, title: str = "") -> Path:
    """One row of named images; names starting with 'e_' are shown with a robust stretch, and
    every panel whose name has 'radar' in it on one display gain (white = the 99.5th percentile
    of the first such panel), so that real and synthetic radar compare by eye."""
    n = len(panels)
    radar = [img for name, img in panels.items() if "radar" in name]
    gain = max(float(np.percentile(radar[0], 99.5)), 1e-6) if radar else 1.0
    fig, axes = plt.subplots(1, n, figsize=(2.2 * n, 2.5), squeeze=False)
    for ax, (name, img) in zip(axes[0], panels.items(), strict=True):
        show_image(ax, img, name, robust=name.startswith("e_"), vmax=gain if "radar" in name else 1.0)
    if title:
        fig.suptitle(title, fontsize=9)
    return _save(fig, path)


def _map_under(
    satellite: SatelliteMap, xy: np.ndarray, pad: float, max_pixels: int
) -> tuple[np.ndarray, tuple[float, float, float, float]]:
    """The map's pixels under the points ``xy`` (N, 2) plus ``pad`` metres (the whole map when
    there are none), every k-th so that no side exceeds ``max_pixels``; with their extent
    (x0, x1, y0, y1) in metres. A whole city map would cost the figure hundreds of MB."""
    g = satellite.georef
    rows, cols = slice(0, g.height), slice(0, g.width)
    if xy.size:
        c0 = int(np.clip(np.floor((xy[:, 0].min() - pad - g.x_left) / g.resolution), 0, g.width - 1))
        c1 = int(np.clip(np.ceil((xy[:, 0].max() + pad - g.x_left) / g.resolution), c0 + 1, g.width))
        r0 = int(np.clip(np.floor((g.y_top - xy[:, 1].max() - pad) / g.resolution), 0, g.height - 1))
        r1 = int(np.clip(np.ceil((g.y_top - xy[:, 1].min() + pad) / g.resolution), r0 + 1, g.height))
        rows, cols = slice(r0, r1), slice(c0, c1)
    step = max(1, int(np.ceil(max(rows.stop - rows.start, cols.stop - cols.start) / max_pixels)))
    img = satellite.image[rows.start : rows.stop : step, cols.start : cols.stop : step]
    x0 = g.x_left + cols.start * g.resolution
    y1 = g.y_top - rows.start * g.resolution
    extent = (x0, x0 + img.shape[1] * step * g.resolution, y1 - img.shape[0] * step * g.resolution, y1)
    return img, extent


def trajectory_figure(
    satellite: SatelliteMap | None,
    tracks: Mapping[str, np.ndarray],
    path: str | Path,
    title: str = "",
    max_pixels: int = 1600,
    points: Mapping[str, np.ndarray] | None = None,
) -> Path:
    """Tracks (name -> (F, 2 or 3) world poses) over the satellite map (the part under the
    tracks, downsampled to at most ``max_pixels`` per side); the first track is drawn thickest
    (ground truth). ``points`` (name -> (F, 2 or 3)) are drawn as unconnected dots (e.g.
    independent per-frame fixes)."""
    fig, ax = plt.subplots(figsize=(8, 8))
    allxy = np.concatenate([np.asarray(t)[:, :2] for t in tracks.values()])
    allxy = allxy[np.isfinite(allxy).all(1)]
    pad = 40.0
    if satellite is not None:
        img, extent = _map_under(satellite, allxy, pad, max_pixels)
        ax.imshow(satellite.preview(img), extent=extent, origin="upper", cmap="gray")
    styles = ["-", "--", "-.", ":", "-", "--"]
    for k, (name, t) in enumerate(tracks.items()):
        t = np.asarray(t)
        ax.plot(t[:, 0], t[:, 1], styles[k % len(styles)], lw=2.5 if k == 0 else 1.2, label=name)
    for name, p in (points or {}).items():
        p = np.asarray(p)
        ax.plot(p[:, 0], p[:, 1], ".", ms=3, alpha=0.7, label=name)
    if allxy.size:
        ax.set_xlim(allxy[:, 0].min() - pad, allxy[:, 0].max() + pad)
        ax.set_ylim(allxy[:, 1].min() - pad, allxy[:, 1].max() + pad)
    ax.set_aspect("equal")
    ax.set_xlabel("east (m)")
    ax.set_ylabel("north (m)")
    ax.legend(loc="best", fontsize=8)
    ax.set_title(title)
    return _save(fig, path)


def error_figure(times_s: np.ndarray, errors: Mapping[str, np.ndarray], path: str | Path, title: str = "") -> Path:
    """Position error e_xy (m) over time for each method."""
    fig, ax = plt.subplots(figsize=(10, 4))
    for (name, e), style in zip(errors.items(), curve_styles(len(errors)), strict=True):
        ax.plot(times_s, e, lw=1.0, label=name, **style)
    ax.set_xlabel("time (s)")
    ax.set_ylabel("position error e_xy (m)")
    ax.set_yscale("symlog", linthresh=1.0)
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8)
    ax.set_title(title)
    return _save(fig, path)


def ratio_figure(thresholds: np.ndarray, ratios: Mapping[str, np.ndarray], path: str | Path, title: str = "") -> Path:
    """Share of frames with |e_x|, |e_y| < threshold and |e_theta| < 5 deg (the paper's Fig. 5)."""
    fig, ax = plt.subplots(figsize=(7.5, 4))
    for (name, r), style in zip(ratios.items(), curve_styles(len(ratios)), strict=True):
        ax.plot(thresholds, r, lw=1.5, label=name, **style)
    ax.set_xlabel("translation threshold (m)")
    ax.set_ylabel("ratio of frames")
    ax.set_ylim(0, 1.02)
    ax.grid(alpha=0.3)
    ax.legend(fontsize=7, loc="center left", bbox_to_anchor=(1.01, 0.5))
    ax.set_title(title)
    return _save(fig, path)


def histogram_figure(
    errors: np.ndarray,
    path: str | Path,
    title: str = "",
    labels: Sequence[str] = ("e_x (m)", "e_y (m)", "e_theta (deg)"),
) -> Path:
    """Histograms of e_x, e_y, e_theta (columns of ``errors``, theta in degrees) with mean and
    standard deviation (the paper's Figure 4)."""
    fig, axes = plt.subplots(1, 3, figsize=(11, 3))
    for ax, col, label in zip(axes, np.asarray(errors).T, labels, strict=True):
        col = col[np.isfinite(col)]
        ax.hist(col, bins=30, color="tab:blue", alpha=0.8)
        if col.size:
            ax.set_title(f"{label}: mu={col.mean():.2f}, sigma={col.std():.2f}", fontsize=8)
        ax.set_xlabel(label)
    if title:
        fig.suptitle(title, fontsize=9)
    return _save(fig, path)
