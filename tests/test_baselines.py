"""rslpf.baselines (learned Table I methods): losses learn, offset/heading sign conventions,
C_N equivariance, weights export, and the trainer's resume and --init-from paths."""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pytest
import torch
import torch.nn.functional as F
from tiny_net import TINY
from torch import nn

from rslpf.baselines.common import BaselineConfig, from_rslnet
from rslpf.baselines.hnets import EquivariantGenerator, GroupConv, LiftingConv, rotate_fields
from rslpf.baselines.registry import (
    MAX_SHIPPED_BYTES,
    METHODS,
    build_baseline,
    export_baseline,
    load_baseline,
)
from rslpf.baselines.train import BaselineTrainConfig, BaselineTrainer, main, stage_budgets
from rslpf.data.pairs import PairConfig
from rslpf.errors import ConfigError
from rslpf.net import warp
from rslpf.net.checkpoint import export_weights
from rslpf.net.config import CorrelationConfig, RotationSelectorConfig, get_config
from rslpf.net.rotation import RotationResult, RotationSelector
from rslpf.net.rslnet import RSLNet

torch.set_num_threads(1)

STEP = math.radians(3.0)
#: 32 px at 1 m/px, 15 headings at 3 degrees, +-8 m search; tiny widths everywhere.
NET32 = TINY.replace(
    name="tiny32",
    image_size=32,
    heading_step_rad=STEP,
    rotation=RotationSelectorConfig(base_channels=4, max_channels=8, num_down=3, num_res_blocks=1),
    correlation=CorrelationConfig(search_radius_m=8.0),
)
OPTIONS = dict(
    head_base_channels=4,
    head_max_channels=8,
    head_num_down=3,
    head_fc_width=16,
    disc_base_channels=4,
    disc_num_layers=2,
    train_headings=5,
    offset_scale_m=8.0,
)


def tiny(method: str, net=NET32, **kw) -> BaselineConfig:
    return BaselineConfig(method=method, net=net, **{**OPTIONS, **kw})


def blobs(b: int, n: int, seed: int, density: float = 0.03) -> torch.Tensor:
    """(B, 1, n, n) sparse smooth blobs in [0, 1], none within 2 px of the border."""
    g = torch.Generator().manual_seed(seed)
    pts = (torch.rand(b, 1, n, n, generator=g) < density).float()
    pts[..., :2, :], pts[..., -2:, :], pts[..., :, :2], pts[..., :, -2:] = 0, 0, 0, 0
    k = torch.tensor([[0.25, 0.5, 0.25], [0.5, 1.0, 0.5], [0.25, 0.5, 0.25]])[None, None]
    return F.conv2d(pts, k, padding=1).clamp(0, 1)


def pair_batch(
    b: int,
    n: int,
    res: float,
    offsets_px: torch.Tensor,
    true_heading: torch.Tensor,
    prior_heading: torch.Tensor,
    seed: int = 0,
) -> dict:
    """A consistent batch as PairDataset gives it, on a trivially learnable task: the crop
    IS the north-up radar moved into the crop pose (in all three channels)."""
    north_up = blobs(b, n, seed)
    radar = warp.rotate(north_up, -(true_heading - math.pi / 2))  # forward up
    rotated = warp.rotate_north_up(radar, true_heading)
    offset = offsets_px.float() * res
    shifted = warp.radar_to_crop_frame(rotated, offset, res)
    return dict(
        radar=radar,
        satellite=shifted.expand(b, 3, n, n).contiguous(),
        prior_heading=prior_heading,
        true_heading=true_heading,
        offset=offset,
        target_rotated=rotated,
        target_shifted=shifted,
    )


def random_batch(b: int = 4, n: int = 32, seed: int = 0) -> dict:
    g = torch.Generator().manual_seed(seed)
    true = torch.rand(b, generator=g) * 6 - 3
    prior = true + STEP * torch.randint(-4, 5, (b,), generator=g)
    offsets = torch.randint(-5, 6, (b, 2), generator=g)
    return pair_batch(b, n, 1.0, offsets, true, prior, seed)


# -- losses learn, predictions have the right shapes ------------------------------------------
CASES = [(m, s) for m, cls in METHODS.items() for s in cls.stages]


