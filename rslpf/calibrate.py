"""Calibrate the sensor model's temperatures on validation worlds: ``python -m rslpf.calibrate``.

The network's surface and rotation probabilities are sharpened or broadened as p ** (1 / T);
T_xy and T_theta are chosen to minimise the negative log-likelihood of the true offset and
heading on a validation bank (worlds never used for training or testing). Reported before
and after: how often the truth falls inside the 68% and 95% highest-density regions.
"""

from __future__ import annotations

import json
from dataclasses import asdict

from .cache import write_report
from .cli import ArgumentParser, cli_main, existing_file, output_file, positive_int
from .data.arguments import heading_mode_argument
from .data.bank import check_bank_fits
from .data.pairs import PairBank
from .net.rescore import HEADING_MODE_HELP
from .sensor.calibration import calibrate, collect, coverage, fit_temperature
from .sensor.model import SensorModel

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
    return p


@cli_main
def main(argv: list[str] | None = None) -> int:
    a = _parser().parse_args(argv)
    bank = PairBank(a.val_bank)
    sensor = SensorModel.pretrained(a.weights, heading_mode=a.heading_mode, map_kind=bank.config.map_kind)
    check_bank_fits(bank, sensor.config)
    cal, report = calibrate(sensor, bank, a.samples)
    report["calibration"] = asdict(cal)
    print(json.dumps(report, indent=2))
    if a.out:
        write_report(a.out, report)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
