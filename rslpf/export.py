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
from .cli import ArgumentParser, cli_main, existing_file, existing_folder, output_file, weights_file
from .data.arguments import heading_mode_argument
from .data.bank import check_bank_fits
from .data.pairs import PairBank
from .errors import ConfigError
from .net.checkpoint import export_weights, file_sha256, load_model, require_training_state
from .net.rescore import DEFAULT_HEADING_MODE
from .sensor.calibration import calibrate
from .sensor.model import DEFAULT_WEIGHTS, SensorModel
from .sim import SIM_VERSION
from .training.card import model_card

__all__ = ["main", "model_card", "weights_file"]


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
