"""rslpf.net modules h, g, e_A/e_B on tiny widths: shapes, alpha, the weighted rotation."""

from __future__ import annotations

import math

import pytest
import torch

from rslpf.geometry import wrap_angle
from rslpf.net import warp
from rslpf.net.config import (
    CorrelationConfig,
    EmbeddingConfig,
    GeneratorConfig,
    NetConfig,
    RotationSelectorConfig,
)
from rslpf.net.generator import Generator
from rslpf.net.rotation import RotationSelector, heading_grid
from rslpf.net.unet import UNet


def tiny(n: int = 32, rot_input: int = 0, **kw: object) -> NetConfig:
    return NetConfig(
        name="tiny",
        image_size=n,
        resolution=1.0,
        rotation=RotationSelectorConfig(input_size=rot_input, base_channels=4, max_channels=8, num_res_blocks=2),
        generator=GeneratorConfig(base_channels=4, max_channels=8, num_res_blocks=2, stem_kernel=3),
        embedding=EmbeddingConfig(base_channels=4, max_channels=8),
        correlation=CorrelationConfig(search_radius_m=n / 4),
        **kw,
    )


def test_heading_grid_default_is_45_at_one_degree() -> None:
    cfg = NetConfig()
    d = heading_grid(cfg)
    assert cfg.num_headings == 45 and d.shape == (45,)
    assert float(d[22]) == 0.0
    assert float(d[0]) == pytest.approx(-math.radians(22), abs=1e-6)
    assert float(d[1] - d[0]) == pytest.approx(math.radians(1), abs=1e-6)


def test_wrap_angle_convention() -> None:
    a = torch.tensor([math.pi, -math.pi, 3 * math.pi / 2, 0.1, -7.0], dtype=torch.float64)
    w = wrap_angle(a)
    assert float(w[0]) == pytest.approx(math.pi) and float(w[1]) == pytest.approx(math.pi)
    assert float(w[2]) == pytest.approx(-math.pi / 2)
    assert float(w[4]) == pytest.approx(-7.0 + 2 * math.pi)


@pytest.mark.parametrize("rot_input", [0, 16])
def test_rotation_selector_shapes_and_alpha(rot_input: int) -> None:
    torch.manual_seed(0)
    cfg = tiny(rot_input=rot_input)
    h = RotationSelector(cfg)
    radar, sat = torch.rand(2, 1, 32, 32), torch.rand(2, 3, 32, 32)
    theta0 = torch.tensor([0.3, -2.0])
    out = h(radar, sat, theta0)
    k = cfg.num_headings
    assert out.alpha.shape == (2, k) and out.headings.shape == (2, k)
    torch.testing.assert_close(out.alpha.sum(1), torch.ones(2))
    assert out.rotated.shape == (2, 1, 32, 32)
    torch.testing.assert_close(out.headings, wrap_angle(theta0[:, None] + heading_grid(cfg)))
    idx = out.alpha.argmax(1)
    torch.testing.assert_close(out.heading, out.headings.gather(1, idx[:, None])[:, 0])


def test_rotation_selector_explicit_deltas() -> None:
    h = RotationSelector(tiny())
    radar, sat = torch.rand(2, 1, 32, 32), torch.rand(2, 3, 32, 32)
    sub = torch.linspace(-0.3, 0.3, 7)
    out = h(radar, sat, torch.zeros(2), deltas=sub)
    assert out.alpha.shape == (2, 7)
    per_sample = torch.stack([sub, sub + 0.01])
    out = h(radar, sat, torch.zeros(2), deltas=per_sample)
    torch.testing.assert_close(out.deltas, per_sample)


def test_one_hot_alpha_selects_full_size_rotation(monkeypatch: pytest.MonkeyPatch) -> None:
    """When one heading wins outright, the output is the radar rotated north-up for that
    heading at full size, even with a downsampled selector input."""
    h = RotationSelector(tiny(rot_input=16))
    radar, sat = torch.rand(1, 1, 32, 32), torch.rand(1, 3, 32, 32)
    deltas = torch.tensor([-0.2, 0.0, 0.25])
    monkeypatch.setattr(h, "score", lambda small, s: torch.tensor([[0.0, 0.0, 80.0]]))
    out = h(radar, sat, torch.tensor([1.0]), deltas=deltas)
    expect = warp.rotate_north_up(radar, torch.tensor([1.25]))
    torch.testing.assert_close(out.rotated, expect, atol=1e-5, rtol=0)
    assert float(out.heading) == pytest.approx(1.25)
    assert int(out.index) == 2


