"""Ship a trained comparison method: ``python -m rslpf.baselines.ship --run RUN_DIR``.

Copies ``RUN_DIR/weights.pt`` (a finished ``rslpf.baselines.train`` run) to
``rslpf/weights/baselines/<method>.pt`` after loading it back and checking its size, writes
its provenance beside it (``<method>.json``: the command, data, stages with steps, minutes and
validation figures) and regenerates the folder's model card (``README.md``) from every
shipped method's JSON.
"""

from __future__ import annotations

import json
import shutil
from pathlib import Path

from ..cache import atomic_open, atomic_path, write_report
from ..cli import ArgumentParser, cli_main, existing_folder, output_folder
from ..data.pairs import PairBank
from ..errors import RslpfError
from ..net.checkpoint import file_sha256, load_checkpoint, require_training_state
from ..sim import SIM_VERSION
from .registry import MAX_SHIPPED_BYTES, load_baseline

__all__ = ["BASELINE_WEIGHTS", "check_run", "ship", "training_command", "model_card", "main"]

BASELINE_WEIGHTS = Path(__file__).resolve().parents[1] / "weights" / "baselines"


def _shown(path: str | None) -> str | None:
    """A path as the card shows it: shipped weights by their place in the package, banks and
    runs by their last two parts (the folders are the user's)."""
    if path is None:
        return None
    p = Path(path)
    if p.resolve().parent == (BASELINE_WEIGHTS.parent).resolve() or p.parts[-3:-1] == ("rslpf", "weights"):
        return f"rslpf/weights/{p.name}"
    if p.resolve().parent == BASELINE_WEIGHTS.resolve() or p.parts[-4:-1] == ("rslpf", "weights", "baselines"):
        return f"rslpf/weights/baselines/{p.name}"
    return "/".join(p.parts[-2:])


def training_command(train: dict) -> str:
    """The ``rslpf.baselines.train`` command line of a run's train config."""
    parts = [
        "python -m rslpf.baselines.train",
        f"--method {train['method']}",
        f"--train-bank {_shown(train['train_bank'])}",
        f"--val-bank {_shown(train['val_bank'])}",
        f"--out runs/{train['method']}",
    ]
    if train.get("init_from"):
        parts.append(f"--init-from {_shown(train['init_from'])}")
    if train.get("init_weights"):
        parts.append(f"--init-weights {_shown(train['init_weights'])}")
    if train.get("fine_tune"):
        parts.append("--fine-tune")
    parts += [
        "--steps " + " ".join(str(int(s)) for s in train["steps"]),
        "--minutes " + " ".join(f"{m:g}" for m in train["minutes"]),
        f"--batch-size {train['batch_size']}",
        f"--lr {train['lr']:g}",
        f"--seed {train['seed']}",
    ]
    if train.get("threads"):
        parts.append(f"--threads {train['threads']}")
    return " ".join(parts)


def check_run(run: str | Path) -> None:
    """RslpfError (one line) unless ``run`` is a finished ``rslpf.baselines.train`` run whose
    weights fit the shipping limit and whose checkpoint holds its training state."""
    run = Path(run)
    weights = run / "weights.pt"
    if not weights.is_file():
        raise RslpfError(f"{run}: no weights.pt (has its training finished?)")
    size = weights.stat().st_size
    if size > MAX_SHIPPED_BYTES:
        raise RslpfError(f"{weights}: {size} bytes exceeds the {MAX_SHIPPED_BYTES}-byte limit")
    checkpoint = run / "checkpoint.pt"
    require_training_state(checkpoint, load_checkpoint(checkpoint), ("state", "train_config"))


