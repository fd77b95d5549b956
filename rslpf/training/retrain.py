"""Retrain every shipped model for a new simulator: ``python -m rslpf.training.retrain --out DIR``.

A new simulator version (or a candidate's ``--radar`` settings) renders scans the shipped weights
were not trained on, so every shipped model is trained again on it: RSL-Net for imagery
(``rslnet_cpu``), its OpenStreetMap variant (``rslnet_cpu_osm``) and the six comparison methods,
the three that reuse h and g taking them from the new RSL-Net. The recipe is a fine-tune: each
model starts from its shipped weights and trains on fresh pairs of the new simulator's worlds.

One resumable pipeline of the project's own command lines, each step skipped when its output is
already there (a rerun with the same ``--out`` resumes; the trainers resume their own runs):

1. pair banks (``rslpf.data.bank``): imagery and OSM maps, training and validation worlds;
2. ``rslnet_cpu`` and ``rslnet_cpu_osm`` (``rslpf.train --init-from`` the shipped weights, then
   ``rslpf.export`` with every heading mode calibrated on the validation bank); the OSM model's
   end-to-end stage then continues on radar images perturbed with near-field clutter and blanked
   sectors (``rslpf.train --radar-clutter --radar-sector-dropout``, from the first run's checkpoint)
   and that run is the one exported;
3. the baselines (``rslpf.baselines.train --init-weights`` their shipped weights);
4. ``DIR/retrain.json``: every command, its minutes, and each model's validation figures.

Nothing outside ``DIR`` changes. Shipping is deliberate and separate: copy ``DIR/weights/*`` over
``rslpf/weights/`` (RSL-Net's cards come with them) and ``python -m rslpf.baselines.ship --run
DIR/runs/<method>`` for each baseline, then re-measure every figure. The weights record the paths
they were made from: run it from the repository's root with a relative ``DIR`` (e.g.
``runs/retrain``) when they are to be shipped.
"""

from __future__ import annotations

import json
import logging
import os
import subprocess
import sys
import time
from collections.abc import Sequence
from concurrent.futures import FIRST_COMPLETED, Future, ThreadPoolExecutor, wait
from dataclasses import asdict, dataclass, replace
from pathlib import Path

from ..cache import write_report
from ..cli import ArgumentParser, cli_main, command_line, int_at_least, output_folder
from ..errors import RslpfError
from ..net.rescore import DEFAULT_HEADING_MODE
from ..sim import SIM_VERSION
from ..sim.radar import add_radar_option, radar_from_settings

__all__ = ["Recipe", "QUICK", "Step", "plan", "run_plan", "main"]

log = logging.getLogger(__name__)

WEIGHTS_DIR = Path(__file__).resolve().parents[1] / "weights"


def _weights(name: str) -> str:
    """A shipped weights file, relative to the working folder where it lies inside it (the
    trainers record the path in the weights they write, which may be shipped in turn)."""
    path = WEIGHTS_DIR / name
    try:
        return str(path.relative_to(Path.cwd().resolve()))
    except ValueError:
        return str(path)


#: The methods whose h (and g) come from RSL-Net (``rslpf.baselines.train --init-from``).
REUSES_RSLNET = ("generator_only", "rs_regression", "rs_stn")
BASELINES = ("direct_regression", "generator_only", "hnets", "pix2pix", "rs_regression", "rs_stn")
#: The heading modes the shipped RSL-Net weights are calibrated for; the default first.
HEADING_MODES = (DEFAULT_HEADING_MODE.key, "orient+volume", "orient", "top3+volume", "top3", "argmax+volume", "argmax")


@dataclass(frozen=True)
class Recipe:
    """The worlds, seeds and step budgets of a retraining (defaults: the fine-tune that made the
    shipped weights; its earlier, shorter recipes are in docs/results.md and CHANGELOG.md).

    Worlds: ``train_worlds`` from training seed ``train_first`` (rslpf.data.bank's --first-world),
    ``val_worlds`` from validation seed ``val_first``, each ``length_m`` long with
    ``*_frames`` scans. RSL-Net: generator and end-to-end steps (h stays frozen, its stage is
    skipped; e_A, e_B and p train end to end) at ``rslnet_lr``; baselines: ``baseline_steps``
    over their stages at ``baseline_lr``; the OSM model then ``osm_augmented_steps`` more end-to-end
    steps with ``radar_clutter`` returns per image and sectors blanked in a ``radar_sector_dropout``
    share of them (0 steps: none, the OSM run is exported as it is). ``minutes``: the cap of every
    training stage."""

    train_worlds: int = 30
    train_first: int = 20
    val_worlds: int = 4
    val_first: int = 30
    length_m: float = 1000.0
    train_frames: int = 30
    val_frames: int = 25
    bank_seeds: tuple[int, int] = (11, 12)
    rslnet_steps: tuple[int, int] = (400, 1200)
    rslnet_lr: float = 1e-4
    osm_augmented_steps: int = 1200
    radar_clutter: float = 30.0
    radar_sector_dropout: float = 0.5
    baseline_steps: int = 300
    baseline_lr: float = 1e-4
    batch_size: int = 8
    minutes: float = 60.0
    seed: int = 0


