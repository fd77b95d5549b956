"""rslpf.net.correlation: index -> offset map (sign!), no wrap-around, soft-argmax."""

from __future__ import annotations

import math

import pytest
import torch
import torch.nn.functional as F

from rslpf.net import warp
from rslpf.net.config import CorrelationConfig, NetConfig
from rslpf.net.correlation import Correlation, fast_fft_size, offset_axes


def _correlation(n: int, radius_px: int, res: float, temperature: float = 1e-3) -> Correlation:
    cfg = NetConfig(
        image_size=n,
        resolution=res,
        correlation=CorrelationConfig(search_radius_m=radius_px * res, temperature=temperature),
    )
    corr = Correlation(cfg)
    assert corr.radius_px == radius_px
    return corr


def _scene(size: int, seed: int, channels: int = 1) -> torch.Tensor:
    """A random sparse scene of small signed blobs (1, C, size, size); zero-mean, so no broad
    overlap bump competes with the true peak at large shifts."""
    g = torch.Generator().manual_seed(seed)
    pts = (torch.rand(1, channels, size, size, generator=g) > 0.97).float()
    pts = pts * torch.randn(1, channels, size, size, generator=g)
    kernel = torch.tensor([[0.25, 0.5, 0.25], [0.5, 1.0, 0.5], [0.25, 0.5, 0.25]])
    kernel = kernel.expand(channels, 1, 3, 3)
    return F.conv2d(pts, kernel, padding=1, groups=channels)


def _pair(n: int, s_row: int, s_col: int, seed: int = 0) -> tuple[torch.Tensor, torch.Tensor]:
    """(crop-frame A, radar-frame B) views of one scene with B(u) = A(u + s)."""
    m = max(abs(s_row), abs(s_col)) + 1
    world = _scene(n + 2 * m, seed)
    a = world[..., m : m + n, m : m + n]
    b = world[..., m + s_row : m + s_row + n, m + s_col : m + s_col + n]
    return a.contiguous(), b.contiguous()


@pytest.mark.parametrize("n", [32, 33])
@pytest.mark.parametrize("s_row, s_col", [(0, 0), (3, -7), (-5, 2), (-9, -4), (6, 8)])
def test_known_shift_recovers_offset_with_sign(n: int, s_row: int, s_col: int) -> None:
    res = 0.5
    corr = _correlation(n, radius_px=12, res=res)
    a, b = _pair(n, s_row, s_col, seed=n + s_row)
    out = corr(a, b)
    expect = torch.tensor([[s_col * res, -s_row * res]])  # (east, north) metres
    torch.testing.assert_close(out.offset_argmax, expect)
    torch.testing.assert_close(out.offset_soft, expect, atol=1e-3, rtol=0)
    m = corr.radius_px
    i, j = divmod(int(out.surface[0].argmax()), 2 * m + 1)
    assert (i - m, j - m) == (s_row, s_col)
    assert math.isclose(float(out.surface.detach().exp().sum()), 1.0, rel_tol=1e-5)


@pytest.mark.parametrize("n", [32, 33])
def test_warped_radar_image_gives_its_offset(n: int) -> None:
    """The generator's target (radar content moved into the crop pose by d) correlates with
    the radar image at exactly d: warp and correlation agree on the convention."""
    res = 1.3
    corr = _correlation(n, radius_px=10, res=res)
    b = _scene(n, seed=5)
    for d in ([3 * res, -2 * res], [-5 * res, 4 * res], [0.0, 7 * res]):
        offset = torch.tensor([d])
        a = warp.radar_to_crop_frame(b, offset, res)
        out = corr(a, b)
        torch.testing.assert_close(out.offset_argmax, offset, atol=1e-4, rtol=0)


@pytest.mark.parametrize("n, radius", [(32, 31), (33, 32), (40, 23)])
def test_surface_equals_brute_force_linear_correlation(n: int, radius: int) -> None:
    """Every cell equals the direct sum over the overlap: any wrap-around would break it,
    most at the edge of the search where the overlap is one pixel wide."""
    corr = _correlation(n, radius_px=radius, res=1.0)
    g = torch.Generator().manual_seed(n)
    a = torch.randn(2, 3, n, n, generator=g)
    b = torch.randn(2, 3, n, n, generator=g)
    got = corr.correlate(a, b)
    for k in range(2):
        # conv2d is a cross-correlation: out[i, j] = sum_u a[u + (i - r, j - r)] b[u].
        direct = F.conv2d(a[k : k + 1], b[k : k + 1], padding=radius)[0, 0]
        direct = direct / (a[k].norm() * b[k].norm())
        torch.testing.assert_close(got[k], direct, atol=1e-5, rtol=1e-4)


def test_shift_near_search_edge_does_not_alias() -> None:
    """A shift of 20 px in a 32 px image (beyond N/2, where a plain N-point FFT would alias
    it to -12) is recovered."""
    n, res = 32, 1.0
    corr = _correlation(n, radius_px=24, res=res)
    a, b = _pair(n, 0, 20, seed=3)
    out = corr(a, b)
    torch.testing.assert_close(out.offset_argmax, torch.tensor([[20.0, 0.0]]))
    circular = torch.fft.irfft2(torch.fft.rfft2(a) * torch.fft.rfft2(b).conj(), s=(n, n))
    assert int(circular[0, 0].argmax()) % n == n - 12  # what wrap-around would have given


def test_soft_argmax_is_expectation_of_surface() -> None:
    corr = _correlation(32, radius_px=6, res=2.0, temperature=0.2)
    a, b = torch.rand(1, 2, 32, 32), torch.rand(1, 2, 32, 32)
    out = corr(a, b)
    p = out.surface.exp()[0]
    east, north = offset_axes(6, 2.0)
    ex = (p * east[None, :]).sum()
    ey = (p * north[:, None]).sum()
    torch.testing.assert_close(out.offset_soft[0], torch.stack([ex, ey]))
    torch.testing.assert_close(out.offsets_east, east)
    assert out.offsets_north[0] > 0 > out.offsets_north[-1]  # row 0 is north


def test_fast_fft_size() -> None:
    assert fast_fft_size(1) == 1
    assert fast_fft_size(7) == 8
    assert fast_fft_size(191) == 192
    assert fast_fft_size(384) == 384
    assert fast_fft_size(385) == 400


def test_zero_mean_ignores_a_constant_offset_in_the_embeddings() -> None:
    """A constant added to both embeddings adds the overlap area, a tent peaked at d = 0, to
    a plain correlation; with ``zero_mean`` the true shift wins again."""
    n, res, s_row, s_col = 32, 0.5, 6, -8
    a, b = _pair(n, s_row, s_col, seed=3)
    a, b = a + 2.0, b + 2.0
    plain = _correlation(n, radius_px=12, res=res)(a, b)
    cfg = NetConfig(
        image_size=n,
        resolution=res,
        correlation=CorrelationConfig(search_radius_m=12 * res, temperature=1e-3, zero_mean=True),
    )
    zero_mean = Correlation(cfg)(a, b)
    expect = torch.tensor([[s_col * res, -s_row * res]])
    assert not torch.allclose(plain.offset_argmax, expect)
    torch.testing.assert_close(zero_mean.offset_argmax, expect)
