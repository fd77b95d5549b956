"""Helpers of the benchmark scripts: running per-frame localisers over a drive, prediction
files that know what produced them, and Markdown tables.

A prediction file (``.npz``) holds arrays plus a ``key`` (a JSON string): everything its
numbers depend on (drive, frames, priors, weights file, method settings, and a digest of the
code that computes them: the ``rslpf`` package and this file). A cached file is reused only
when its key equals the one asked for, so a changed seed, frame set, weights file or line of
that code silently invalidates nothing: it is recomputed.
"""

from __future__ import annotations

import hashlib
import json
import logging
import os
import sys
from collections.abc import Callable, Sequence
from functools import cache
from pathlib import Path
from typing import Any

import numpy as np

import rslpf
from rslpf.baselines.canny_cv import predict_canny
from rslpf.cache import portable_path  # noqa: E402
from rslpf.data.drive import Drive
from rslpf.errors import DataFormatError
from rslpf.evaluation.matchers import network_inputs, predict_frames
from rslpf.radar.scan import RadarScan

__all__ = [
    "array_digest",
    "code_digest",
    "file_identity",
    "save_predictions",
    "load_predictions",
    "network_inputs",
    "predict_frames",
    "predict_canny",
    "predict_learned",
    "cached",
    "markdown_table",
    "json_ready",
    "LABELS",
    "PAPER_TABLE_I",
    "nth",
    "table_one",
    "drive_table",
    "results_markdown",
]

log = logging.getLogger(__name__)


def array_digest(*arrays: np.ndarray) -> str:
    """A short SHA-1 of the arrays' shapes and float64 bytes (identifies frames and priors)."""
    h = hashlib.sha1()
    for a in arrays:
        a = np.ascontiguousarray(np.asarray(a, dtype=np.float64))
        h.update(str(a.shape).encode())
        h.update(a.tobytes())
    return h.hexdigest()[:16]


@cache
def code_digest() -> str:
    """A short SHA-1 of the sources predictions come from: every ``.py`` file of the ``rslpf``
    package and this file (paths and bytes), computed once per process."""
    package = Path(rslpf.__file__).resolve().parent
    sources = [(str(p.relative_to(package)), p) for p in sorted(package.rglob("*.py"))]
    h = hashlib.sha1()
    for name, path in [*sources, ("benchmarks/common.py", Path(__file__))]:
        h.update(name.encode())
        h.update(path.read_bytes())
    return h.hexdigest()[:16]


def file_identity(path: str | Path | None) -> dict[str, Any] | None:
    """What identifies a weights file for a cache key: resolved path, size, modification time."""
    if path is None:
        return None
    p = Path(path).resolve()
    st = p.stat()
    return {"path": str(p), "bytes": int(st.st_size), "mtime_ns": int(st.st_mtime_ns)}


