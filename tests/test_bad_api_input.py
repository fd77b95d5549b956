"""Bad input at the library's doors: Measurement.log_likelihood at non-finite poses, SensorModel's
argument checks, pair banks that are not banks, TrainConfig's fields, the drive-length cap."""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pytest
import torch
from bad_input_cases import write_bank
from tiny_net import TINY

from rslpf.data.drives import MAX_SIM_LENGTH_M, parse_drive_name
from rslpf.data.pairs import PairBank
from rslpf.errors import ConfigError, DataFormatError, ShapeError, UnknownDriveError
from rslpf.geometry import RasterGeoref
from rslpf.maps.satellite import SatelliteMap
from rslpf.net.rslnet import RSLNet
from rslpf.radar.scan import CartesianImage, RadarScan
from rslpf.sensor.measurement import Measurement
from rslpf.sensor.model import SensorModel
from rslpf.train import TrainConfig


# -- Measurement.log_likelihood ---------------------------------------------------------------
def peaked_measurement() -> Measurement:
    """A 41 x 41 surface (1 m cells) peaked 3 m east of the prior at (100, 200, 0.5); headings
    peaked at the prior's."""
    grid = np.arange(-20.0, 21.0)
    gx, gy = np.meshgrid(grid, grid)
    scores = -((gx - 3.0) ** 2 + gy**2) / 8.0
    headings = 0.5 + np.radians(np.arange(-10.0, 11.0))
    return Measurement.from_scores(
        np.array([100.0, 200.0, 0.5]), grid, grid, scores, headings, -((headings - 0.5) ** 2) / 1e-3
    )


class TestLogLikelihoodAtNonFinitePoses:
    def test_nan_and_inf_in_any_component_give_the_floor(self) -> None:
        m = peaked_measurement()
        good = np.array([103.0, 200.0, 0.5])
        poses = np.array([good] * 7)
        poses[1, 0] = np.nan
        poses[2, 1] = np.inf
        poses[3, 2] = np.nan  # today's bug: the heading became 1e9 rad and scored as a real angle
        poses[4, 2] = -np.inf
        poses[5] = np.nan
        poses[6, 2] = 0.5 + 2 * np.pi * 1e8  # finite but huge: wraps, as any angle does
        ll = m.log_likelihood(poses)
        assert np.all(np.isfinite(ll))
        np.testing.assert_allclose(ll[1:6], m.log_floor)
        assert ll[0] > m.log_floor + 5
        assert ll[6] > m.log_floor + 5

    def test_the_floor_is_what_a_pose_outside_the_search_space_gets(self) -> None:
        m = peaked_measurement()
        far = m.log_likelihood(np.array([[1e4, 1e4, 0.5 + np.pi]]))
        np.testing.assert_allclose(far, m.log_floor)

    def test_shapes_are_kept_and_nan_never_returned(self) -> None:
        m = peaked_measurement()
        poses = np.full((2, 3, 3), np.nan)
        assert m.log_likelihood(poses).shape == (2, 3)
        assert m.log_likelihood(np.array([103.0, 200.0, np.nan])).shape == ()

    @pytest.mark.parametrize("poses", [np.zeros((4, 2)), np.zeros(3)[None, None, :2], 5.0, [["a", "b", "c"]]])
    def test_wrong_shapes_and_types_are_one_shape_error(self, poses: object) -> None:
        with pytest.raises(ShapeError, match=r"poses: .*\(\.\.\., 3\)"):
            peaked_measurement().log_likelihood(poses)


# -- SensorModel's arguments ------------------------------------------------------------------
@pytest.fixture(scope="module")
def sensor() -> SensorModel:
    torch.manual_seed(0)
    return SensorModel(RSLNet(TINY))


def flat_map() -> SatelliteMap:
    g = RasterGeoref(0.0, 400.0, 0.5, 800, 800)
    return SatelliteMap(np.full((800, 800, 3), 0.5, np.float32), g, source="flat.tif")


def polar_scan() -> RadarScan:
    power = np.random.default_rng(1).random((400, 600)).astype(np.float32)
    return RadarScan(
        np.arange(400, dtype=np.int64) * 625,
        np.arange(400) * 2 * np.pi / 400,
        np.ones(400, bool),
        power,
        0.1728,
        0.0864,
    )


PRIOR = np.array([200.0, 200.0, 0.3])