@pytest.mark.parametrize("n", [32, 30, 33])
def test_generator_shape_and_range(n: int) -> None:
    g = Generator(tiny(n))
    with torch.no_grad():
        out = g(torch.rand(2, 1, n, n), torch.rand(2, 3, n, n))
    assert out.shape == (2, 1, n, n)
    assert float(out.min()) >= 0.0 and float(out.max()) <= 1.0


@pytest.mark.parametrize("n", [64, 40, 33])
def test_unet_shape_any_size(n: int) -> None:
    e = UNet(tiny(64), in_channels=1)
    assert e(torch.rand(1, 1, n, n)).shape == (1, 1, n, n)


def test_unet_skip_connections_carry_detail() -> None:
    """A U-Net passes fine detail through its skips: a one-pixel change in the input
    changes the output most near that pixel."""
    torch.manual_seed(1)
    e = UNet(tiny(64), in_channels=1).eval()
    x = torch.rand(1, 1, 64, 64)
    y = x.clone()
    y[0, 0, 10, 50] += 1.0
    with torch.no_grad():
        diff = (e(y) - e(x)).abs()[0, 0]
    r, c = divmod(int(diff.argmax()), 64)
    assert abs(r - 10) <= 4 and abs(c - 50) <= 4  # the finest skip spans 4 x 4 kernels


@pytest.mark.parametrize("mode", ["transpose", "resize"])
def test_upsampling_modes_keep_shapes(mode: str) -> None:
    cfg = tiny(33, upsample=mode)
    with torch.no_grad():
        assert Generator(cfg)(torch.rand(2, 1, 33, 33), torch.rand(2, 3, 33, 33)).shape == (2, 1, 33, 33)
        assert UNet(cfg, in_channels=1)(torch.rand(1, 1, 33, 33)).shape == (1, 1, 33, 33)


def test_resize_upsampling_prints_no_checkerboard() -> None:
    """On a constant image, a U-Net with transposed up-convolutions prints a pattern that
    changes from pixel to pixel (their checkerboard); bilinear + conv stays smooth away from
    the borders."""
    roughness = {}
    for mode in ("transpose", "resize"):
        torch.manual_seed(0)
        e = UNet(tiny(64, upsample=mode), in_channels=1).eval()
        with torch.no_grad():
            y = e(torch.full((1, 1, 64, 64), 0.5))[0, 0, 16:-16, 16:-16]
        roughness[mode] = float((y[:, 1:] - y[:, :-1]).abs().mean() / y.std().clamp_min(1e-9))
    assert roughness["transpose"] > 0.8
    assert roughness["resize"] < 0.3


def test_standardise_is_per_sample_and_channel_with_unbiased_std() -> None:
    from rslpf.net.layers import standardise

    torch.manual_seed(0)
    x = torch.rand(3, 2, 17, 9) * torch.tensor([1.0, 5.0])[None, :, None, None]
    expected = (x - x.mean(dim=(-2, -1), keepdim=True)) / (x.std(dim=(-2, -1), keepdim=True) + 1e-3)
    torch.testing.assert_close(standardise(x), expected, atol=1e-5, rtol=1e-5)
    assert standardise(torch.full((1, 1, 8, 8), 0.3)).abs().max() < 1e-4  # a blank image stays blank


def test_standardised_inputs_make_modules_gain_invariant() -> None:
    """``standardise_inputs``: scaling the radar's gain barely changes g or e_B."""
    torch.manual_seed(0)
    cfg = tiny(32, upsample="resize", standardise_inputs=True)
    g, e = Generator(cfg).eval(), UNet(cfg, in_channels=1).eval()
    radar, sat = torch.rand(1, 1, 32, 32) * 0.5, torch.rand(1, 3, 32, 32)
    with torch.no_grad():
        torch.testing.assert_close(e(radar), e(3.0 * radar), atol=2e-2, rtol=0)
        torch.testing.assert_close(g(radar, sat), g(3.0 * radar, sat), atol=2e-2, rtol=0)


def test_generator_skip_connections_carry_detail() -> None:
    """With skip connections a one-pixel change in the crop changes g's output most near
    that pixel (without them it must cross the 8 x 8 bottleneck of a 32 px input)."""
    torch.manual_seed(2)
    cfg = tiny(32).replace(
        generator=GeneratorConfig(
            base_channels=4, max_channels=8, num_res_blocks=2, stem_kernel=3, skip_connections=True
        )
    )
    g = Generator(cfg).eval()
    radar, sat = torch.rand(1, 1, 32, 32), torch.rand(1, 3, 32, 32)
    moved = sat.clone()
    moved[0, :, 7, 21] += 2.0
    with torch.no_grad():
        diff = (g(radar, moved) - g(radar, sat)).abs()[0, 0]
    r, c = divmod(int(diff.argmax()), 32)
    assert abs(r - 7) <= 3 and abs(c - 21) <= 3
