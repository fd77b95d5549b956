"""Does the map check tell a right map from a wrong one? ``rslpf.evaluate --map-check`` on
simulated validation worlds, each with its right map and a wrong one.

``python benchmarks/map_check.py [--worlds urban:2040:1200 ...] [--maps imagery osm]``

For each world and map kind (the simulated overhead imagery with the shipped imagery weights,
the simulated OpenStreetMap map with the OSM weights): ``rslpf.evaluate`` on ``--frames`` scans
(every ``--every``-th frame), ``--priors-per-frame`` priors each, the map check with
``--decoys`` decoys ``--radius`` m away; once on the right map and once on the map shifted by
``--shift`` (``--highway-shift`` for highways, whose maps are strips along the road: a map of the
wrong place, ``--map-shift``; trials whose crop leaves the shifted map are skipped and counted).
Printed per run: the mean rank of the map's quality among its decoys', the Wilcoxon p-value over
scans, the verdict, and the mean quality on the map and on its decoys; then the share of right
maps confirmed and of wrong maps confirmed (false confirmations). The verdict's rule
(``rslpf.evaluation.map_check``: ``ALPHA`` and ``MIN_RANK``) is the module's; nothing here is
tuned, though ``MIN_RANK`` was added after a first run of this benchmark. Each run's folder is kept
under ``$RSLPF_CACHE/map_check`` (keyed by the code, the weights and the settings), so an
interrupted benchmark resumes.
"""

from __future__ import annotations

import json
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from common import code_digest, markdown_table  # noqa: E402

from rslpf.cache import cache_root, digest, write_report  # noqa: E402
from rslpf.cli import (  # noqa: E402
    ArgumentParser,
    cli_main,
    command_line,
    finite_float,
    int_at_least,
    output_file,
    positive_float,
    positive_int,
)

RESULTS = Path(__file__).resolve().parent / "results"
#: Validation seeds (2000-2099) no other choice or benchmark uses.
WORLDS = ("urban:2040:1200", "urban:2041:1200", "urban:2042:1200", "urban:2043:1200", "highway:2044:3000")


def evaluate_args(world: str, kind: str, args, shift: tuple[float, float] | None) -> list[str]:
    """``rslpf.evaluate``'s arguments for one run (a wrong map's run skips the trials off it)."""
    argv = ["--drive", world, "--map", kind, "--every", str(args.every), "--frames", str(args.frames)]
    argv += ["--priors-per-frame", str(args.priors_per_frame), "--map-check", str(args.decoys)]
    argv += ["--map-check-radius", f"{args.radius:g}", "--no-classical", "--figures", "0", "--threads", "1"]
    return argv + (["--map-shift", f"{shift[0]:g}", f"{shift[1]:g}", "--allow-partial"] if shift else [])


def run_once(argv: list[str]) -> dict:
    """``rslpf.evaluate``'s metrics for ``argv``, from its cached folder or run into it."""
    from rslpf.evaluate import main as evaluate
    from rslpf.net.checkpoint import file_sha256
    from rslpf.sensor.model import WEIGHTS_FOR_MAP

    weights = sorted(file_sha256(w) for w in WEIGHTS_FOR_MAP.values())
    out = cache_root() / "map_check" / digest(dict(argv=argv, code=code_digest(), weights=weights))
    metrics = out / "metrics.json"
    if not metrics.is_file():
        if out.exists():  # an interrupted run: evaluate refuses to write into a folder it did not make
            import shutil

            shutil.rmtree(out)
        if evaluate([*argv, "--out", str(out)]) != 0:
            raise SystemExit(f"rslpf.evaluate {' '.join(argv)} failed")
    return json.loads(metrics.read_text())


