"""Calibrate the sensor model's temperatures on validation worlds: ``python -m rslpf.calibrate``.

The network's surface and rotation probabilities are sharpened or broadened as p ** (1 / T);
T_xy and T_theta are chosen to minimise the negative log-likelihood of the true offset and
heading on a validation bank (worlds never used for training or testing). Reported before
and after: how often the truth falls inside the 68% and 95% highest-density regions.
"""

from __future__ import annotations

import json
from dataclasses import asdict
from pathlib import Path

from .cache import atomic_open, write_report
from .cli import ArgumentParser, cli_main, existing_file, output_file, positive_int, weights_file
from .data.arguments import heading_mode_argument
from .data.bank import check_bank_fits
from .data.pairs import PairBank
from .errors import ConfigError
from .net.checkpoint import file_sha256, load_checkpoint, save_checkpoint
from .net.rescore import HEADING_MODE_HELP
from .sensor.calibration import calibrate, collect, coverage, fit_temperature
from .sensor.model import DEFAULT_WEIGHTS, WEIGHTS_FOR_MAP, SensorModel
from .training.card import model_card

__all__ = ["calibrate", "collect", "coverage", "fit_temperature", "main"]


def _parser() -> ArgumentParser:
    """The command line; every option is checked while parsing (``rslpf.cli``'s validators)."""
    p = ArgumentParser(prog="python -m rslpf.calibrate", description=__doc__.split("\n\n")[0])
    p.add_argument(
        "--weights",
        type=existing_file,
        default=None,
        help="checkpoint to calibrate (default: the shipped weights for the bank's map kind)",
    )
    p.add_argument("--val-bank", required=True, type=existing_file, help="pair bank of validation worlds")
    p.add_argument("--samples", type=positive_int, default=400, help="validation pairs to use (>= 1)")
    p.add_argument("--heading-mode", type=heading_mode_argument, default=None, help=HEADING_MODE_HELP)
    p.add_argument("--out", type=output_file, default=None, help="write the report as JSON here")
    p.add_argument(
        "--store",
        type=weights_file,
        default=None,
        help="write the weights with this calibration added here (*.pt; may be the weights themselves)",
    )
    p.add_argument("--make-default", action="store_true", help="with --store: this mode becomes the default")
    p.add_argument("--note", action="append", default=[], help="with --store: a line for the model card (repeat)")
    return p


def store_calibration(
    source: Path, out: Path, mode: str, cal: dict, report: dict, make_default: bool, notes: list[str] | None = None
) -> Path:
    """Write the checkpoint ``source`` to ``out`` with ``cal`` / ``report`` as heading mode
    ``mode``'s calibration (and, with ``make_default``, as its default mode), ``notes`` added to
    its model card's; the provenance JSON (meta + sha256) and the model card beside it. Returns
    the card's path."""
    data = load_checkpoint(source)
    meta = dict(data.get("meta") or {})
    kept = list(meta.get("notes") or [])
    meta["notes"] = kept + [n for n in notes or () if n not in kept]
    meta["calibrations"] = {**(meta.get("calibrations") or {}), mode: cal}
    meta["calibration_reports"] = {**(meta.get("calibration_reports") or {}), mode: report}
    if make_default:
        meta["heading_mode"] = mode
    save_checkpoint(out, {**data, "meta": meta})
    card = out.parent / "README.md" if out.name == DEFAULT_WEIGHTS.name else out.with_suffix(".md")
    with atomic_open(card, "w") as f:
        f.write(model_card(meta))
    write_report(out.with_suffix(".json"), {**meta, "sha256": file_sha256(out)})
    return card


@cli_main
def main(argv: list[str] | None = None) -> int:
    a = _parser().parse_args(argv)
    if (a.make_default or a.note) and not a.store:
        raise ConfigError("--make-default and --note need --store")
    bank = PairBank(a.val_bank)
    sensor = SensorModel.pretrained(a.weights, heading_mode=a.heading_mode, map_kind=bank.config.map_kind)
    check_bank_fits(bank, sensor.config)
    cal, report = calibrate(sensor, bank, a.samples)
    report["calibration"] = asdict(cal)
    print(json.dumps(report, indent=2))
    if a.out:
        write_report(a.out, report)
    if a.store:
        source = Path(a.weights) if a.weights else WEIGHTS_FOR_MAP[bank.config.map_kind]
        fitted = {k: v for k, v in report.items() if k != "calibration"}
        key = sensor.heading_mode.key
        card = store_calibration(source, Path(a.store), key, asdict(cal), fitted, a.make_default, a.note)
        print(f"wrote {a.store} with the {sensor.heading_mode.key} calibration, its provenance and {card}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
