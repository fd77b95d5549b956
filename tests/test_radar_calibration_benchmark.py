"""benchmarks/radar_calibration.py: candidates parse strictly and an undefined ratio never wins."""

from __future__ import annotations

import argparse
import math
import sys
from pathlib import Path

import pytest

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "benchmarks"))

import radar_calibration as rc  # noqa: E402


def test_candidates_parse_to_settings() -> None:
    assert rc.candidate("") == {}
    assert rc.candidate("gain_db=68, range_exponent=0.2") == {"gain_db": 68.0, "range_exponent": 0.2}
    for text in ("gain_db=1,gain_db=2", "bins=3", "gain_db"):
        with pytest.raises(argparse.ArgumentTypeError):
            rc.candidate(text)


def test_loss_terms() -> None:
    assert rc._sq_log(1.0) == 0.0
    assert rc._sq_log(math.e) == pytest.approx(1.0)
    assert rc._sq_log(0.0) == pytest.approx(math.log(1e-6) ** 2)  # floored, finite
    # a statistic that is undefined (no strong return: NaN median range) or a real value of 0
    assert rc._sq_log(float("nan")) == math.inf
    assert rc._sq_log(rc._ratio(1.0, 0.0)) == math.inf
    rows = [{"loss": rc._sq_log(float("nan"))}, {"loss": 3.0}]
    assert min(rows, key=lambda r: r["loss"])["loss"] == 3.0
