"""rslpf.net.warp: torch rotation matches rslpf.radar.rotate_north_up; shifts move content."""

from __future__ import annotations

import math

import numpy as np
import pytest
import torch

from rslpf.geometry import crop_pixel_from_world, image_centre, radar_pixel_from_vehicle
from rslpf.net import warp
from rslpf.radar.scan import rotate_north_up


def _blobs(n: int, seed: int, sigma: float = 2.5) -> np.ndarray:
    rng = np.random.default_rng(seed)
    yy, xx = np.mgrid[:n, :n]
    img = np.zeros((n, n), np.float32)
    for _ in range(8):
        r, c = rng.uniform(3, n - 3, 2)
        img += rng.uniform(0.3, 1.0) * np.exp(-((yy - r) ** 2 + (xx - c) ** 2) / (2 * sigma**2))
    return img.astype(np.float32)


def _peak(img: torch.Tensor) -> tuple[float, float]:
    """Intensity-weighted centroid (row, col) of a 2-D tensor."""
    n = img.shape[-1]
    w = img / img.sum()
    rows = torch.arange(n, dtype=img.dtype)
    return float((w.sum(1) * rows).sum()), float((w.sum(0) * rows).sum())


@pytest.mark.parametrize("n", [32, 33])
@pytest.mark.parametrize("heading", [0.0, 0.3, 1.2, -2.5, math.pi, math.pi / 2 + 0.01])
def test_rotate_north_up_matches_opencv_reference(n: int, heading: float) -> None:
    img = _blobs(n, seed=n)
    ref = rotate_north_up(img, heading)
    out = warp.rotate_north_up(torch.from_numpy(img)[None, None], torch.tensor([heading]))
    out = out[0, 0].numpy()
    c = image_centre(n)
    yy, xx = np.mgrid[:n, :n]
    inner = np.hypot(yy - c, xx - c) < n / 2 - 2
    assert np.abs(out - ref)[inner].max() < 1e-3
    assert np.abs(out - ref).mean() < 1e-3


def test_rotate_many_equals_single_rotations() -> None:
    img = torch.from_numpy(np.stack([_blobs(24, 1), _blobs(24, 2)]))[:, None]
    headings = torch.tensor([[0.1, 0.5, -1.0], [2.0, 0.0, 3.0]])
    many = warp.rotate_north_up_many(img, headings)
    assert many.shape == (2, 3, 1, 24, 24)
    for b in range(2):
        for k in range(3):
            one = warp.rotate_north_up(img[b : b + 1], headings[b, k : k + 1])
            torch.testing.assert_close(many[b, k], one[0], atol=1e-6, rtol=0)


def test_forward_point_goes_the_heading_way() -> None:
    """A return 10 m ahead of a vehicle heading east (theta = 0) lies east of the centre
    in the north-up image; heading north (pi/2) it stays up."""
    n, res = 41, 1.0
    rc = radar_pixel_from_vehicle(np.array([10.0, 0.0]), n, res)
    img = torch.zeros(1, 1, n, n)
    img[0, 0, int(rc[0]), int(rc[1])] = 1.0
    east = warp.rotate_north_up(img, 0.0)[0, 0]
    expect = crop_pixel_from_world(np.array([10.0, 0.0]), np.zeros(2), n, res)
    assert _peak(east) == pytest.approx(tuple(expect), abs=1e-4)
    north = warp.rotate_north_up(img, math.pi / 2)[0, 0]
    assert _peak(north) == pytest.approx(tuple(rc), abs=1e-4)


def test_radar_to_crop_frame_puts_vehicle_at_its_crop_pixel() -> None:
    """The radar image's centre (the vehicle) lands at crop_pixel_from_world(p_true)."""
    n, res = 40, 1.5
    c = image_centre(n)
    img = torch.zeros(1, 1, n, n)
    yy, xx = torch.meshgrid(torch.arange(float(n)), torch.arange(float(n)), indexing="ij")
    img[0, 0] = torch.exp(-((yy - c) ** 2 + (xx - c) ** 2) / 4.0)
    d = torch.tensor([[6.0, -4.5]])  # vehicle 6 m east, 4.5 m south of the prior
    moved = warp.radar_to_crop_frame(img, d, res)[0, 0]
    expect = crop_pixel_from_world(d[0].numpy().astype(np.float64), np.zeros(2), n, res)
    assert _peak(moved) == pytest.approx(tuple(expect), abs=1e-3)
    back = warp.crop_to_radar_frame(moved[None, None], d, res)[0, 0]
    assert _peak(back) == pytest.approx((c, c), abs=1e-3)


def test_warp_is_differentiable_in_angle_and_shift() -> None:
    img = torch.from_numpy(_blobs(20, 3))[None, None]
    angle = torch.tensor([0.2], requires_grad=True)
    sh = torch.tensor([[0.4, -1.3]], requires_grad=True)
    warp.warp_se2(img, angle, sh).pow(2).sum().backward()
    assert angle.grad is not None and torch.isfinite(angle.grad).all() and angle.grad.abs() > 0
    assert sh.grad is not None and sh.grad.abs().sum() > 0