def json_ready(value: Any) -> Any:
    """``value`` with numpy scalars and arrays turned into plain Python (for json.dumps)."""
    if isinstance(value, dict):
        return {str(k): json_ready(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [json_ready(v) for v in value]
    if isinstance(value, np.ndarray):
        return json_ready(value.tolist())
    if isinstance(value, np.generic):
        return value.item()
    if isinstance(value, float) and not np.isfinite(value):
        return None
    return value


def _key_text(key: dict[str, Any]) -> str:
    return json.dumps(json_ready(key), sort_keys=True)


def save_predictions(path: str | Path, arrays: dict[str, np.ndarray], key: dict[str, Any]) -> Path:
    """Write ``arrays`` and ``key`` to ``path`` (.npz) atomically (a crash leaves no half file)."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(f".{path.stem}.{os.getpid()}.tmp.npz")
    try:
        np.savez(tmp, key=np.array(_key_text(key)), **{k: np.asarray(v) for k, v in arrays.items()})
        os.replace(tmp, path)
    finally:
        tmp.unlink(missing_ok=True)
    return path


def load_predictions(path: str | Path, key: dict[str, Any] | None = None) -> dict[str, np.ndarray] | None:
    """The arrays of a prediction file, or None when it is absent or was made for another
    ``key`` (then it must be recomputed). ``key=None`` accepts any key. A file that is not a
    readable npz raises DataFormatError naming it."""
    path = Path(path)
    if not path.is_file():
        return None
    try:
        with np.load(path, allow_pickle=False) as data:
            arrays = {k: data[k] for k in data.files}
    except (OSError, ValueError) as exc:
        raise DataFormatError(f"{path}: not a readable prediction file ({exc}); delete it or use --overwrite") from exc
    stored = str(arrays.pop("key", ""))
    if key is not None and stored != _key_text(key):
        log.info("%s: made for other settings; recomputing", path)
        return None
    return arrays


def predict_learned(
    drive: Drive,
    frames: np.ndarray,
    priors: np.ndarray,
    weights: str | Path,
    batch_size: int = 4,
    device: str = "cpu",
) -> dict[str, np.ndarray]:
    """A learned comparison method (rslpf.baselines.registry weights): pose = prior + its offset
    d (east, north), and its heading; inputs at the method's own net geometry."""
    import torch

    from rslpf.baselines.registry import load_baseline

    model, _ = load_baseline(weights, device=device)
    net = model.config.net

    def inputs(scan: RadarScan, frame: int, prior: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        return network_inputs(drive, frame, scan, prior[:2], net.image_size, net.resolution, net.satellite_channels)

    @torch.inference_mode()
    def run(batch: list, pri: np.ndarray) -> np.ndarray:
        radar = torch.from_numpy(np.stack([b[0] for b in batch]).astype(np.float32))[:, None].to(device)
        sat = torch.from_numpy(np.stack([b[1] for b in batch]).astype(np.float32)).to(device)
        theta0 = torch.as_tensor(pri[:, 2], dtype=torch.float32, device=device)
        pred = model.predict(radar, sat, theta0)
        off, head = pred.offset.double().cpu().numpy(), pred.heading.double().cpu().numpy()
        return np.column_stack([pri[:, 0] + off[:, 0], pri[:, 1] + off[:, 1], head])

    return predict_frames(drive, frames, priors, inputs, run, batch_size, f"{model.method} {drive.name}")


def cached(
    path: Path, key: dict[str, Any], overwrite: bool, compute: Callable[[], dict[str, np.ndarray]]
) -> tuple[dict[str, np.ndarray], bool]:
    """The predictions at ``path`` if they were made for ``key`` (and not ``overwrite``), else
    computed and saved. Returns them as read back from disk and whether the file was reused."""
    if not overwrite:
        pred = load_predictions(path, key)
        if pred is not None:
            print(f"  reusing {path}", file=sys.stderr)
            return pred, True
    save_predictions(path, compute(), key)
    return load_predictions(path, key), False


def markdown_table(header: Sequence[str], rows: Sequence[Sequence[Any]], digits: int = 2) -> str:
    """A GitHub Markdown table; floats to ``digits`` places, None as a dash, text as is."""

    def cell(v: Any) -> str:
        if v is None:
            return "-"
        if isinstance(v, (float, np.floating)):
            return "-" if not np.isfinite(v) else f"{float(v):.{digits}f}"
        return str(v)

    lines = ["| " + " | ".join(header) + " |", "|" + "|".join("---" for _ in header) + "|"]
    lines += ["| " + " | ".join(cell(v) for v in row) + " |" for row in rows]
    return "\n".join(lines)


# -- the comparison's tables ------------------------------------------------------------------
#: Row labels of Table I's methods and the fused estimates (file stem -> label).
LABELS = {
    "rslnet": "RSL-Net",
    "rslnet_argmax": "RSL-Net, paper's heading (argmax α)",
    "pix2pix": "Pix2Pix",
    "hnets": "H-Nets",
    "generator_only": "RSL-Net with g(I_S)",
    "rs_regression": "RS + regression",
    "rs_stn": "RS + STN",
    "direct_regression": "direct regression",
    "canny_cv": "Canny edges + CV",
    "prior": "prior (no localisation)",
    "gnss": "GNSS alone",
    "odometry": "odometry alone",
    "particle_filter": "particle filter",
    "smoother": "smoother",
}


def nth(k: int) -> str:
    """1 -> "frame", 5 -> "5th frame" (for sentences about every k-th frame)."""
    if k == 1:
        return "frame"
    suffix = "th" if 10 <= k % 100 <= 20 else {1: "st", 2: "nd", 3: "rd"}.get(k % 10, "th")
    return f"{k}{suffix} frame"


#: The paper's Table I (real data; mean e_theta deg, e_x m, e_y m on RobotCar, then Highway).
PAPER_TABLE_I = {
    "RSL-Net": (3.12, 2.74, 4.26, 2.66, 8.13, 5.40),
    "Pix2Pix": (6.15, 4.07, 6.25, 5.98, 8.70, 5.82),
    "H-Nets": (4.42, 11.65, 8.74, 6.64, 11.77, 9.14),
    "RSL-Net with g(I_S)": (3.12, 10.25, 10.67, 2.66, 10.33, 6.84),
    "RS + regression": (3.12, 4.10, 5.51, 2.66, 9.28, 6.67),
    "RS + STN": (3.12, 4.35, 4.87, 2.66, 8.66, 5.87),
    "direct regression": (23.56, 9.70, 10.87, 24.26, 10.85, 9.43),
    "Canny edges + CV": (12.53, 17.75, 35.53, 10.60, 36.73, 42.67),
}


def table_one(results: dict) -> str:
    """Mean e_theta, e_x, e_y per method (rows) and drive (column groups), as Table I."""
    drives = list(results["drives"])
    header = ["method"] + [f"{d} {c}" for d in drives for c in ("e_θ (°)", "e_x (m)", "e_y (m)")]
    names = list(dict.fromkeys(n for d in drives for n in results["drives"][d]["rows"]))
    rows = []
    for name in names:
        cells: list = []
        for d in drives:
            r = results["drives"][d]["rows"].get(name)
            if r is None or r["status"] != "ok":
                cells += ["not trained" if r is not None else "-", "-", "-"]
            else:
                cells += [r["e_theta_mean_deg"], r["e_x_mean"], r["e_y_mean"]]
        rows.append([LABELS.get(name, name), *cells])
    return markdown_table(header, rows)


def drive_table(drive_result: dict) -> str:
    """Means, medians, e_xy figures and ms per frame of every method on one drive."""
    header = [
        "method",
        "e_θ mean (°)",
        "e_x mean (m)",
        "e_y mean (m)",
        "e_θ median",
        "e_x median",
        "e_y median",
        "e_xy mean (m)",
        "e_xy median",
        "e_xy max",
        "≤ 5 m",
        "e_xy mean / median, map's frame",
        "ms / frame",
        "frames",
        "missing",
    ]
    rows = []
    for r in drive_result["rows"].values():
        if r["status"] != "ok":
            rows.append([r["label"], "not trained"] + ["-"] * (len(header) - 2))
            continue
        mf = r.get("map_frame")
        in_map = f"{mf['e_xy_mean']:.2f} / {mf['e_xy_median']:.2f}" if mf else "-"
        rows.append(
            [
                r["label"],
                r["e_theta_mean_deg"],
                r["e_x_mean"],
                r["e_y_mean"],
                r["e_theta_median_deg"],
                r["e_x_median"],
                r["e_y_median"],
                r["e_xy_mean"],
                r["e_xy_median"],
                r["e_xy_max"],
                r["within_5m"],
                in_map,
                r.get("ms_per_localisation"),
                r["frames"],
                r["frames_missing"],
            ]
        )
    return markdown_table(header, rows)


def results_markdown(results: dict) -> str:
    c = results["config"]
    cfg = c["config"]
    lines = [
        "# Comparison (Table I)",
        "",
        f"Every {nth(cfg['every'])}; each per-frame method got the same prior: truth + U(±{cfg['max_offset_m']} m) "
        f"in x and y, U(±{np.degrees(cfg['max_heading_offset_rad']):.1f}°) in heading, seed {cfg['seed']} "
        f"(rslpf.evaluate.draw_priors). Errors in the true vehicle frame (e_x longitudinal, e_y lateral), means "
        f"of absolute values. GNSS alone, odometry alone, the particle filter and the smoother (rslpf.run."
        f"run_pipeline, prior = GNSS, {cfg['particles']} particles) are scored at the same frames."
        + (" **Quick run** (a few frames per drive): not for quoting." if cfg["quick"] else ""),
        "",
        f"RSL-Net weights: `{portable_path((c['rslnet_weights'] or {}).get('path') or '-')}` "
        f"(net config {c['rslnet_net']}); "
        f"Canny + CV settings: {c['canny_cv_source']}, on {c.get('canny_cv_size')} px crops at "
        f"{c.get('canny_cv_resolution')} m/px.",
        "",
        "## Mean errors",
        "",
        table_one(results),
        "",
    ]
    for name, d in results["drives"].items():
        lines += [
            f"## {name}",
            "",
            f"{d['frames']} of {d['drive_frames']} frames (every {nth(d['every'])}, {d['length_m']:.0f} m).",
            "",
            drive_table(d),
            "",
        ]
    lines += [
        "e_xy, map's frame: a per-frame method's error against the truth as the simulated map shows it (the map's "
        "georeferencing error, which no per-frame method can know, taken out; rslpf.estimators.map_alignment).",
        "",
        "ms / frame: per-frame methods, input preparation and localisation (not simulating or loading the scan); "
        "particle filter, the whole filter step including RSL-Net; smoother, its optimisation alone (its "
        f"measurements come from the filter's run). Threads: {c['torch_threads']}"
        + (
            f"; the filter's: {c['pipeline_torch_threads']}, beside the thread that makes the next scan."
            if c.get("pipeline_torch_threads")
            else "."
        ),
        "",
        "## The paper's Table I (real data, for reference)",
        "",
        markdown_table(
            ["method", "RobotCar e_θ", "e_x", "e_y", "Highway e_θ", "e_x", "e_y"],
            [[k, *v] for k, v in PAPER_TABLE_I.items()],
        ),
        "",
    ]
    return "\n".join(lines)
