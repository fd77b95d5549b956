"""Conventions of rslpf.geometry: SE(2) algebra and the pixel maps (``docs/design.md``, Conventions)."""

from __future__ import annotations

import cv2
import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from rslpf.errors import ShapeError
from rslpf.geometry import (
    RasterGeoref,
    compose,
    crop_pixel_from_world,
    crop_world_from_pixel,
    image_centre,
    inverse,
    north_up_rotation_deg,
    radar_pixel_from_vehicle,
    relative,
    transform_points,
    vehicle_frame_errors,
    vehicle_from_radar_pixel,
    wrap_angle,
)
from rslpf.radar.scan import rotate_north_up

coord = st.floats(-1e4, 1e4, allow_nan=False)
angle = st.floats(-20.0, 20.0, allow_nan=False)
pose = st.tuples(coord, coord, angle).map(np.array)


class TestWrap:
    def test_interval_is_half_open(self) -> None:
        assert wrap_angle(np.pi) == pytest.approx(np.pi)
        assert wrap_angle(-np.pi) == pytest.approx(np.pi)
        assert wrap_angle(3 * np.pi) == pytest.approx(np.pi)
        assert wrap_angle(0.0) == 0.0

    @given(angle)
    def test_range_and_equivalence(self, a: float) -> None:
        w = float(wrap_angle(a))
        assert -np.pi < w <= np.pi
        assert np.cos(w) == pytest.approx(np.cos(a), abs=1e-9)
        assert np.sin(w) == pytest.approx(np.sin(a), abs=1e-9)


class TestSE2:
    @given(pose, pose)
    def test_relative_round_trip(self, a: np.ndarray, b: np.ndarray) -> None:
        back = compose(a, relative(a, b))
        np.testing.assert_allclose(back[:2], b[:2], atol=1e-6)
        assert float(wrap_angle(back[2] - b[2])) == pytest.approx(0.0, abs=1e-9)

    @given(pose)
    def test_inverse_is_identity(self, a: np.ndarray) -> None:
        np.testing.assert_allclose(compose(a, inverse(a)), 0.0, atol=1e-6)

    @given(pose, pose, pose)
    def test_associative(self, a: np.ndarray, b: np.ndarray, c: np.ndarray) -> None:
        left, right = compose(compose(a, b), c), compose(a, compose(b, c))
        np.testing.assert_allclose(left[:2], right[:2], atol=1e-5)
        assert float(wrap_angle(left[2] - right[2])) == pytest.approx(0.0, abs=1e-9)

    def test_batched_broadcasting(self) -> None:
        rng = np.random.default_rng(0)
        a, b = rng.normal(size=(5, 3)), rng.normal(size=(1, 3))
        assert compose(a, b).shape == (5, 3)
        np.testing.assert_allclose(compose(a, b)[3], compose(a[3], b[0]))

    def test_points_follow_the_pose(self) -> None:
        T_world_vehicle = np.array([10.0, 5.0, np.pi / 2])  # heading north
        # 1 m forward of a north-facing vehicle is 1 m north; 1 m left is 1 m west.
        np.testing.assert_allclose(transform_points(T_world_vehicle, [1.0, 0.0]), [10.0, 6.0])
        np.testing.assert_allclose(transform_points(T_world_vehicle, [0.0, 1.0]), [9.0, 5.0])

    def test_bad_shape(self) -> None:
        with pytest.raises(ShapeError):
            compose(np.zeros(2), np.zeros(3))


class TestErrors:
    def test_heading_east_vehicle(self) -> None:
        truth = np.array([100.0, 200.0, 0.0])
        est = np.array([103.0, 198.0, 0.1])
        np.testing.assert_allclose(vehicle_frame_errors(est, truth), [3.0, -2.0, 0.1])

    def test_heading_north_vehicle(self) -> None:
        truth = np.array([0.0, 0.0, np.pi / 2])
        # 2 m east of a north-facing vehicle is 2 m to its right: lateral -2.
        np.testing.assert_allclose(vehicle_frame_errors([2.0, 1.0, np.pi / 2], truth), [1.0, -2.0, 0.0], atol=1e-12)

    def test_heading_error_wraps(self) -> None:
        e = vehicle_frame_errors([0, 0, np.pi - 0.05], [0, 0, -np.pi + 0.05])
        assert e[2] == pytest.approx(-0.1)