@pytest.mark.parametrize("method, stage", CASES)
def test_each_stage_loss_decreases_on_a_fixed_batch(method: str, stage: str) -> None:
    torch.manual_seed(0)
    model = build_baseline(tiny(method))
    batch = random_batch()
    if stage == "registration":  # registering onto an untrained g's output is meaningless
        model.rotation, model.generator = PriorSelector(NET32), CopyCrop()
        batch["prior_heading"] = batch["true_heading"]
    opt = model.make_optimizer(stage, lr=3e-3, weight_decay=0.0)
    assert opt.param_groups[0]["params"], "a stage must train something"
    losses = []
    for _ in range(20):
        loss = model.loss(batch, stage, torch.Generator().manual_seed(0))
        opt.zero_grad()
        loss.backward()
        opt.step()
        losses.append(float(loss.detach()))
    assert all(math.isfinite(v) for v in losses)
    assert np.mean(losses[-3:]) < 0.9 * np.mean(losses[:3]), losses


@pytest.mark.parametrize("method", sorted(METHODS))
def test_predict_shapes_and_ranges(method: str) -> None:
    model = build_baseline(tiny(method)).eval()
    batch = random_batch(b=3)
    pred = model.predict(batch["radar"], batch["satellite"], batch["prior_heading"])
    assert pred.offset.shape == (3, 2) and pred.heading.shape == (3,)
    assert torch.isfinite(pred.offset).all()
    assert (pred.heading > -math.pi).all() and (pred.heading <= math.pi).all()
    # a heading of the search grid around the prior
    dh = torch.remainder(pred.heading - batch["prior_heading"] + math.pi, 2 * math.pi) - math.pi
    assert (dh.abs() <= NET32.heading_range_rad + 1e-5).all()


# -- sign conventions against known shifts ------------------------------------------------------
class CopyCrop(nn.Module):
    """A stand-in generator whose synthetic image is the crop's first channel."""

    def forward(self, rotated: torch.Tensor, satellite: torch.Tensor) -> torch.Tensor:
        return satellite[:, :1]


class PriorSelector(RotationSelector):
    """A stand-in h that always picks delta = 0: the radar rotated north-up by the prior."""

    def forward(self, radar, satellite, prior_heading, deltas=None) -> RotationResult:
        b = radar.shape[0]
        d = (self.default_deltas if deltas is None else deltas).expand(b, -1)
        index = d.abs().argmin(1)
        alpha = F.one_hot(index, d.shape[1]).float()
        return RotationResult(
            alpha,
            50 * alpha,
            d,
            prior_heading[:, None] + d,
            warp.rotate_north_up(radar, prior_heading),
            prior_heading,
            index,
        )


OFFSETS_PX = torch.tensor([[3, -5], [-6, 2], [0, 7], [-4, -4]])


def test_generator_only_predict_offset_sign() -> None:
    net = NET32.replace(image_size=48, correlation=CorrelationConfig(search_radius_m=10.0))
    model = build_baseline(tiny("generator_only", net=net)).eval()
    model.net.rotation, model.net.generator = PriorSelector(net), CopyCrop()
    model.net.embed_a, model.net.embed_b = nn.Identity(), nn.Identity()
    true = torch.tensor([0.3, -1.2, 2.0, 3.1])
    batch = pair_batch(4, 48, 1.0, OFFSETS_PX, true, true, seed=3)
    pred = model.predict(batch["radar"], batch["satellite"], batch["prior_heading"])
    torch.testing.assert_close(pred.offset, OFFSETS_PX.float(), atol=1e-4, rtol=0)  # (east, north) m
    torch.testing.assert_close(pred.heading, true, atol=1e-5, rtol=0)


@pytest.mark.parametrize("method", ["pix2pix", "hnets"])
def test_volume_search_recovers_heading_and_offset(method: str) -> None:
    """Identity embeddings and a generator that copies the crop: the argmax of the
    (delta, d_y, d_x) volume must be the true heading offset and d, with their signs."""
    net = NET32.replace(image_size=64, correlation=CorrelationConfig(search_radius_m=12.0))
    model = build_baseline(tiny(method, net=net)).eval()
    model.generator, model.embed_a, model.embed_b = CopyCrop(), nn.Identity(), nn.Identity()
    true = torch.tensor([0.5, -2.0, 1.4, -0.1])
    k = torch.tensor([-4, 3, 6, -6])  # grid steps of the prior's error
    prior = true - k * STEP
    batch = pair_batch(4, 64, 1.0, OFFSETS_PX, true, prior, seed=4)
    pred = model.predict(batch["radar"], batch["satellite"], batch["prior_heading"])
    torch.testing.assert_close(pred.heading, true, atol=1e-4, rtol=0)
    torch.testing.assert_close(pred.offset, OFFSETS_PX.float(), atol=1e-4, rtol=0)


