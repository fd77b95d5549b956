"""Golden digests of what the simulator renders for a few seeds, keyed by ``SIM_VERSION``.

A refactor of the simulator must render exactly what it rendered before; a change that renders
differently bumps ``rslpf.sim.SIM_VERSION`` and records new digests in the same commit:

    python tests/golden_digests.py --write

Each uint8 output (satellite image, polar scan) is digested three ways: a SHA-256 of all its
bytes, a short hash per row, and block means. Another CPU's floating point may flip a few
pixels by one level; then the whole-array hash differs but nearly every row hash and every
block mean still agree, which is what ``compare`` accepts. World geometry is hashed after
rounding to 1 cm, with its counts and coordinate sums beside it for the same reason.
"""

from __future__ import annotations

import argparse
import hashlib
import json
from dataclasses import dataclass
from pathlib import Path

import numpy as np

GOLDEN_DIR = Path(__file__).resolve().parent / "golden"

#: (kind, seed, route length m) of the pinned worlds and the frames of their drives pinned.
CASES = (("urban", 31, 700.0, (0, 57)), ("highway", 32, 900.0, (0, 41)))
#: Share of rows allowed to differ, and the largest block-mean difference (uint8 levels),
#: when the whole-array hash does not match (another CPU's rounding). Rendered on an AMD EPYC
#: against digests written on another x86-64 CPU, the satellite images of both cases differed in
#: 1.1% and 3.1% of their rows (runs of 8-18 neighbouring rows) with every block mean equal to
#: 0.001 levels: a few pixels by one level. A real change moves a block mean far more.
MAX_ROW_MISMATCH = 0.05
MAX_BLOCK_DIFF = 0.05
BLOCKS = 16


def _sha(data: bytes) -> str:
    return hashlib.sha256(data).hexdigest()


def array_digest(a: np.ndarray) -> dict:
    """Digest of a uint8 array (H, W[, C]): whole hash, per-row hashes, BLOCKS x BLOCKS means."""
    a = np.ascontiguousarray(a)
    assert a.dtype == np.uint8, a.dtype
    rows = [hashlib.blake2b(r.tobytes(), digest_size=4).hexdigest() for r in a]
    h, w = a.shape[:2]
    ri = np.linspace(0, h, BLOCKS + 1).astype(int)
    ci = np.linspace(0, w, BLOCKS + 1).astype(int)
    flat = a.reshape(h, w, -1).astype(np.float64)
    means = [
        [round(float(flat[ri[i] : ri[i + 1], ci[j] : ci[j + 1]].mean()), 3) for j in range(BLOCKS)]
        for i in range(BLOCKS)
    ]
    return {"shape": list(a.shape), "sha256": _sha(a.tobytes()), "rows": "".join(rows), "block_means": means}


def _rounded(*arrays: np.ndarray) -> bytes:
    parts = [np.round(np.asarray(x, np.float64) * 100.0).astype(np.int64).tobytes() for x in arrays]
    return b"".join(parts)


def world_digest(world) -> dict:
    """Counts, coordinate sums and 1 cm hashes of a world's geometry collections."""
    collections = {
        "buildings": [(b.footprint, [b.height]) for b in world.buildings],
        "new_buildings": [(b.footprint, [b.height]) for b in world.new_buildings],
        "roads": [(r.centreline, [r.width]) for r in world.roads],
        "lines": [(ln.points, [ln.height, ln.thickness]) for ln in world.lines],
        "areas": [(a.polygon, []) for a in world.areas],
        "trees": [(world.trees.xy, world.trees.radius)],
        "poles": [(world.poles.xy, world.poles.height)],
        "cars_drive": [(world.cars_drive.xy, world.cars_drive.yaw)],
        "cars_imagery": [(world.cars_imagery.xy, world.cars_imagery.yaw)],
        "road_graph": [(world.road_graph.nodes, world.road_graph.widths)],
    }
    out = {}
    for name, items in collections.items():
        h = hashlib.sha256()
        total = 0.0
        for xy, extra in items:
            h.update(_rounded(xy, extra))
            total += float(np.sum(xy)) + float(np.sum(extra))
        count = len(items) if len(items) != 1 or name.endswith("buildings") else int(items[0][0].shape[0])
        out[name] = {"count": count, "sum": round(total, 2), "sha256": h.hexdigest()}
    out["removed_building_ids"] = list(map(int, world.removed_building_ids))
    return out


