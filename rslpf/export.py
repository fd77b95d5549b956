"""Ship a trained RSL-Net: ``python -m rslpf.export --run RUN_DIR --val-bank BANK``.

Loads ``RUN_DIR/checkpoint.pt`` (a finished training run), calibrates its temperatures on the
validation bank, and writes half-precision inference weights with their provenance (command,
data seeds, simulator version, steps, time, validation figures, calibration) plus a model
card (``README.md`` beside them).
"""

from __future__ import annotations

import argparse
import json
from dataclasses import asdict
from pathlib import Path

from .cache import atomic_open, write_report
from .cli import ArgumentParser, cli_main, existing_file, existing_folder, output_file
from .data.arguments import heading_mode_argument
from .data.bank import check_bank_fits
from .data.pairs import PairBank
from .errors import ConfigError
from .net.checkpoint import export_weights, file_sha256, load_model, require_training_state
from .net.rescore import DEFAULT_HEADING_MODE, HeadingMode
from .sensor.calibration import calibrate
from .sensor.model import DEFAULT_WEIGHTS, SensorModel
from .sim import SIM_VERSION
from .training.trainer import STAGE_MODULES

__all__ = ["main", "model_card", "weights_file"]


def model_card(meta: dict) -> str:
    """Markdown model card from the weights' metadata."""
    hist = meta["history"]
    last = {h["stage"]: h for h in hist}
    lines = [
        f"# {meta['name']}",
        "",
        "RSL-Net (rotation selector h, generator g, U-Net embeddings e_A/e_B, FFT correlation p) in the",
        f"`{meta['net_config']['name']}` configuration: {meta['net_config']['image_size']} px at "
        f"{meta['net_config']['resolution']} m/px, heading search +-22.5 deg at 1 deg, (x, y) search "
        f"+-{meta['net_config']['correlation']['search_radius_m']:.1f} m. {meta['parameters']:,} parameters, "
        "stored in half precision.",
        "",
        f"Its map input: {_map_input(meta['net_config'])}.",
        "",
        f"**Trained on simulated data only** (rslpf's simulated worlds rendered as {_map_words(meta)} and",
        f"as Navtech radar, simulator version {meta['sim_version']}). It has never seen a real radar scan or",
        "a real map; expect a domain gap on real data.",
        "",
        "## How it was made",
        "",
        "```",
        *meta["commands"],
        "```",
        "",
        f"- training worlds: {', '.join(meta['train_bank']['drives'])} ({meta['train_bank']['samples']} pairs)",
        f"- validation worlds: {', '.join(meta['val_bank']['drives'])} ({meta['val_bank']['samples']} pairs)",
        "- stages (steps, minutes): " + ", ".join(_stage_budget(s, last[s], meta["train_config"]) for s in last),
        f"- machine: {meta['machine']}",
        *_training_choices(meta["train_config"]),
        *(f"- {note}" for note in meta.get("notes", [])),
        "",
        "## Validation (held-out worlds, full heading grid, argmax)",
        "",
        "| after stage | e_theta mean (deg) | e_xy mean (m) | e_xy median (m) |",
        "|---|---|---|---|",
        *(
            f"| {s} | {h['val_e_theta_mean_deg']:.2f} | {h['val_e_xy_mean']:.2f} | {h['val_e_xy_median']:.2f} |"
            for s, h in last.items()
        ),
        "",
        *_heading_modes(meta),
    ]
    return "\n".join(lines)


def _map_input(net: dict) -> str:
    """The weights' map input in words."""
    if net.get("map_kind", "imagery") == "osm":
        return "an OpenStreetMap raster with the channels " + ", ".join(f"`{c}`" for c in net.get("map_channels", ()))
    return f"overhead imagery ({net.get('satellite_channels', 3)} bands)"


def _map_words(meta: dict) -> str:
    kind = meta["net_config"].get("map_kind", "imagery")
    return "OpenStreetMap maps (with OSM's errors, rslpf.sim.osm_map)" if kind == "osm" else "satellite imagery"


def _heading_modes(meta: dict) -> list[str]:
    """Per heading mode: validation errors of the argmax estimates, temperatures, coverage."""
    reports = meta.get("calibration_reports") or {"argmax": meta["calibration_report"]}
    default = HeadingMode.parse(meta.get("heading_mode", meta.get("heading_candidates", 0)))
    lines = [
        "## Heading modes (validation worlds)",
        "",
        f"Default: `{default.key}`, {default.describe()} (`SensorModel.pretrained(heading_mode=...)` picks another).",
        "",
        "| heading mode | e_theta mean / median (deg) | e_xy mean / median (m) | T_xy | T_theta |",
        "|---|---|---|---|---|",
    ]
    for k, r in reports.items():
        errs = (
            (
                f"{r['e_theta_mean_deg']:.2f} / {r['e_theta_median_deg']:.2f} | {r['e_xy_mean']:.2f} / "
                f"{r['e_xy_median']:.2f}"
            )
            if "e_xy_mean" in r
            else "- | -"
        )
        temps = f"{r['temperature_xy']:.3f} | {r['temperature_theta']:.3f}"
        lines.append(f"| `{HeadingMode.parse(k).key}` | {errs} | {temps} |")
    lines += [
        "",
        "Share of validation pairs whose truth lies in the highest-density region, before and after the temperatures:",
        "",
        "| heading mode | | 68% region | 95% region |",
        "|---|---|---|---|",
    ]
    for k, r in reports.items():
        for key, what in (("xy", "x, y"), ("theta", "heading")):
            for when in ("before", "after"):
                c = r[f"{key}_{when}"]
                lines.append(f"| `{HeadingMode.parse(k).key}` | {what} {when} | {c['in_68']:.2f} | {c['in_95']:.2f} |")
    lines.append("")
    return lines