def test_stn_registers_with_the_true_offset() -> None:
    """The spatial transformer moves the radar the way d says: registering I_R* with the true
    offset reproduces the target; with the opposite or no offset it does not."""
    model = build_baseline(tiny("rs_stn"))
    batch = random_batch(seed=2)
    rot, target, d = batch["target_rotated"], batch["target_shifted"], batch["offset"]
    right = model.registration_loss(rot, target, d)
    assert float(right) < 1e-6
    assert float(model.registration_loss(rot, target, -d)) > 20 * float(right) + 1e-3
    assert float(model.registration_loss(rot, target, torch.zeros_like(d))) > 1e-3


def test_direct_regression_outputs_scale_to_metres_and_radians() -> None:
    model = build_baseline(tiny("direct_regression", offset_scale_m=8.0, heading_scale_rad=0.5))
    with torch.no_grad():
        model.head.out.bias.copy_(torch.tensor([0.5, -0.25, 0.2]))
    batch = random_batch(b=2)
    pred = model.predict(batch["radar"], batch["satellite"], batch["prior_heading"])
    torch.testing.assert_close(pred.offset, torch.tensor([[4.0, -2.0]] * 2))
    expect = torch.remainder(batch["prior_heading"] + 0.1 + math.pi, 2 * math.pi) - math.pi
    torch.testing.assert_close(pred.heading, expect)