class TestSensorModelArguments:
    @pytest.mark.parametrize(
        ("prior", "match"),
        [
            (np.array([200.0, 200.0]), r"prior_pose: shape \(2,\), expected shape \(3,\)"),
            (np.array([200.0, 200.0, 0.3, 1.0]), r"prior_pose: shape \(4,\), expected shape \(3,\)"),
            (np.zeros((1, 3)), r"prior_pose: shape \(1, 3\), expected shape \(3,\)"),
            (np.array([np.inf, 200.0, 0.3]), r"prior_pose: not finite \(inf at 0\)"),
            (np.array([200.0, 200.0, np.nan]), r"prior_pose: not finite \(nan at 2\)"),
            (None, r"prior_pose: got None, expected shape \(3,\)"),
            ("200, 200, 0", r"prior_pose: got str that is not numeric"),
        ],
    )
    def test_prior(self, sensor: SensorModel, prior: object, match: str) -> None:
        with pytest.raises(ShapeError, match=match):
            sensor.measure(polar_scan(), flat_map(), prior)

    @pytest.mark.parametrize("velocity", [np.zeros(2), np.zeros((1, 3)), "fast"])
    def test_velocity(self, sensor: SensorModel, velocity: object) -> None:
        with pytest.raises(ShapeError, match=r"velocity: .*expected \(3,\) = \(vx, vy, omega\) or None|velocity: got"):
            sensor.measure(polar_scan(), flat_map(), PRIOR, velocity)

    def test_non_finite_velocity_means_unknown(self, sensor: SensorModel) -> None:
        m = sensor.measure(polar_scan(), flat_map(), PRIOR, np.array([np.nan, 0.0, 0.0]))
        assert np.isfinite(m.pose).all()

    @pytest.mark.parametrize("satellite_map", [None, np.zeros((800, 800, 3)), "map.tif"])
    def test_not_a_map(self, sensor: SensorModel, satellite_map: object) -> None:
        with pytest.raises(ShapeError, match=r"satellite_map: got \w+, expected a map with a crop\(\) method"):
            sensor.measure(polar_scan(), satellite_map, PRIOR)

    def test_not_a_radar(self, sensor: SensorModel) -> None:
        with pytest.raises(ShapeError, match="radar must be a RadarScan or CartesianImage, got ndarray"):
            sensor.measure(np.zeros((64, 64)), flat_map(), PRIOR)

    def test_cartesian_of_the_wrong_size(self, sensor: SensorModel) -> None:
        with pytest.raises(ShapeError, match="the network needs 64 px"):
            sensor.measure(CartesianImage(np.zeros((32, 32), np.float32), 1.0), flat_map(), PRIOR)

    def test_batch_priors_must_be_one_per_radar(self, sensor: SensorModel) -> None:
        with pytest.raises(ShapeError, match=r"prior_poses: shape \(3,\), expected shape \(2, 3\)"):
            sensor.measure_batch([polar_scan(), polar_scan()], flat_map(), PRIOR)
        with pytest.raises(ShapeError, match=r"prior_poses: shape \(6,\), expected shape \(2, 3\)"):
            sensor.measure_batch([polar_scan(), polar_scan()], flat_map(), np.concatenate([PRIOR, PRIOR]))
        with pytest.raises(ShapeError, match=r"prior_poses: not finite \(inf at \(1, 0\)\)"):
            sensor.measure_batch([polar_scan(), polar_scan()], flat_map(), np.array([PRIOR, [np.inf, 0, 0]]))

    def test_batch_radars_and_velocities(self, sensor: SensorModel) -> None:
        with pytest.raises(ShapeError, match="radars: empty list"):
            sensor.measure_batch([], flat_map(), np.zeros((0, 3)))
        with pytest.raises(ShapeError, match="radars: got RadarScan, expected a list"):
            sensor.measure_batch(polar_scan(), flat_map(), PRIOR[None])
        with pytest.raises(ShapeError, match="velocities: got 1 entries, expected None or 2 entries"):
            sensor.measure_batch([polar_scan(), polar_scan()], flat_map(), np.array([PRIOR, PRIOR]), [None])

    def test_good_batch_still_measures(self, sensor: SensorModel) -> None:
        out = sensor.measure_batch([polar_scan()] * 2, flat_map(), np.array([PRIOR, PRIOR]), [None, np.zeros(3)])
        assert len(out) == 2 and all(np.isfinite(m.pose).all() for m in out)


