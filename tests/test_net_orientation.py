"""rslpf.net.orientation: headings from edge orientations, and the ``orient`` heading modes."""

from __future__ import annotations

import math

import cv2
import numpy as np
import pytest
import torch

from rslpf.errors import ShapeError
from rslpf.net.orientation import ORIENTATION_BINS, orientation_histogram, orientation_scores
from rslpf.net.rescore import HeadingMode
from rslpf.radar.scan import rotate_north_up

N = 128


def _city(angle_deg: float, seed: int = 0) -> np.ndarray:
    """A north-up (N, N) image of bright wall outlines of rectangles turned by ``angle_deg``."""
    rng = np.random.default_rng(seed)
    img = np.zeros((N, N), np.float32)
    c, s = math.cos(math.radians(angle_deg)), math.sin(math.radians(angle_deg))
    for _ in range(14):
        cx, cy = rng.uniform(10, N - 10, 2)
        w, h = rng.uniform(6, 20, 2)
        corners = np.array([[-w, -h], [w, -h], [w, h], [-w, h]]) / 2
        # y up in the world, rows down in the image
        pts = np.stack([cx + c * corners[:, 0] - s * corners[:, 1], cy - (s * corners[:, 0] + c * corners[:, 1])], 1)
        cv2.polylines(img, [np.round(pts * 16).astype(np.int32)], True, 1.0, 1, cv2.LINE_AA, 4)
    return img


def _radar_seen_from(map_img: np.ndarray, heading: float) -> np.ndarray:
    """The forward-up radar image a vehicle of ``heading`` sees of a north-up map: the map
    turned back by the north-up rotation (rotate_north_up undoes it)."""
    return rotate_north_up(map_img, -heading + math.pi)  # the inverse turn: by pi/2 - heading


class TestOrientationScores:
    @pytest.mark.parametrize("street_deg, heading_deg", [(0.0, 90.0), (17.0, 40.0), (-8.0, 200.0)])
    def test_the_true_heading_scores_best(self, street_deg: float, heading_deg: float) -> None:
        world = _city(street_deg)
        radar = _radar_seen_from(world, math.radians(heading_deg))
        back = rotate_north_up(radar, math.radians(heading_deg))[24:-24, 24:-24]
        assert np.corrcoef(back.ravel(), world[24:-24, 24:-24].ravel())[0, 1] > 0.6  # the radar sees the map
        rng = np.random.default_rng(1)
        world_noisy = world + 0.05 * rng.random(world.shape).astype(np.float32)  # the map is not the radar
        prior = math.radians(heading_deg + 12.0)
        grid = prior + torch.deg2rad(torch.arange(-22.0, 23.0, 1.0))
        scores = orientation_scores(
            torch.from_numpy(radar)[None, None],
            torch.from_numpy(world_noisy)[None, None].expand(1, 3, N, N),
            grid[None],
        )
        best = float(grid[scores[0].argmax()])
        assert abs(math.degrees(best) - heading_deg) <= 1.0 + 1e-3  # the grid is 1 deg
        assert scores.shape == (1, 45) and float(scores.max()) <= 1.0 + 1e-5 and float(scores.min()) >= -1.0 - 1e-5

    def test_histogram_turns_with_the_image(self) -> None:
        img = torch.from_numpy(_city(0.0))[None, None]
        turned = torch.from_numpy(rotate_north_up(_city(0.0), math.radians(90.0 + 30.0)))[None, None]  # 30 deg ccw
        h0, h30 = orientation_histogram(img)[0], orientation_histogram(turned)[0]
        shifts = [float(torch.roll(h0, s) @ h30) for s in range(ORIENTATION_BINS)]
        assert int(np.argmax(shifts)) in (29, 30, 31)
        torch.testing.assert_close(h0.norm(), torch.tensor(1.0))

    def test_a_flat_image_has_no_orientation(self) -> None:
        h = orientation_histogram(torch.ones(2, 3, 16, 16))
        assert torch.all(torch.isfinite(h)) and float(h.abs().max()) == 0.0

    def test_shapes_are_checked(self) -> None:
        with pytest.raises(ShapeError, match="expected radar"):
            orientation_scores(torch.zeros(1, 2, 8, 8), torch.zeros(1, 3, 8, 8), torch.zeros(1, 5))
        with pytest.raises(ShapeError, match="batch sizes"):
            orientation_scores(torch.zeros(2, 1, 8, 8), torch.zeros(1, 3, 8, 8), torch.zeros(2, 5))
        with pytest.raises(ShapeError, match="expected images"):
            orientation_histogram(torch.zeros(8, 8))