def row(world: str, kind: str, which: str, m: dict) -> dict:
    """One run's figures and verdict (by the module's rule: runs are cached by the code's digest)."""
    check = m["map_check"]
    return dict(
        world=world,
        map=kind,
        which=which,
        e_xy_mean=m["e_xy_mean"],
        rank_mean=check["rank_mean"],
        p_value=check["p_value"],
        confirmed=check["confirmed"],
        quality_map=check["quality_map"],
        quality_decoys=check["quality_decoys"],
        scans=check["scans"],
        decoys_used=check["decoys_used"],
    )


def _parser() -> ArgumentParser:
    p = ArgumentParser(prog="python benchmarks/map_check.py", description=__doc__.split("\n\n")[0])
    p.add_argument("--worlds", nargs="+", default=list(WORLDS), help="simulated drives, KIND:SEED:LENGTH")
    p.add_argument("--maps", nargs="+", choices=("imagery", "osm"), default=["imagery", "osm"])
    p.add_argument("--every", type=positive_int, default=20, help="every K-th frame")
    p.add_argument("--frames", type=int_at_least(2), default=11, help="scans per run")
    p.add_argument("--priors-per-frame", type=positive_int, default=5)
    p.add_argument("--decoys", type=positive_int, default=8)
    p.add_argument("--radius", type=positive_float, default=250.0, help="the decoys' distance (m)")
    p.add_argument(
        "--shift",
        type=finite_float,
        nargs=2,
        default=(0.0, 300.0),
        metavar=("DX", "DY"),
        help="the wrong map's shift (m)",
    )
    p.add_argument(
        "--highway-shift",
        type=finite_float,
        nargs=2,
        default=(300.0, 0.0),
        metavar=("DX", "DY"),
        help="the wrong map's shift for highway worlds (m; their roads run east-west)",
    )
    p.add_argument("--json", type=output_file, default=None, help="default results/map_check.json")
    return p


@cli_main
def main(argv: list[str] | None = None) -> int:
    args = _parser().parse_args(argv)
    t0 = time.perf_counter()
    rows = []
    for world in args.worlds:
        for kind in args.maps:
            wrong = tuple(args.highway_shift if world.startswith("highway") else args.shift)
            for which, shift in (("right", None), ("wrong", wrong)):
                m = run_once(evaluate_args(world, kind, args, shift))
                rows.append(row(world, kind, which, m))
                r = rows[-1]
                print(
                    f"{world} {kind} {which} map: rank {r['rank_mean']:.2f}, p {r['p_value']:.2g}, "
                    f"{'confirmed' if r['confirmed'] else 'not confirmed'}",
                    file=sys.stderr,
                    flush=True,
                )
    table = [
        [r["world"], r["map"], r["which"], r["e_xy_mean"], r["rank_mean"], f"{r['p_value']:.2g}",
         "yes" if r["confirmed"] else "no", r["quality_map"], r["quality_decoys"]]
        for r in rows
    ]  # fmt: skip
    header = ["world", "map", "map given", "e_xy mean", "rank", "p", "confirmed", "quality", "decoys' quality"]
    print(markdown_table(header, table))
    summary = {}
    for kind in args.maps:
        mine = [r for r in rows if r["map"] == kind]
        right = [r["confirmed"] for r in mine if r["which"] == "right"]
        wrong = [r["confirmed"] for r in mine if r["which"] == "wrong"]
        summary[kind] = dict(right_confirmed=sum(right) / len(right), wrong_confirmed=sum(wrong) / len(wrong))
        print(
            f"{kind}: right maps confirmed {sum(right)} of {len(right)}, wrong maps confirmed {sum(wrong)} of "
            f"{len(wrong)}"
        )
    seconds = time.perf_counter() - t0
    print(f"{seconds:.0f} s")
    write_report(
        args.json or RESULTS / "map_check.json",
        dict(
            settings={k: v for k, v in vars(args).items() if k != "json"},
            rows=rows,
            summary=summary,
            seconds=seconds,
            command=command_line("python benchmarks/map_check.py", argv),
        ),
    )
    return 0


if __name__ == "__main__":
    sys.exit(main())