# -- pair banks -------------------------------------------------------------------------------
class TestPairBankFiles:
    def test_truncated_garbage_and_not_a_bank(self, tmp_path: Path) -> None:
        write_bank(tmp_path / "good.npz", 4, 0)
        data = (tmp_path / "good.npz").read_bytes()
        (tmp_path / "truncated.npz").write_bytes(data[: len(data) // 3])
        (tmp_path / "garbage.npz").write_bytes(b"\x00\x01 not an archive" * 50)
        (tmp_path / "empty.npz").write_bytes(b"")
        np.savez(tmp_path / "other.npz", a=np.zeros(3))
        np.save(tmp_path / "array.npy", np.zeros(3))
        cases = {
            "truncated.npz": "not a readable pair bank (.npz)",
            "garbage.npz": "no .npz (zip) or .npy header",
            "empty.npz": "not a readable pair bank (.npz)",
            "other.npz": "not a pair bank: no radar, satellite",
            "array.npy": "a single .npy array, not a pair bank",
            "missing.npz": "no pair bank here",
        }
        for name, fragment in cases.items():
            with pytest.raises(DataFormatError) as info:
                PairBank(tmp_path / name)
            message = str(info.value)
            assert fragment in message and name in message and "\n" not in message
            assert "allow_pickle" not in message
        assert len(PairBank(tmp_path / "good.npz")) == 4

    def test_a_folder_and_empty_arrays(self, tmp_path: Path) -> None:
        with pytest.raises(DataFormatError, match="a folder, not a pair bank file"):
            PairBank(tmp_path)
        meta = json.dumps({"config": {}})
        empty = {k: np.zeros((0, 2)) for k in ("radar", "satellite", "prior_heading", "true_heading", "offset")}
        np.savez(tmp_path / "empty_rows.npz", meta=np.array(meta), **empty)
        with pytest.raises(DataFormatError, match="disagree or are empty"):
            PairBank(tmp_path / "empty_rows.npz")


# -- TrainConfig ------------------------------------------------------------------------------
class TestTrainConfig:
    @pytest.mark.parametrize(
        ("field", "value", "match"),
        [
            ("batch_size", 0, "TrainConfig.batch_size: 0"),
            ("lr", 0.0, "TrainConfig.lr: 0.0"),
            ("lr", math.nan, "TrainConfig.lr: nan"),
            ("train_headings", 1, "TrainConfig.train_headings: 1"),
            ("val_every", 0, "TrainConfig.val_every: 0"),
            ("steps", {"rotation": -1, "generator": 1, "end_to_end": 1}, r"TrainConfig.steps\['rotation'\]: -1"),
            ("minutes", {"rotation": 1.0}, "TrainConfig.minutes"),
            ("steps", {"rotation": 0, "generator": 0, "end_to_end": 0}, "nothing would be trained"),
            ("device", "banana", "TrainConfig.device: 'banana' is not a torch device"),
        ],
    )
    def test_bad_fields(self, field: str, value: object, match: str) -> None:
        with pytest.raises(ConfigError, match=match):
            TrainConfig(train_bank="t.npz", val_bank="v.npz", out="run", **{field: value})


# -- the drive-length cap ---------------------------------------------------------------------
class TestDriveLength:
    def test_caps_and_their_edges(self) -> None:
        for kind, cap in MAX_SIM_LENGTH_M.items():
            assert parse_drive_name(f"{kind}:5:{cap:.0f}").length_m == cap
            with pytest.raises(ConfigError, match=f"exceeds the {cap:g} m cap of a simulated {kind} drive"):
                parse_drive_name(f"{kind}:5:{cap + 1:.0f}")
        with pytest.raises(ConfigError, match="drive length 1e\\+07 m exceeds the 15000 m cap"):
            parse_drive_name("urban:1:1e7")

    @pytest.mark.parametrize("name", ["urban:1:inf", "highway:1:-inf"])
    def test_non_finite_lengths(self, name: str) -> None:
        with pytest.raises((ConfigError, UnknownDriveError), match="must be"):
            parse_drive_name(name)

    @pytest.mark.parametrize("name", ["urban:1:nan", "urban:1:-5", "urban:1:0"])
    def test_non_positive_lengths(self, name: str) -> None:
        with pytest.raises(UnknownDriveError, match="LENGTH_M > 0"):
            parse_drive_name(name)

    def test_the_length_argument_is_capped_too(self) -> None:
        with pytest.raises(ConfigError, match="drive length inf m"):
            parse_drive_name("urban:1", length_m=math.inf)
        with pytest.raises(ConfigError, match="exceeds the 40000 m cap"):
            parse_drive_name("highway:1", length_m=1e6)
        assert parse_drive_name("urban:1", length_m=1200).name == "urban:1:1200"