class TestPixels:
    def test_even_image_centre_is_between_pixels(self) -> None:
        assert image_centre(256) == 127.5
        assert image_centre(5) == 2.0
        rc = crop_pixel_from_world(np.array([50.0, 60.0]), np.array([50.0, 60.0]), 256, 0.8665)
        np.testing.assert_allclose(rc, [127.5, 127.5])

    def test_crop_axes(self) -> None:
        c = np.array([0.0, 0.0])
        east = crop_pixel_from_world(np.array([1.0, 0.0]), c, 5, 1.0)
        north = crop_pixel_from_world(np.array([0.0, 1.0]), c, 5, 1.0)
        np.testing.assert_allclose(east, [2.0, 3.0])  # one column right
        np.testing.assert_allclose(north, [1.0, 2.0])  # one row up

    @given(st.floats(-100, 100), st.floats(-100, 100))
    def test_crop_round_trip(self, x: float, y: float) -> None:
        c = np.array([3.0, -7.0])
        rc = crop_pixel_from_world(np.array([x, y]), c, 64, 0.5)
        np.testing.assert_allclose(crop_world_from_pixel(rc, c, 64, 0.5), [x, y], atol=1e-9)

    def test_radar_axes(self) -> None:
        fwd = radar_pixel_from_vehicle(np.array([2.0, 0.0]), 5, 1.0)
        left = radar_pixel_from_vehicle(np.array([0.0, 1.0]), 5, 1.0)
        np.testing.assert_allclose(fwd, [0.0, 2.0])  # forward is up
        np.testing.assert_allclose(left, [2.0, 1.0])  # left is to the left
        np.testing.assert_allclose(vehicle_from_radar_pixel(left, 5, 1.0), [0.0, 1.0])

    def test_georef_pixel_is_area(self) -> None:
        g = RasterGeoref(x_left=100.0, y_top=50.0, resolution=2.0, height=10, width=20)
        # The outer corner of pixel (0, 0) is at (-0.5, -0.5); its centre at (0, 0).
        np.testing.assert_allclose(g.pixel_from_world(np.array([101.0, 49.0])), [0.0, 0.0])
        np.testing.assert_allclose(g.pixel_from_world(np.array([100.0, 50.0])), [-0.5, -0.5])
        assert g.bounds == (100.0, 30.0, 140.0, 50.0)
        rc = np.array([[3.2, 7.9]])
        np.testing.assert_allclose(g.pixel_from_world(g.world_from_pixel(rc)), rc)


class TestNorthUpRotation:
    @pytest.mark.parametrize("heading", [0.0, np.pi / 2, np.pi, -np.pi / 2, 0.3])
    def test_forward_points_along_heading(self, heading: float) -> None:
        n, res = 65, 1.0
        img = np.zeros((n, n), np.float32)
        r, c = radar_pixel_from_vehicle(np.array([20.0, 0.0]), n, res)  # 20 m ahead
        img[int(round(r)), int(round(c))] = 1.0
        up = rotate_north_up(cv2.GaussianBlur(img, (5, 5), 1.0), heading)
        peak = np.unravel_index(np.argmax(up), up.shape)
        expected = crop_pixel_from_world(20.0 * np.array([np.cos(heading), np.sin(heading)]), np.zeros(2), n, res)
        np.testing.assert_allclose(peak, expected, atol=1.0)

    def test_angle_formula(self) -> None:
        assert north_up_rotation_deg(np.pi / 2) == pytest.approx(0.0)
        assert north_up_rotation_deg(0.0) == pytest.approx(-90.0)