def ship(run: str | Path, dest: str | Path = BASELINE_WEIGHTS, machine: str = "2-core x86-64 CPU, no GPU") -> Path:
    """Check and copy a finished run's weights into ``dest``; write its JSON and the card."""
    run, dest = Path(run), Path(dest)
    check_run(run)
    weights = run / "weights.pt"
    size = weights.stat().st_size
    model, payload = load_baseline(weights)
    state = load_checkpoint(run / "checkpoint.pt")
    train = state["train_config"]
    history = state["state"]["history"]
    last = {h["stage"]: h for h in history}
    banks = {k: PairBank(train[k]).meta for k in ("train_bank", "val_bank")}
    meta = dict(
        method=model.method,
        bytes=size,
        precision=payload["meta"].get("precision"),
        sim_version=SIM_VERSION,
        parameters=model.parameter_counts(),
        command=training_command(train),
        machine=machine,
        init_from=_shown(train.get("init_from")),
        rslnet_modules=dict(model.rslnet_modules),
        stages=[
            {
                "stage": s,
                "steps": h["step"],
                "minutes": round(h["time_s"] / 60.0, 1),
                **{k: h[k] for k in h if k.startswith("val_")},
            }
            for s, h in last.items()
        ],
        train_bank={k: banks["train_bank"].get(k) for k in ("drives", "samples", "seed")},
        val_bank={k: banks["val_bank"].get(k) for k in ("drives", "samples", "seed")},
    )
    dest.mkdir(parents=True, exist_ok=True)
    out = dest / f"{model.method}.pt"
    with atomic_path(out) as tmp:
        shutil.copyfile(weights, tmp)
    write_report(dest / f"{model.method}.json", {**meta, "sha256": file_sha256(out)})
    card = model_card(dest)
    with atomic_open(dest / "README.md", "w") as f:
        f.write(card)
    return out


def model_card(dest: str | Path = BASELINE_WEIGHTS) -> str:
    """The Markdown card of every ``<method>.json`` in ``dest``."""
    metas = [json.loads(p.read_text()) for p in sorted(Path(dest).glob("*.json"))]
    lines = [
        "# Comparison methods (the paper's Table I)",
        "",
        "Weights of the learned comparison methods of `rslpf.baselines`, each trained on the CPU its card names",
        "with `python -m rslpf.baselines.train` on the same pair banks as RSL-Net (`../README.md`),",
        "and loaded by `benchmarks/compare.py`. **Trained on simulated data only** (simulator "
        f"version {metas[0]['sim_version'] if metas else SIM_VERSION}).",
        "Modules taken from RSL-Net (`--init-from`) stay frozen and are not trained again.",
        "",
        "| method | MB | stored | trained stages (steps, minutes) | modules from RSL-Net | "
        "val e_theta (deg) | val e_xy mean / median (m) |",
        "|---|---|---|---|---|---|---|",
    ]
    for m in metas:
        final = m["stages"][-1]
        stages = ", ".join(f"{s['stage']} ({s['steps']}, {s['minutes']:g})" for s in m["stages"])
        lines.append(
            f"| {m['method']} | {m['bytes'] / 1e6:.1f} | {m['precision']} | {stages} | "
            f"{', '.join(sorted(set(m['rslnet_modules'].values()))) or '-'} | "
            f"{final['val_e_theta_mean_deg']:.2f} | {final['val_e_xy_mean']:.2f} / {final['val_e_xy_median']:.2f} |"
        )
    lines += [
        "",
        "Validation: the held-out worlds of the validation bank, the methods' own heading and",
        "translation outputs, errors in the vehicle frame (``docs/design.md``). Minutes: elapsed training time",
        "summed over resumed runs, with the threads of the command (other jobs may have shared the cores).",
        "",
        "## Commands",
        "",
    ]
    for m in metas:
        lines += [f"- {m['method']} ({m['machine']}):", "", "  ```", f"  {m['command']}", "  ```", ""]
    if metas:
        tb, vb = metas[0]["train_bank"], metas[0]["val_bank"]
        lines += [
            f"Training worlds: {', '.join(tb['drives'] or ['?'])} ({tb['samples']} pairs); validation "
            f"worlds: {', '.join(vb['drives'] or ['?'])} ({vb['samples']} pairs).",
            "",
        ]
    return "\n".join(lines)


@cli_main
def main(argv: list[str] | None = None) -> int:
    p = ArgumentParser(prog="python -m rslpf.baselines.ship", description=__doc__.split("\n\n")[0])
    p.add_argument(
        "--run", required=True, nargs="+", type=existing_folder, help="finished rslpf.baselines.train run folder(s)"
    )
    p.add_argument("--dest", type=output_folder, default=str(BASELINE_WEIGHTS), help="folder of the shipped weights")
    p.add_argument("--machine", default="2-core x86-64 CPU, no GPU")
    a = p.parse_args(argv)
    for run in a.run:  # every run is checked before any is shipped
        check_run(run)
    for run in a.run:
        out = ship(run, a.dest, a.machine)
        print(f"wrote {out} ({out.stat().st_size / 1e6:.1f} MB)")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