#: A recipe small enough for a test: two short worlds, a few steps of everything.
QUICK = Recipe(
    train_worlds=2,
    val_worlds=1,
    length_m=300.0,
    train_frames=4,
    val_frames=3,
    rslnet_steps=(2, 2),
    osm_augmented_steps=2,
    baseline_steps=2,
    batch_size=2,
)


@dataclass(frozen=True)
class Step:
    """One command line of the pipeline: ``python -m module *args``, done once ``output`` exists
    (with ``marker``, a file the pipeline writes when the command succeeds: a training run's
    folder holds a checkpoint before it is done)."""

    name: str
    module: str
    args: tuple[str, ...]
    output: Path
    after: tuple[str, ...] = ()
    marker: bool = False

    def command(self) -> str:
        return " ".join(["python -m", self.module, *self.args])


def recipe_note(recipe: Recipe, name: str) -> str:
    """The model card's line on how the pipeline made ``name`` from the weights before."""
    r = recipe
    return (
        f"a fine-tune for simulator {SIM_VERSION} of the {name} shipped before (its recipe: the commands of that "
        f"card, in the git history of this file), all modules started from it; rslpf.training.retrain's Recipe: "
        f"{r.train_worlds} training worlds (first training seed {r.train_first}, {r.length_m:g} m, {r.train_frames} "
        f"scans each), validated on {r.val_worlds} validation worlds (first validation seed {r.val_first}, "
        f"{r.val_frames} scans each), generator {r.rslnet_steps[0]} and end-to-end {r.rslnet_steps[1]} steps at "
        f"learning rate {r.rslnet_lr:g}, batch {r.batch_size}; h frozen (its stage skipped), g frozen in the "
        "end-to-end stage; the validation figures below are the fine-tune's validation worlds"
        + (_augmented_note(r) if name == "rslnet_cpu_osm" and r.osm_augmented_steps else "")
    )


def _augmented_note(recipe: Recipe) -> str:
    r = recipe
    return (
        f"; then {r.osm_augmented_steps} more end-to-end steps from that run's checkpoint with radar augmentation "
        f"(rslpf.training.augment: Poisson({r.radar_clutter:g}) point returns per radar image, a sector blanked in "
        f"{r.radar_sector_dropout:g} of them; batch order seed {r.seed + 1}), validated unaugmented"
    )


