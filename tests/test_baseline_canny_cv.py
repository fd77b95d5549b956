"""Canny + cost volume baseline: recovers a known SE(2) offset on a structured synthetic pair."""

from __future__ import annotations

import json
from pathlib import Path

import cv2
import numpy as np
import pytest

from rslpf.baselines.canny_cv import (
    CannyCVConfig,
    CannyCVSetting,
    correlate_shifts,
    install_tuned,
    localise,
    setting_from_dict,
    tuned_settings,
)
from rslpf.data.pairs import shift_image
from rslpf.errors import ConfigError
from rslpf.radar.scan import rotate_north_up


def test_correlation_shift_sign() -> None:
    rng = np.random.default_rng(0)
    fixed = cv2.GaussianBlur(rng.random((64, 64)).astype(np.float32), (0, 0), 1.0)
    fixed -= fixed.mean()
    moving = np.roll(fixed, (-5, 7), axis=(0, 1))  # fixed[p + (5, -7)] = moving[p]
    corr = correlate_shifts(fixed, moving[None], 10)
    i, j = np.unravel_index(np.argmax(corr[0]), corr[0].shape)
    assert (i - 10, j - 10) == (5, -7)


def test_recovers_offset_and_heading() -> None:
    n, res = 128, 1.0
    scene = np.zeros((n, n), np.float32)  # a north-up scene of "walls"
    for r0, c0, r1, c1 in [(20, 30, 60, 34), (70, 20, 74, 90), (90, 60, 120, 64), (30, 80, 34, 110)]:
        scene[r0:r1, c0:c1] = 1.0
    true_heading, d = 0.4, np.array([6.0, -9.0])
    # The radar is centred on the vehicle: the scene shifted by -d, then rotated into forward-up.
    centred = shift_image(scene, -d, res)
    # Forward-up is north-up rotated back, clockwise by heading - pi/2.
    radar = cv2.warpAffine(
        centred,
        cv2.getRotationMatrix2D(((n - 1) / 2, (n - 1) / 2), np.degrees(np.pi / 2 - true_heading), 1),
        (n, n),
    )
    np.testing.assert_allclose(rotate_north_up(radar, true_heading)[40:90, 40:90], centred[40:90, 40:90], atol=0.5)
    result = localise(radar, scene[None].repeat(3, 0), true_heading - 0.15, res, CannyCVConfig())
    np.testing.assert_allclose(result.offset, d, atol=1.5)
    assert abs(result.heading - true_heading) < np.radians(2.0)


def test_default_search_space_is_rslnets() -> None:
    """Compared over the same offsets as RSL-Net's CPU default (64 px at 1.3 m/px)."""
    from rslpf.net.config import get_config

    assert CannyCVConfig().search_radius_m == get_config("cpu").correlation.search_radius_m


@pytest.mark.parametrize("kind, name", [("imagery", "canny_cv_check.json"), ("osm", "canny_cv_check_osm.json")])
def test_the_tuned_settings_are_those_the_check_chose(kind: str, name: str) -> None:
    record = json.loads((Path(__file__).resolve().parents[1] / "benchmarks" / "results" / name).read_text())
    assert tuned_settings()[kind] == setting_from_dict(record)


def test_installing_a_tuned_setting_keeps_the_other_kinds(tmp_path: Path) -> None:
    path = tmp_path / "tuned.json"
    shipped = tuned_settings()
    install_tuned("imagery", shipped["imagery"], "first", path)
    mine = CannyCVSetting(CannyCVConfig(blur_sigma_px=2.0), 64, 2.0, ("urban:2001",))
    install_tuned("osm", mine, "second", path)
    assert tuned_settings(path) == {"imagery": shipped["imagery"], "osm": mine}
    assert json.loads(path.read_text())["osm"]["command"] == "second"


BAD_TUNED_FILES = [
    "{not json",
    '{"osm": {"size": 64}}',
    '{"osm": {"config": {}, "size": 64, "resolution": 1.0, "tuned_on": "urban:2001"}}',
    '["imagery"]',
]


@pytest.mark.parametrize("text", BAD_TUNED_FILES)
def test_a_bad_tuned_settings_file_is_one_config_error(tmp_path: Path, text: str) -> None:
    path = tmp_path / "tuned.json"
    path.write_text(text)
    with pytest.raises(ConfigError, match="tuned.json: not a file of tuned Canny"):
        tuned_settings(path)
    with pytest.raises(ConfigError, match="absent.json"):
        tuned_settings(tmp_path / "absent.json")