# -- C_N equivariance ------------------------------------------------------------------------------
@pytest.mark.parametrize("order", [2, 4])
def test_group_convolutions_are_equivariant(order: int) -> None:
    """Rotating the input by one group element rotates every output map and cyclically
    permutes each field's rotation channels (lifting, group, strided and transposed)."""
    torch.manual_seed(order)
    x = torch.randn(2, 3, 16, 16)
    lift = LiftingConv(3, 5, 3, order, padding=1, padding_mode="reflect")
    conv = GroupConv(5, 4, 3, order, padding=1)
    down = GroupConv(4, 3, 4, order, stride=2, padding=1)
    up = GroupConv(3, 2, 4, order, stride=2, padding=1, transposed=True)
    xr = torch.rot90(x, 4 // order, (-2, -1))
    chains = (lift, lambda t: conv(lift(t)), lambda t: down(conv(lift(t))), lambda t: up(down(conv(lift(t)))))
    for f in chains:
        out, out_r = f(x), f(xr)
        torch.testing.assert_close(out_r, rotate_fields(out, 1, order), atol=1e-5, rtol=0)
        assert (out_r - torch.rot90(out, 4 // order, (-2, -1))).abs().max() > 1e-3  # fields do permute


def test_equivariant_generator_rotates_its_output() -> None:
    torch.manual_seed(0)
    cfg = tiny("hnets")
    g = EquivariantGenerator(cfg.net, cfg)
    radar, sat = torch.rand(2, 1, 32, 32), torch.rand(2, 3, 32, 32)
    out = g(radar, sat)
    for r in (1, 2, 3):
        rr, rs, ro = (torch.rot90(t, r, (-2, -1)) for t in (radar, sat, out))
        torch.testing.assert_close(g(rr, rs), ro, atol=1e-5, rtol=0)
    # the ordinary generator of the same layout is not equivariant (the test can fail)
    p2p = build_baseline(tiny("pix2pix")).generator
    rot = lambda t: torch.rot90(t, 1, (-2, -1))  # noqa: E731
    assert (p2p(rot(radar), rot(sat)) - rot(p2p(radar, sat))).abs().max() > 1e-3


def test_equivariant_generator_matches_rslnet_generator_size_at_cpu_geometry() -> None:
    cpu = get_config("cpu")
    eq = EquivariantGenerator(cpu, BaselineConfig(method="hnets", net=cpu))
    n_eq = sum(p.numel() for p in eq.parameters())
    n_g = sum(p.numel() for p in RSLNet(cpu).generator.parameters())
    assert 0.8 < n_eq / n_g < 1.25, (n_eq, n_g)


# -- weights ------------------------------------------------------------------------------------------
@pytest.mark.parametrize("method", sorted(METHODS))
def test_cpu_geometry_weights_ship_under_the_limit(method: str, tmp_path: Path) -> None:
    model = build_baseline(BaselineConfig(method=method, net=get_config("cpu")))
    size = export_baseline(model, tmp_path / "w.pt", {})
    assert size <= MAX_SHIPPED_BYTES, size
    loaded, data = load_baseline(tmp_path / "w.pt")
    assert type(loaded) is type(model) and data["meta"]["precision"] in ("half", "int8")
    assert not any(k.startswith("discriminator.") for k in data["model"])


def test_int8_export_keeps_predictions(tmp_path: Path) -> None:
    torch.manual_seed(0)
    cfg = tiny("direct_regression", head_base_channels=16, head_max_channels=32, head_fc_width=64)
    model = build_baseline(cfg).eval()
    nn.init.normal_(model.head.out.weight, std=0.05)
    batch = random_batch(b=3)
    ref = model.predict(batch["radar"], batch["satellite"], batch["prior_heading"])
    export_baseline(model, tmp_path / "q.pt", {}, precision="int8")
    loaded, data = load_baseline(tmp_path / "q.pt")
    assert data["quantized"], "some weights must be int8"
    got = loaded.predict(batch["radar"], batch["satellite"], batch["prior_heading"])
    scale = ref.offset.abs().max()
    assert (got.offset - ref.offset).abs().max() < 0.05 * scale + 1e-4


def test_from_rslnet_copies_and_freezes() -> None:
    torch.manual_seed(0)
    rsl = RSLNet(NET32)
    model = from_rslnet(build_baseline(tiny("rs_regression")), rsl)
    assert model.config.pretrained == ("rotation", "generator")
    assert model.active_stages() == ("regression",)
    for a, b in zip(model.generator.parameters(), rsl.generator.parameters(), strict=True):
        assert torch.equal(a, b)
    go = from_rslnet(build_baseline(tiny("generator_only")), rsl)
    assert go.active_stages() == ("generator", "end_to_end")
    trained = {id(p) for p in go.stage_parameters("end_to_end")}
    assert not any(id(p) in trained for p in go.net.rotation.parameters())
    assert any(id(p) in trained for p in go.net.embed_b.parameters())
    with pytest.raises(ConfigError, match="no modules"):
        from_rslnet(build_baseline(tiny("pix2pix")), rsl)
    with pytest.raises(ConfigError, match="differs"):
        from_rslnet(build_baseline(tiny("rs_stn")), RSLNet(NET32.replace(resolution=2.0)))


def test_stage_budgets_split_by_weights() -> None:
    assert stage_budgets(
        (400,), ("rotation", "generator", "end_to_end"), {"rotation": 1, "generator": 1, "end_to_end": 2}, "steps"
    ) == [100, 100, 200]
    assert stage_budgets((5, 7), ("a", "b"), {"a": 1, "b": 1}, "steps") == [5, 7]
    with pytest.raises(ConfigError):
        stage_budgets((1, 2), ("a", "b", "c"), {"a": 1, "b": 1, "c": 1}, "steps")


# -- the trainer ---------------------------------------------------------------------------------------
def write_bank(path: Path, n: int, seed: int, size: int = 32) -> None:
    """A small bank in PairBank's format (as tests/test_train.py)."""
    rng = np.random.default_rng(seed)
    meta = dict(config=vars(PairConfig(size=size, resolution=1.0)), seed=seed, samples=n)
    np.savez(
        path,
        meta=np.array(json.dumps(meta)),
        radar=(rng.random((n, size, size)) * 60).astype(np.uint8),
        satellite=(rng.random((n, 3, size, size)) * 255).astype(np.uint8),
        prior_heading=rng.uniform(-3, 3, n),
        true_heading=rng.uniform(-3, 3, n),
        offset=rng.uniform(-6, 6, (n, 2)).astype(np.float32),
    )


@pytest.fixture()
def banks(tmp_path: Path) -> dict:
    write_bank(tmp_path / "train.npz", 16, 0)
    write_bank(tmp_path / "val.npz", 6, 1)
    (tmp_path / "net.json").write_text(json.dumps(NET32.to_dict()))
    (tmp_path / "options.json").write_text(json.dumps(OPTIONS))
    return dict(
        train_bank=str(tmp_path / "train.npz"),
        val_bank=str(tmp_path / "val.npz"),
        net=str(tmp_path / "net.json"),
        options_path=tmp_path / "options.json",
    )


def train_config(banks: dict, out: Path, method: str, **kw) -> BaselineTrainConfig:
    base = dict(
        method=method,
        train_bank=banks["train_bank"],
        val_bank=banks["val_bank"],
        out=str(out),
        net=banks["net"],
        options=OPTIONS,
        batch_size=4,
        steps=(6,),
        minutes=(5.0,),
        val_every=100,
        val_samples=6,
        threads=1,
    )
    base.update(kw)
    return BaselineTrainConfig(**base)


def test_interrupted_pix2pix_run_resumes_and_exports(banks: dict, tmp_path: Path) -> None:
    out = tmp_path / "p2p"
    first = BaselineTrainer(train_config(banks, out, "pix2pix", stop_after_steps=4)).run()
    assert first["stopped"] and first["stage"] == 1 and first["step"] == 1  # 3 + 3 steps
    final = BaselineTrainer(train_config(banks, out, "pix2pix")).run()
    assert not final["stopped"] and final["stage"] == 2
    assert [h["stage"] for h in final["history"]] == ["generator", "embedding"]
    assert all(math.isfinite(h["val_e_xy_mean"]) for h in final["history"])
    assert final["weights_bytes"] <= MAX_SHIPPED_BYTES
    model, data = load_baseline(final["weights"])
    assert model.method == "pix2pix" and not any(k.startswith("discriminator.") for k in data["model"])
    assert json.loads((out / "weights.json").read_text())["meta"]["stages"] == ["generator", "embedding"]


def test_checkpoints_carry_a_digest_and_inference_weights_are_not_resumed(banks: dict, tmp_path: Path) -> None:
    """As the RSL-Net trainer: each checkpoint is followed by its SHA-256 file, which a resumed
    run checks; a run folder whose checkpoint.pt is inference weights is refused in one line."""
    from rslpf.errors import ConfigError
    from rslpf.net.checkpoint import digest_path, file_sha256

    out = tmp_path / "dr"
    BaselineTrainer(train_config(banks, out, "direct_regression", stop_after_steps=2)).run()
    checkpoint = out / "checkpoint.pt"
    assert digest_path(checkpoint).read_text() == f"{file_sha256(checkpoint)}  checkpoint.pt\n"
    data = bytearray(checkpoint.read_bytes())
    data[-100] ^= 0xFF  # one flipped byte: the resumed run refuses the checkpoint
    checkpoint.write_bytes(bytes(data))
    with pytest.raises(ConfigError, match="differs from .* recorded in checkpoint.pt.sha256"):
        BaselineTrainer(train_config(banks, out, "direct_regression")).run()
    shipped = tmp_path / "shipped"
    shipped.mkdir()
    export_weights(RSLNet(NET32), shipped / "checkpoint.pt", {})
    with pytest.raises(ConfigError, match="inference weights without training state"):
        BaselineTrainer(train_config(banks, shipped, "direct_regression")).run()


def test_rs_stn_from_an_rslnet_checkpoint_keeps_h_and_g(banks: dict, tmp_path: Path) -> None:
    torch.manual_seed(1)
    rsl = RSLNet(NET32)
    export_weights(rsl, tmp_path / "rslnet.pt", {}, half=False)
    out = tmp_path / "stn"
    init = str(tmp_path / "rslnet.pt")
    cfg = train_config(banks, out, "rs_stn", net=None, init_from=init, precision="float")
    result = BaselineTrainer(cfg).run()
    assert [h["stage"] for h in result["history"]] == ["registration"]
    model, _ = load_baseline(result["weights"])
    assert model.config.pretrained == ("rotation", "generator")
    for name in ("rotation", "generator"):
        for a, b in zip(
            getattr(model, name).state_dict().values(), getattr(rsl, name).state_dict().values(), strict=True
        ):
            assert torch.equal(a.float(), b.float()), name


def test_init_weights_fine_tunes_a_methods_own_weights(banks: dict, tmp_path: Path) -> None:
    """--init-weights starts from the method's exported weights (not a fresh draw); another
    method's weights are refused in one line."""
    from rslpf.errors import ConfigError

    first = BaselineTrainer(train_config(banks, tmp_path / "a", "direct_regression", precision="float")).run()
    start, _ = load_baseline(first["weights"])
    cfg = train_config(
        banks, tmp_path / "b", "direct_regression", init_weights=first["weights"], seed=5, precision="float"
    )
    trainer = BaselineTrainer(cfg)
    fresh = trainer._fresh_model()
    for (name, a), b in zip(fresh.state_dict().items(), start.state_dict().values(), strict=True):
        assert torch.equal(a, b), name
    result = trainer.run()
    recorded = json.loads((tmp_path / "b" / "weights.json").read_text())["meta"]["init_weights"]
    assert recorded.endswith("a/weights.pt")
    assert result["history"][-1]["stage"] == "regression"
    wrong = train_config(banks, tmp_path / "c", "rs_regression", init_weights=first["weights"])
    with pytest.raises(ConfigError, match="weights of direct_regression, not rs_regression"):
        BaselineTrainer(wrong).run()


def test_cli_trains_and_reports_bad_input(banks: dict, tmp_path: Path, capsys) -> None:
    args = [
        "--train-bank",
        banks["train_bank"],
        "--val-bank",
        banks["val_bank"],
        "--net",
        banks["net"],
        "--options",
        str(banks["options_path"]),
        "--batch-size",
        "4",
        "--steps",
        "3",
        "--threads",
        "1",
    ]
    assert main(["--method", "direct_regression", "--out", str(tmp_path / "dr"), *args]) == 0
    assert (tmp_path / "dr" / "weights.pt").is_file() and (tmp_path / "dr" / "train_config.json").is_file()
    rsl = tmp_path / "rslnet.pt"
    export_weights(RSLNet(NET32), rsl, {})
    assert main(["--method", "pix2pix", "--out", str(tmp_path / "bad"), "--init-from", str(rsl), *args]) == 2
    assert "takes no modules from RSL-Net" in capsys.readouterr().err


def test_generator_only_ignores_the_radar() -> None:
    model = build_baseline(tiny("generator_only"))
    sat = torch.rand(2, 3, 32, 32)
    a = model.net.generator(torch.rand(2, 1, 32, 32), sat)
    b = model.net.generator(torch.zeros(2, 1, 32, 32), sat)
    assert torch.equal(a, b) and a.shape == (2, 1, 32, 32)
    assert model.net.generator.stem[0].in_channels == 3


def test_ship_copies_checked_weights_and_writes_the_card(banks: dict, tmp_path: Path) -> None:
    from rslpf.baselines.ship import main as ship_main

    run = tmp_path / "dr"
    unfinished = BaselineTrainer(train_config(banks, run, "direct_regression", stop_after_steps=2)).run()
    assert unfinished["stopped"]
    dest = tmp_path / "shipped"
    assert ship_main(["--run", str(run), "--dest", str(dest)]) == 2  # no weights.pt yet
    BaselineTrainer(train_config(banks, run, "direct_regression")).run()
    assert ship_main(["--run", str(run), "--dest", str(dest)]) == 0
    model, _ = load_baseline(dest / "direct_regression.pt")
    assert model.method == "direct_regression"
    meta = json.loads((dest / "direct_regression.json").read_text())
    assert meta["stages"][0]["steps"] == 6 and meta["command"].startswith("python -m rslpf.baselines.train")
    card = (dest / "README.md").read_text()
    assert "| direct_regression |" in card and "--method direct_regression" in card


def test_shipped_baseline_weights_load_and_match_their_cards() -> None:
    from rslpf.baselines.ship import BASELINE_WEIGHTS

    shipped = sorted(BASELINE_WEIGHTS.glob("*.pt"))
    assert shipped, "no baseline weights shipped in rslpf/weights/baselines"
    card = (BASELINE_WEIGHTS / "README.md").read_text()
    for path in shipped:
        model, data = load_baseline(path)
        meta = json.loads(path.with_suffix(".json").read_text())
        assert path.stat().st_size == meta["bytes"] <= MAX_SHIPPED_BYTES
        assert model.method == path.stem == meta["method"] and f"| {model.method} |" in card


def test_training_command_shows_shipped_weights_by_their_place_in_the_package() -> None:
    from rslpf.baselines.ship import training_command

    train = dict(
        method="rs_stn", train_bank="/data/banks/train.npz", val_bank="/data/banks/val.npz",
        init_from="/somewhere/rslpf/weights/rslnet_cpu.pt", init_weights="/else/rslpf/weights/baselines/rs_stn.pt",
        steps=[300], minutes=[60.0], batch_size=8, lr=1e-4, seed=0, threads=1,
    )  # fmt: skip
    command = training_command(train)
    assert "--train-bank banks/train.npz" in command and "--init-from rslpf/weights/rslnet_cpu.pt" in command
    assert "--init-weights rslpf/weights/baselines/rs_stn.pt" in command
