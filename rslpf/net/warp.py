"""Differentiable rotation and translation of square images (torch, bilinear, zero fill).

Conventions (``docs/design.md``): images are (B, C, N, N), the centre is ((N - 1) / 2, (N - 1) / 2)
in (row, col). A rotation by ``angle`` is counter-clockwise *as the image is seen* (rows run
down), exactly as ``cv2.getRotationMatrix2D(centre, degrees(angle), 1)`` with
``cv2.warpAffine`` (``rslpf.radar.rotate_north_up`` is the numpy reference). A shift
(row, col) in pixels moves the content by that amount: out(v) = in(v - shift).

A forward-up radar image becomes north-up for a vehicle of heading theta by rotating it
counter-clockwise by theta - pi/2 (``rotate_north_up``). A north-up radar image, centred on
the vehicle's true position p_true, is moved into the pose of a crop centred on p_prior by
``radar_to_crop_frame`` with d = p_true - p_prior (metres, east/north): the vehicle lands at
crop pixel (c - d_y / res, c + d_x / res).
"""

from __future__ import annotations

import math

import torch
import torch.nn.functional as F

from ..errors import ShapeError

__all__ = [
    "warp_se2",
    "rotate",
    "rotate_north_up",
    "rotate_north_up_many",
    "shift",
    "radar_to_crop_frame",
    "crop_to_radar_frame",
    "offset_to_shift_px",
]


def _check_images(images: torch.Tensor, name: str) -> None:
    if images.ndim != 4 or images.shape[-1] != images.shape[-2]:
        raise ShapeError(f"{name}: expected square images (B, C, N, N), got {tuple(images.shape)}")


def _as_batch(value: torch.Tensor | float, b: int, like: torch.Tensor, name: str) -> torch.Tensor:
    t = torch.as_tensor(value, dtype=like.dtype, device=like.device)
    if t.ndim == 0:
        t = t.expand(b)
    if t.shape[0] != b:
        raise ShapeError(f"{name}: expected {b} values (one per image), got {tuple(t.shape)}")
    return t


def warp_se2(
    images: torch.Tensor,
    angle: torch.Tensor | float = 0.0,
    shift_px: torch.Tensor | None = None,
    mode: str = "bilinear",
) -> torch.Tensor:
    """Rotate each image about its centre counter-clockwise (as seen) by ``angle`` (B,)
    radians, then move it by ``shift_px`` (B, 2) = (rows, cols); zero outside the source.

    Differentiable in the images, the angle and the shift.
    """
    _check_images(images, "warp_se2")
    b, _, n, _ = images.shape
    ang = _as_batch(angle, b, images, "warp_se2 angle")
    c, s = torch.cos(ang), torch.sin(ang)
    # Output pixel v maps to source R^-1 (v - centre - t) + centre; in (x=col, y=row) image
    # coordinates the as-seen CCW rotation R is [[c, s], [-s, c]], so R^-1 = [[c, -s], [s, c]].
    # With align_corners=True the normalised coordinate is (p - centre) / centre for both
    # axes, so the same matrix acts on normalised coordinates.
    inv = torch.stack([torch.stack([c, -s], -1), torch.stack([s, c], -1)], -2)  # (B, 2, 2)
    if shift_px is None:
        trans = torch.zeros(b, 2, dtype=images.dtype, device=images.device)
    else:
        if shift_px.shape != (b, 2):
            raise ShapeError(f"warp_se2: shift_px must be ({b}, 2), got {tuple(shift_px.shape)}")
        half = max((n - 1) / 2.0, 0.5)
        t_xy = torch.stack([shift_px[:, 1], shift_px[:, 0]], -1).to(images.dtype) / half
        trans = -(inv @ t_xy.unsqueeze(-1)).squeeze(-1)
    theta = torch.cat([inv, trans.unsqueeze(-1)], -1)
    grid = F.affine_grid(theta, list(images.shape), align_corners=True)
    return F.grid_sample(images, grid, mode=mode, padding_mode="zeros", align_corners=True)


def rotate(images: torch.Tensor, angle: torch.Tensor | float) -> torch.Tensor:
    """Rotate (B, C, N, N) counter-clockwise (as seen) by ``angle`` (B,) radians about the centre."""
    return warp_se2(images, angle)


def rotate_north_up(images: torch.Tensor, heading: torch.Tensor | float) -> torch.Tensor:
    """Forward-up radar images (B, C, N, N) north-up for vehicles of ``heading`` (B,) radians
    (counter-clockwise by heading - pi/2), as ``rslpf.radar.rotate_north_up``."""
    _check_images(images, "rotate_north_up")
    h = _as_batch(heading, images.shape[0], images, "rotate_north_up heading")
    return warp_se2(images, h - math.pi / 2)


def rotate_north_up_many(images: torch.Tensor, headings: torch.Tensor) -> torch.Tensor:
    """Each image (B, C, N, N) north-up for every heading of ``headings`` (B, K) radians, in
    one batched pass: (B, K, C, N, N)."""
    _check_images(images, "rotate_north_up_many")
    b, ch, n, _ = images.shape
    if headings.ndim != 2 or headings.shape[0] != b:
        raise ShapeError(f"rotate_north_up_many: headings must be ({b}, K), got {tuple(headings.shape)}")
    k = headings.shape[1]
    rep = images.unsqueeze(1).expand(b, k, ch, n, n).reshape(b * k, ch, n, n)
    out = warp_se2(rep, headings.reshape(b * k).to(images.dtype) - math.pi / 2)
    return out.reshape(b, k, ch, n, n)


def shift(images: torch.Tensor, shift_px: torch.Tensor) -> torch.Tensor:
    """Move the content of (B, C, N, N) by ``shift_px`` (B, 2) = (rows, cols), bilinear."""
    return warp_se2(images, 0.0, shift_px)


def offset_to_shift_px(offset_m: torch.Tensor, resolution: float) -> torch.Tensor:
    """Crop-pixel displacement (rows, cols) of an east/north offset d (B, 2) in metres:
    (-d_y / res, d_x / res), rows running south."""
    return torch.stack([-offset_m[..., 1], offset_m[..., 0]], -1) / resolution


def radar_to_crop_frame(rotated: torch.Tensor, offset_m: torch.Tensor, resolution: float) -> torch.Tensor:
    """North-up radar images centred on p_true -> the pose of crops centred on p_prior,
    with ``offset_m`` (B, 2) = p_true - p_prior in metres (east, north). This is the
    generator's training target: the radar content where the crop sees it."""
    return shift(rotated, offset_to_shift_px(offset_m, resolution))


def crop_to_radar_frame(crop: torch.Tensor, offset_m: torch.Tensor, resolution: float) -> torch.Tensor:
    """Inverse of ``radar_to_crop_frame``: crop-pose images re-centred on p_true."""
    return shift(crop, -offset_to_shift_px(offset_m, resolution))