def _stage_budget(stage: str, last: dict, train: dict) -> str:
    """A stage's steps and minutes, or where its modules came from when it ran no step."""
    taken = set(STAGE_MODULES[stage]) <= set(train.get("init_modules") or ())
    if last["step"] == 0 and taken and train.get("init_from"):
        return f"{stage}: taken from {train['init_from']}"
    return f"{stage}: {last['step']} steps, {last['time_s'] / 60:.1f} min"


def _training_choices(train: dict) -> list[str]:
    """Where the run departs from the paper's plain recipe, in words."""
    lines = [
        f"- headings per training sample: {train.get('train_headings', 11)} of the grid (the true one, "
        "its near neighbours and random others)"
    ]
    nll = train.get("rotation_nll_weight", 0.0)
    if nll:
        lines.append(f"- rotation stage: the paper's L1 loss plus {nll} x -log alpha at the true heading")
    scale = train.get("pretrained_lr_scale", 1.0)
    if scale == 0:
        lines.append(
            "- end to end: h and g frozen after their pre-training; e_A, e_B and the temperature "
            "learn from the translation L1 loss alone"
        )
    elif scale != 1:
        lines.append(f"- end to end: h and g at {scale} x the learning rate of e_A and e_B")
    return lines


def weights_file(text: str) -> Path:
    """An ``output_file`` whose name ends in .pt (its provenance goes beside it as <stem>.json)."""
    path = output_file(text)
    if path.suffix.lower() != ".pt":
        raise argparse.ArgumentTypeError(f"{text!r}: weights are written as a .pt file; name it *.pt")
    return path


def _parser() -> ArgumentParser:
    """The command line; every option is checked while parsing (``rslpf.cli``'s validators)."""
    p = ArgumentParser(prog="python -m rslpf.export", description=__doc__.split("\n\n")[0])
    p.add_argument("--run", required=True, type=existing_folder, help="training run folder (with checkpoint.pt)")
    p.add_argument("--val-bank", required=True, type=existing_file, help="pair bank of validation worlds")
    p.add_argument("--out", type=weights_file, default=str(DEFAULT_WEIGHTS), help="the weights to write (*.pt)")
    p.add_argument("--name", default="rslnet_cpu")
    p.add_argument(
        "--card",
        type=output_file,
        default=None,
        help="model card (default: README.md beside the default weights, else <out>.md)",
    )
    p.add_argument("--machine", default="2-core x86-64 CPU, no GPU")
    p.add_argument("--command", action="append", default=[], help="command that made the data/weights (repeat)")
    p.add_argument("--note", action="append", default=[], help="a line for the model card (repeat)")
    p.add_argument(
        "--heading-modes",
        nargs="+",
        type=heading_mode_argument,
        default=[DEFAULT_HEADING_MODE.key],
        help="heading modes to calibrate (argmax, topK, argmax+volume, topK+volume); the first is the weights' default",
    )
    return p


@cli_main
def main(argv: list[str] | None = None) -> int:
    a = _parser().parse_args(argv)
    out = Path(a.out)
    default_card = out.parent / "README.md" if out.name == DEFAULT_WEIGHTS.name else out.with_suffix(".md")
    card = Path(a.card) if a.card else default_card
    if a.card is None:  # the default card's place must be writable too
        try:
            output_file(str(card))
        except argparse.ArgumentTypeError as exc:
            raise ConfigError(f"--card (default): {exc}") from None
    checkpoint = Path(a.run) / "checkpoint.pt"
    model, data = load_model(checkpoint)
    require_training_state(checkpoint, data)
    if data["state"]["stage"] < 3:
        raise ConfigError(f"{a.run}: training has not finished all three stages (stage {data['state']['stage']})")
    train_cfg = data["train_config"]
    banks = {k: PairBank.open(train_cfg[k]) for k in ("train_bank", "val_bank")}
    val = PairBank(a.val_bank)
    check_bank_fits(val, model.config)
    modes = list(dict.fromkeys(a.heading_modes))
    fitted = {k: calibrate(SensorModel(model, heading_mode=k), val) for k in modes}
    meta = dict(
        name=a.name,
        sim_version=banks["train_bank"].meta.get("sim_version") or SIM_VERSION,
        radar_settings=banks["train_bank"].meta.get("radar_settings"),  # None: the simulator's radar
        net_config=model.config.to_dict(),
        train_config=train_cfg,
        history=data["state"]["history"],
        heading_mode=modes[0],
        calibrations={k: asdict(c) for k, (c, _) in fitted.items()},
        calibration_reports={k: r for k, (_, r) in fitted.items()},
        parameters=model.parameter_counts()["total"],
        machine=a.machine,
        commands=a.command,
        notes=a.note,
        train_bank=dict(
            samples=banks["train_bank"].meta["samples"],
            seed=banks["train_bank"].meta["seed"],
            # with the drives of the weights the run started from (--init-from), which the checkpoint records
            drives=((data.get("meta") or {}).get("train_bank") or {}).get("drives")
            or banks["train_bank"].meta["drives"],
        ),
        val_bank={k: banks["val_bank"].meta[k] for k in ("drives", "samples", "seed")},
    )
    export_weights(model, out, meta)
    with atomic_open(card, "w") as f:
        f.write(model_card(meta))
    write_report(out.with_suffix(".json"), {**meta, "sha256": file_sha256(out)})
    print(f"wrote {out} ({out.stat().st_size / 1e6:.1f} MB) and its model card")
    print(json.dumps(meta["calibration_reports"], indent=2))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