class TestOrientModes:
    def test_keys_round_trip(self) -> None:
        for key in ("orient", "orient+volume", "orient3", "orient3+volume"):
            assert HeadingMode.parse(key).key == key
        assert HeadingMode.parse("orient+volume") == HeadingMode(0, volume=True, proposer="orientation")
        assert HeadingMode.parse("top3").proposer == "h"
        for bad in ("orient1", "orientation", "orient+top3"):
            with pytest.raises(Exception, match="heading mode|candidates"):
                HeadingMode.parse(bad)

    def test_forward_without_h(self, monkeypatch: pytest.MonkeyPatch) -> None:
        from test_net_rescore import _inputs, _net

        net = _net()
        radar, sat, theta0 = _inputs()

        def no_h(*args, **kwargs):
            raise AssertionError("h ran")

        with torch.no_grad():
            want = orientation_scores(radar, sat, theta0[:, None] + net.rotation.default_deltas[None])
            monkeypatch.setattr(net.rotation, "forward", no_h)
            single = net(radar, sat, theta0, heading_mode="orient")
            rescored = net(radar, sat, theta0, heading_mode="orient3+volume")
        grid = theta0[:, None] + net.rotation.default_deltas[None]
        best = want.argmax(1)
        torch.testing.assert_close(single.heading, grid.gather(1, best[:, None])[:, 0])
        assert torch.equal(single.alpha.argmax(1), best)
        assert rescored.candidates.shape == (3, 3) and torch.equal(rescored.candidates[:, 0], best)
        torch.testing.assert_close(rescored.alpha.sum(1), torch.ones(3))


class TestVolumeWindow:
    def test_keys_round_trip(self) -> None:
        for key in ("orient+volume6", "top3+volume4", "argmax+volume2"):
            assert HeadingMode.parse(key).key == key
        assert HeadingMode.parse("orient+volume6").volume_window == 6
        with pytest.raises(Exception, match="volume_window"):
            HeadingMode(0, volume=False, volume_window=3)

    def test_headings_the_volume_correlates(self) -> None:
        assert HeadingMode.parse("orient+volume6").volume_headings(45) == 13
        assert HeadingMode.parse("orient+volume30").volume_headings(45) == 45
        assert HeadingMode.parse("top3+volume").volume_headings(45) == 45
        assert HeadingMode.parse("orient").volume_headings(45) == 0

    def test_window_matches_the_full_volume_inside_and_keeps_the_argmax_there(self) -> None:
        from test_net_rescore import _inputs, _net

        net = _net()
        radar, sat, theta0 = _inputs()
        with torch.no_grad():
            full = net(radar, sat, theta0, heading_mode="orient+volume")
            part = net(radar, sat, theta0, heading_mode="orient+volume2")
            base = net(radar, sat, theta0, heading_mode="orient")
        k = full.heading_evidence.shape[1]
        centre = (base.headings - base.heading[:, None]).abs().argmin(1)
        for i in range(3):
            lo = int(min(max(int(centre[i]) - 2, 0), k - 5))
            inside = slice(lo, lo + 5)
            torch.testing.assert_close(part.heading_evidence[i, inside], full.heading_evidence[i, inside])
            assert lo <= int(part.alpha[i].argmax()) < lo + 5
            outside = torch.cat([part.heading_evidence[i, :lo], part.heading_evidence[i, lo + 5 :]])
            assert torch.all(outside == part.heading_evidence[i, inside].min())  # the window's worst
        torch.testing.assert_close(part.alpha.sum(1), torch.ones(3))
        best = full.heading_evidence.gather(1, part.alpha.argmax(1, keepdim=True))
        torch.testing.assert_close(part.heading_evidence.max(1).values, best[:, 0])