def _rslnet_train_args(
    r: Recipe,
    train: Path,
    val: Path,
    run: Path,
    net: str,
    steps: tuple[int, int],
    seed: int,
    threads: int,
    init: str,
    extra: tuple[str, ...] = (),
) -> tuple[str, ...]:
    """``rslpf.train``'s options for a fine-tune of every RSL-Net module from ``init``: h's stage
    skipped, ``steps`` (generator, end to end), h and g frozen end to end; a stage of 0 steps gets
    no time either, and validation comes twice over the last stage, or three times when it is the
    only one. ``extra``: more options, before the initialisation's."""
    minutes = [f"{r.minutes:g}" if n else "0" for n in steps]
    val_every = max(1, steps[-1] // (2 if steps[0] else 3))
    return (
        "--train-bank", str(train), "--val-bank", str(val), "--out", str(run), "--net", net,
        "--batch-size", str(r.batch_size), "--lr", f"{r.rslnet_lr:g}",
        "--steps", "0", *map(str, steps), "--minutes", "0", *minutes,
        "--val-every", str(val_every), "--rotation-nll-weight", "0.01",
        "--pretrained-lr-scale", "0", "--seed", str(seed), "--threads", str(threads), *extra,
        "--init-from", init, "--init-modules", "rotation", "generator", "embed_a", "embed_b", "correlation",
    )  # fmt: skip


def plan(
    out: Path,
    recipe: Recipe,
    radar: Sequence[str] = (),
    threads: int = 1,
    workers: int = 2,
    command: str | None = None,
) -> list[Step]:
    """The pipeline's steps in an order that respects their ``after`` dependencies. ``radar``:
    ``NAME=VALUE`` settings of a candidate simulator, given to every bank; ``command``: the
    pipeline's command line, recorded in the exported weights with the recipe."""
    r = recipe
    radar_args = tuple(a for setting in radar for a in ("--radar", setting))
    banks = out / "banks"
    steps: list[Step] = []
    for kind, net, extra in (("imagery", "cpu", ()), ("osm", "cpu_osm", ("--map", "osm", "--label-frame", "map"))):
        for split, worlds, first, frames, seed in (
            ("train", r.train_worlds, r.train_first, r.train_frames, r.bank_seeds[0]),
            ("val", r.val_worlds, r.val_first, r.val_frames, r.bank_seeds[1]),
        ):
            bank = banks / f"{kind}_{split}.npz"
            args = (
                "--split", split, "--worlds", str(worlds), "--first-world", str(first), "--length", f"{r.length_m:g}",
                "--frames-per-drive", str(frames), "--net", net, "--seed", str(seed), "--workers", str(workers),
                "--out", str(bank), *extra, *radar_args,
            )  # fmt: skip
            steps.append(Step(f"bank_{kind}_{split}", "rslpf.data.bank", args, bank))
    weights = out / "weights"
    for name, kind, net in (("rslnet_cpu", "imagery", "cpu"), ("rslnet_cpu_osm", "osm", "cpu_osm")):
        run = out / "runs" / name
        train, val = banks / f"{kind}_train.npz", banks / f"{kind}_val.npz"
        args = _rslnet_train_args(r, train, val, run, net, r.rslnet_steps, r.seed, threads, _weights(f"{name}.pt"))
        banks_done = (f"bank_{kind}_train", f"bank_{kind}_val")
        steps.append(Step(f"train_{name}", "rslpf.train", args, run / "trained", banks_done, marker=True))
        trained = f"train_{name}"
        if kind == "osm" and r.osm_augmented_steps:
            # the end-to-end stage again, on perturbed radar images: h and g frozen, e_A, e_B and p
            # start from the run above (a new run: its batches come from another seed)
            first, run = run, out / "runs" / f"{name}_augmented"
            augment = (
                "--radar-clutter",
                f"{r.radar_clutter:g}",
                "--radar-sector-dropout",
                f"{r.radar_sector_dropout:g}",
            )
            init = str(first / "checkpoint.pt")
            args = _rslnet_train_args(
                r, train, val, run, net, (0, r.osm_augmented_steps), r.seed + 1, threads, init, augment
            )
            steps.append(Step(f"{trained}_augmented", "rslpf.train", args, run / "trained", (trained,), marker=True))
            trained = f"{trained}_augmented"
        export = (
            "--run", str(run), "--val-bank", str(val), "--out", str(weights / f"{name}.pt"), "--name", name,
            "--heading-modes", *HEADING_MODES, "--note", recipe_note(r, name),
            *(("--command", command) if command else ()),
        )  # fmt: skip
        steps.append(Step(f"export_{name}", "rslpf.export", export, weights / f"{name}.pt", (trained,)))
    for method in BASELINES:
        run = out / "runs" / method
        args = (
            "--method", method, "--train-bank", str(banks / "imagery_train.npz"),
            "--val-bank", str(banks / "imagery_val.npz"), "--out", str(run),
            "--init-weights", _weights(f"baselines/{method}.pt"),
            "--steps", str(r.baseline_steps), "--minutes", f"{r.minutes:g}", "--batch-size", str(r.batch_size),
            "--lr", f"{r.baseline_lr:g}", "--val-every", str(max(1, r.baseline_steps // 2)), "--seed", str(r.seed),
            "--threads", str(threads),
        )  # fmt: skip
        after = ("bank_imagery_train", "bank_imagery_val")
        if method in REUSES_RSLNET:
            args += ("--init-from", str(weights / "rslnet_cpu.pt"))
            after += ("export_rslnet_cpu",)
        steps.append(Step(f"train_{method}", "rslpf.baselines.train", args, run / "weights.pt", after))
    return steps


def _run_step(step: Step, logs: Path, threads: int) -> dict:
    """Runs one step in its own process (its output to ``logs/<name>.log``); RslpfError if it fails."""
    logs.mkdir(parents=True, exist_ok=True)
    env = {**os.environ, "OMP_NUM_THREADS": str(threads)}
    t0 = time.perf_counter()
    log.info("%s: %s", step.name, step.command())
    with open(logs / f"{step.name}.log", "w") as f:
        rc = subprocess.call(
            [sys.executable, "-m", step.module, *step.args], stdout=f, stderr=subprocess.STDOUT, env=env
        )
    minutes = (time.perf_counter() - t0) / 60.0
    if rc == 0 and step.marker:
        step.output.write_text(f"{step.command()}\n")
    if rc != 0 or not step.output.exists():
        raise RslpfError(f"retrain step {step.name} failed (exit {rc}); see {logs / (step.name + '.log')}")
    return {"command": step.command(), "minutes": round(minutes, 2)}


def run_plan(steps: list[Step], logs: Path, jobs: int = 1, threads: int = 1) -> dict[str, dict]:
    """Runs the steps whose outputs are missing, up to ``jobs`` at once once their dependencies are
    done; returns {name: {command, minutes | skipped}}."""
    done: dict[str, dict] = {s.name: {"command": s.command(), "skipped": True} for s in steps if s.output.exists()}
    pending = [s for s in steps if s.name not in done]
    running: dict[Future, Step] = {}
    with ThreadPoolExecutor(max_workers=max(1, jobs)) as pool:
        while pending or running:
            # a step starts as soon as a slot is free and what it needs is done
            for step in [s for s in pending if all(a in done for a in s.after)][: max(1, jobs) - len(running)]:
                running[pool.submit(_run_step, step, logs, threads)] = step
                pending.remove(step)
            if not running:
                raise RslpfError(f"retrain: steps {[s.name for s in pending]} wait on steps that never ran")
            finished, _ = wait(running, return_when=FIRST_COMPLETED)
            for future in finished:
                done[running.pop(future).name] = future.result()  # a failure raises here
    return done


def _validation(out: Path) -> dict[str, dict]:
    """Each model's last validation figures, from its export or its trainer's report."""
    figures: dict[str, dict] = {}
    for name in ("rslnet_cpu", "rslnet_cpu_osm"):
        path = out / "weights" / f"{name}.json"
        if path.exists():
            meta = json.loads(path.read_text())
            figures[name] = {"history": meta["history"][-1:], "heading_modes": meta["calibration_reports"]}
    for method in BASELINES:
        path = out / "runs" / method / "weights.json"
        if path.exists():
            figures[method] = json.loads(path.read_text())["meta"]["final"]
    return figures


def _parser() -> ArgumentParser:
    p = ArgumentParser(prog="python -m rslpf.training.retrain", description=__doc__.split("\n\n")[0])
    p.add_argument("--out", required=True, type=output_folder, help="folder of the banks, runs, weights and report")
    add_radar_option(p, "of a candidate simulator, given to every bank")
    p.add_argument("--jobs", type=int_at_least(1), default=2, help="steps run at once (>= 1)")
    p.add_argument("--threads", type=int_at_least(1), default=1, help="torch threads of each training (>= 1)")
    p.add_argument("--workers", type=int_at_least(1), default=2, help="processes of each bank (>= 1)")
    p.add_argument("--train-worlds", type=int_at_least(1), default=None, help="training worlds of every bank")
    p.add_argument("--baseline-steps", type=int_at_least(1), default=None, help="steps of each baseline")
    p.add_argument("--rslnet-steps", type=int_at_least(1), nargs=2, default=None, metavar=("GEN", "E2E"))
    p.add_argument("--quick", action="store_true", help="a tiny recipe that checks the pipeline, not a model")
    p.add_argument("--dry-run", action="store_true", help="print the commands and stop")
    return p


@cli_main
def main(argv: list[str] | None = None) -> int:
    a = _parser().parse_args(argv)
    radar_from_settings(a.radar)  # every setting checked before anything runs
    recipe = QUICK if a.quick else Recipe()
    overrides = {
        "train_worlds": a.train_worlds,
        "baseline_steps": a.baseline_steps,
        "rslnet_steps": tuple(a.rslnet_steps) if a.rslnet_steps else None,
    }
    recipe = replace(recipe, **{k: v for k, v in overrides.items() if v is not None})
    out = Path(a.out)
    radar = [f"{name}={value:g}" for name, value in a.radar]
    command = command_line("python -m rslpf.training.retrain", argv)
    steps = plan(out, recipe, radar, a.threads, a.workers, command)
    if a.dry_run:
        for step in steps:
            print(step.command())
        return 0
    t0 = time.perf_counter()
    done = run_plan(steps, out / "logs", a.jobs, a.threads)
    report = {
        "sim_version": SIM_VERSION,
        "radar_settings": radar,
        "recipe": asdict(recipe),
        "steps": done,
        "validation": _validation(out),
        "minutes": round((time.perf_counter() - t0) / 60.0, 2),
        "command": command,
    }
    write_report(out / "retrain.json", report)
    print(f"wrote {out / 'retrain.json'}: {len(steps)} steps, {sum(1 for d in done.values() if 'minutes' in d)} run")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