def render_case(kind: str, seed: int, length_m: float, frames: tuple[int, ...]) -> dict:
    """What the simulator renders for one pinned case, digested."""
    from rslpf.sim.drive import simulate_drive
    from rslpf.sim.radar import RadarSimulator
    from rslpf.sim.satellite import render_satellite

    sim = simulate_drive(kind, seed, length_m)
    sat = render_satellite(sim.world, resolution=0.8665)
    image8 = np.round(np.clip(sat.image, 0.0, 1.0) * 255.0).astype(np.uint8)
    radar = RadarSimulator(sim.world)
    scans = {}
    for i in frames:
        scan = sim.simulate_scan(i, radar)
        scans[str(i)] = array_digest(np.round(np.clip(scan.power, 0.0, 1.0) * 255.0).astype(np.uint8))
    return {
        "world": world_digest(sim.world),
        "poses_sum": round(float(np.sum(sim.poses)), 3),
        "frames": len(sim),
        "satellite": array_digest(image8),
        "scans": scans,
    }


def golden_path(version: str) -> Path:
    return GOLDEN_DIR / f"sim_{version}.json"


def render_all() -> dict:
    return {f"{k}:{s}:{int(n)}": render_case(k, s, n, f) for k, s, n, f in CASES}


@dataclass
class Mismatch:
    where: str
    why: str


def compare_arrays(where: str, got: dict, want: dict) -> list[Mismatch]:
    """Mismatches between two array digests beyond another CPU's rounding."""
    if got["shape"] != want["shape"]:
        return [Mismatch(where, f"shape {got['shape']} != {want['shape']}")]
    if got["sha256"] == want["sha256"]:
        return []
    a, b = got["rows"], want["rows"]
    rows = [a[i : i + 8] != b[i : i + 8] for i in range(0, len(b), 8)]
    share = float(np.mean(rows))
    diff = float(np.max(np.abs(np.subtract(got["block_means"], want["block_means"]))))
    out = []
    if share > MAX_ROW_MISMATCH:
        out.append(Mismatch(where, f"{share:.1%} of rows differ (at most {MAX_ROW_MISMATCH:.0%} allowed)"))
    if diff > MAX_BLOCK_DIFF:
        out.append(Mismatch(where, f"block means differ by up to {diff:.3f} levels (at most {MAX_BLOCK_DIFF})"))
    return out


def compare_case(name: str, got: dict, want: dict) -> list[Mismatch]:
    out = []
    for key in ("frames",):
        if got[key] != want[key]:
            out.append(Mismatch(f"{name} {key}", f"{got[key]} != {want[key]}"))
    if abs(got["poses_sum"] - want["poses_sum"]) > 1e-2:
        out.append(Mismatch(f"{name} poses", f"sum {got['poses_sum']} != {want['poses_sum']}"))
    for coll, w in want["world"].items():
        g = got["world"][coll]
        if coll == "removed_building_ids":
            if g != w:
                out.append(Mismatch(f"{name} world {coll}", f"{g} != {w}"))
        elif g["count"] != w["count"] or (g["sha256"] != w["sha256"] and abs(g["sum"] - w["sum"]) > 0.05):
            out.append(
                Mismatch(f"{name} world {coll}", f"count {g['count']} / {w['count']}, sum {g['sum']} / {w['sum']}")
            )
    out += compare_arrays(f"{name} satellite", got["satellite"], want["satellite"])
    for frame, w in want["scans"].items():
        out += compare_arrays(f"{name} scan {frame}", got["scans"][frame], w)
    return out


def main(argv: list[str] | None = None) -> int:
    from rslpf.sim import SIM_VERSION

    p = argparse.ArgumentParser(description="Write or check the simulator's golden digests.")
    p.add_argument("--write", action="store_true", help=f"write {golden_path(SIM_VERSION).name}")
    a = p.parse_args(argv)
    got = render_all()
    path = golden_path(SIM_VERSION)
    if a.write:
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_text(json.dumps({"sim_version": SIM_VERSION, "cases": got}, indent=1) + "\n")
        print(f"wrote {path.name}")
        return 0
    want = json.loads(path.read_text())["cases"]
    bad = [m for name in want for m in compare_case(name, got[name], want[name])]
    for m in bad:
        print(f"{m.where}: {m.why}")
    return 1 if bad else 0


if __name__ == "__main__":
    raise SystemExit(main())
