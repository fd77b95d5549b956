"""benchmarks/radar_calibration.py: candidates parse strictly, scenes carry their traffic, and an undefined ratio
never wins."""

from __future__ import annotations

import argparse
import math
import sys
from pathlib import Path

import numpy as np
import pytest

from rslpf.sim.traffic import TrafficConfig

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "benchmarks"))

import radar_calibration as rc  # noqa: E402


def test_candidates_parse_to_settings() -> None:
    assert rc.candidate("") == {}
    assert rc.candidate("gain_db=68, range_exponent=0.2") == {"gain_db": 68.0, "range_exponent": 0.2}
    for text in ("gain_db=1,gain_db=2", "bins=3", "gain_db"):
        with pytest.raises(argparse.ArgumentTypeError):
            rc.candidate(text)


def test_a_candidate_may_set_the_scenes_traffic() -> None:
    settings = rc.candidate("gain_db=68,traffic_per_km=20")
    assert rc.split_scene(settings) == ({"gain_db": 68.0}, 20.0)
    assert rc.split_scene({"gain_db": 68.0}) == ({"gain_db": 68.0}, TrafficConfig().density_per_km)


def test_procedural_worlds_are_scored_among_their_traffic() -> None:
    from rslpf.sim.world import generate_world

    world = generate_world("urban", 3, route_length_m=600.0)
    busy = rc.world_traffic(world, 40.0, np.random.default_rng(0))
    quiet = rc.world_traffic(world, 5.0, np.random.default_rng(0))
    assert len(busy) > 3 * len(quiet) > 0


def test_loss_terms() -> None:
    assert rc._sq_log(1.0) == 0.0
    assert rc._sq_log(math.e) == pytest.approx(1.0)
    assert rc._sq_log(0.0) == pytest.approx(math.log(1e-6) ** 2)  # floored, finite
    # a statistic that is undefined (no strong return: NaN median range) or a real value of 0
    assert rc._sq_log(float("nan")) == math.inf
    assert rc._sq_log(rc._ratio(1.0, 0.0)) == math.inf
    rows = [{"loss": rc._sq_log(float("nan"))}, {"loss": 3.0}]
    assert min(rows, key=lambda r: r["loss"])["loss"] == 3.0
