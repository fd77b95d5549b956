"""rslpf.net.rslnet: the assembled RSL-Net on tiny widths (shapes, gradients, checkpoints)."""

from __future__ import annotations

import io

import pytest
import torch

from rslpf.errors import ShapeError
from rslpf.net.config import (
    CorrelationConfig,
    EmbeddingConfig,
    GeneratorConfig,
    NetConfig,
    RotationSelectorConfig,
)
from rslpf.net.rslnet import RSLNet


def tiny_config(n: int = 32) -> NetConfig:
    return NetConfig(
        name="tiny",
        image_size=n,
        resolution=1.5,
        heading_range_rad=0.1,
        heading_step_rad=0.05,
        rotation=RotationSelectorConfig(input_size=16, base_channels=4, max_channels=8, num_res_blocks=1),
        generator=GeneratorConfig(base_channels=4, max_channels=8, num_res_blocks=1, stem_kernel=3),
        embedding=EmbeddingConfig(base_channels=4, max_channels=8, num_levels=3),
        correlation=CorrelationConfig(search_radius_m=12.0, temperature=0.1),
    )


def _inputs(b: int = 2, n: int = 32, seed: int = 0) -> tuple[torch.Tensor, ...]:
    g = torch.Generator().manual_seed(seed)
    radar = torch.rand(b, 1, n, n, generator=g)
    return radar, torch.rand(b, 3, n, n, generator=g), torch.rand(b, generator=g)


def test_forward_shapes_and_fields() -> None:
    torch.manual_seed(0)
    cfg = tiny_config()
    net = RSLNet(cfg)
    radar, sat, theta0 = _inputs()
    out = net(radar, sat, theta0)
    k, s = cfg.num_headings, 2 * cfg.search_radius_px + 1
    assert k == 5 and s == 17
    assert out.alpha.shape == (2, k) and out.headings.shape == (2, k) and out.heading.shape == (2,)
    torch.testing.assert_close(out.alpha.sum(1), torch.ones(2))
    for name in ("rotated", "synthetic", "emb_a", "emb_b"):
        assert getattr(out, name).shape == (2, 1, 32, 32), name
    assert out.surface.shape == (2, s, s)
    torch.testing.assert_close(out.surface.exp().sum((1, 2)), torch.ones(2))
    assert out.offset_soft.shape == (2, 2) and out.offset_argmax.shape == (2, 2)
    assert out.offsets_east.shape == (s,) and float(out.offsets_east[-1]) == pytest.approx(12.0)
    assert float(out.offsets_north[0]) == pytest.approx(12.0)
    assert out.resolution == 1.5


def test_subsampled_headings() -> None:
    net = RSLNet(tiny_config())
    radar, sat, theta0 = _inputs()
    out = net(radar, sat, theta0, deltas=torch.tensor([-0.05, 0.0, 0.1]))
    assert out.alpha.shape == (2, 3)
    torch.testing.assert_close(out.deltas[0], torch.tensor([-0.05, 0.0, 0.1]))


def test_gradients_reach_every_module() -> None:
    torch.manual_seed(1)
    net = RSLNet(tiny_config())
    radar, sat, theta0 = _inputs()
    out = net(radar, sat, theta0)
    loss = (out.offset_soft - torch.tensor([[3.0, -1.5], [0.0, 4.5]])).abs().sum()
    loss.backward()
    for name, module in [
        ("rotation", net.rotation),
        ("generator", net.generator),
        ("embed_a", net.embed_a),
        ("embed_b", net.embed_b),
        ("correlation", net.correlation),
    ]:
        grads = [p.grad for p in module.parameters()]
        assert grads and all(g is not None and torch.isfinite(g).all() for g in grads), name
        assert sum(float(g.abs().sum()) for g in grads) > 0, name


def test_state_dict_round_trip_gives_identical_outputs() -> None:
    torch.manual_seed(2)
    cfg = tiny_config()
    a = RSLNet(cfg).eval()
    buf = io.BytesIO()
    torch.save({"config": cfg.to_dict(), "state_dict": a.state_dict()}, buf)
    buf.seek(0)
    ckpt = torch.load(buf, weights_only=True)
    b = RSLNet(NetConfig.from_dict(ckpt["config"])).eval()
    b.load_state_dict(ckpt["state_dict"])
    radar, sat, theta0 = _inputs(1)
    with torch.inference_mode():
        oa, ob = a(radar, sat, theta0), b(radar, sat, theta0)
    torch.testing.assert_close(oa.surface, ob.surface)
    torch.testing.assert_close(oa.alpha, ob.alpha)


def test_channels_last_inputs_give_the_same_result() -> None:
    torch.manual_seed(3)
    net = RSLNet(tiny_config()).eval()
    radar, sat, theta0 = _inputs(1)
    with torch.inference_mode():
        ref = net(radar, sat, theta0)
        net_cl = net.to(memory_format=torch.channels_last)
        got = net_cl(
            radar.contiguous(memory_format=torch.channels_last),
            sat.contiguous(memory_format=torch.channels_last),
            theta0,
        )
    torch.testing.assert_close(got.surface, ref.surface, atol=1e-4, rtol=1e-4)


def test_wrong_input_shape_raises() -> None:
    net = RSLNet(tiny_config())
    radar, sat, theta0 = _inputs()
    with pytest.raises(ShapeError, match="expected radar"):
        net(radar[..., :30, :30], sat, theta0)
    with pytest.raises(ShapeError, match="expected radar"):
        net(radar, sat[:, :2], theta0)


def test_parameter_counts() -> None:
    counts = RSLNet(tiny_config()).parameter_counts()
    parts = ("rotation_selector", "generator", "embed_a", "embed_b", "correlation")
    assert counts["total"] == sum(counts[k] for k in parts)
    assert counts["embed_a"] == counts["embed_b"] and counts["correlation"] == 1
