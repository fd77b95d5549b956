"""The simulator renders what its golden digests pin for the current SIM_VERSION."""

from __future__ import annotations

import json

import pytest
from golden_digests import CASES, compare_arrays, compare_case, golden_path, render_case

from rslpf.sim import SIM_VERSION


def test_digests_exist_for_this_version() -> None:
    path = golden_path(SIM_VERSION)
    assert path.is_file(), (
        f"no golden digests for SIM_VERSION {SIM_VERSION}: run python tests/golden_digests.py --write"
    )


@pytest.mark.parametrize("case", CASES, ids=[f"{k}:{s}" for k, s, *_ in CASES])
def test_simulator_renders_its_golden_digests(case) -> None:
    want = json.loads(golden_path(SIM_VERSION).read_text())["cases"]
    kind, seed, length, frames = case
    name = f"{kind}:{seed}:{int(length)}"
    mismatches = compare_case(name, render_case(kind, seed, length, frames), want[name])
    assert not mismatches, "; ".join(f"{m.where}: {m.why}" for m in mismatches)


def test_compare_tolerates_a_few_flipped_pixels_but_not_a_change() -> None:
    import numpy as np
    from golden_digests import array_digest

    rng = np.random.default_rng(0)
    a = rng.integers(0, 256, (400, 300), dtype=np.uint8)
    b = a.copy()
    b[17, 5] += 1  # another CPU's rounding: one pixel, one level
    assert compare_arrays("x", array_digest(b), array_digest(a)) == []
    c = a.copy()
    c[:, :40] = 0  # a real change
    assert compare_arrays("x", array_digest(c), array_digest(a))
    d = a.copy()
    d[100:110, 50:80] = 255  # a small real change: a few rows, one block
    assert compare_arrays("x", array_digest(d), array_digest(a))
