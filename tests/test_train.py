"""rslpf.train: the three stages run, a killed run resumes from its checkpoint, DDP on gloo."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest
import torch
from tiny_net import TINY

from rslpf.data.pairs import PairConfig
from rslpf.errors import ConfigError
from rslpf.net.checkpoint import load_checkpoint, load_model
from rslpf.net.config import resolve_net_config
from rslpf.net.rslnet import RSLNet
from rslpf.train import TrainConfig, Trainer
from rslpf.training.losses import subsample_deltas
from rslpf.training.trainer import lr_factor


def write_bank(path: Path, n: int, seed: int) -> None:
    """A small bank in PairBank's format: blobs in the radar, the same blobs in the crop."""
    rng = np.random.default_rng(seed)
    size = TINY.image_size
    radar = (rng.random((n, size, size)) * 60).astype(np.uint8)
    sat = (rng.random((n, 3, size, size)) * 255).astype(np.uint8)
    meta = dict(config=vars(PairConfig(size=size, resolution=1.0)), seed=seed, samples=n)
    np.savez(
        path,
        meta=np.array(json.dumps(meta)),
        radar=radar,
        satellite=sat,
        prior_heading=rng.uniform(-3, 3, n),
        true_heading=rng.uniform(-3, 3, n),
        offset=rng.uniform(-10, 10, (n, 2)).astype(np.float32),
    )


@pytest.fixture()
def banks(tmp_path: Path) -> tuple[Path, Path, Path]:
    write_bank(tmp_path / "train.npz", 24, 0)
    write_bank(tmp_path / "val.npz", 8, 1)
    (tmp_path / "tiny.json").write_text(json.dumps(TINY.to_dict()))
    return tmp_path / "train.npz", tmp_path / "val.npz", tmp_path / "tiny.json"


def config(banks, out: Path, **kw) -> TrainConfig:
    train, val, net = banks
    base = dict(
        train_bank=str(train),
        val_bank=str(val),
        out=str(out),
        net=str(net),
        batch_size=4,
        steps={"rotation": 3, "generator": 3, "end_to_end": 4},
        val_every=100,
        val_samples=8,
        train_headings=5,
        threads=1,
    )
    base.update(kw)
    return TrainConfig(**base)


def test_subsample_keeps_the_true_heading() -> None:
    grid = torch.linspace(-0.4, 0.4, 45)
    true = torch.tensor([0.11, -0.3, 0.0])
    d = subsample_deltas(true, grid, 7, torch.Generator().manual_seed(0))
    assert d.shape == (3, 7)
    for row, t in zip(d, true, strict=True):
        assert (row - t).abs().min() <= (grid[1] - grid[0]) / 2 + 1e-6
        assert torch.all(row[1:] > row[:-1])


def test_subsample_includes_the_near_misses() -> None:
    grid = torch.linspace(-0.4, 0.4, 45)
    step = float(grid[1] - grid[0])
    true = torch.tensor([0.11, -0.4, 0.0])
    d = subsample_deltas(true, grid, 11, torch.Generator().manual_seed(0), neighbours=2)
    for row, t in zip(d, true, strict=True):
        nearest = grid[(grid - t).abs().argmin()]
        for j in (-2, -1, 1, 2):
            want = nearest + j * step
            if abs(want) <= 0.4 + 1e-6:
                assert (row - want).abs().min() < 1e-6


def test_interrupted_run_resumes(banks, tmp_path: Path) -> None:
    out = tmp_path / "run"
    first = Trainer(config(banks, out, stop_after_steps=5)).run()
    assert first["stopped"] and first["stage"] == 1 and first["step"] == 2
    saved = load_checkpoint(out / "checkpoint.pt")
    assert saved["state"]["stage"] == 1 and saved["state"]["step"] == 2
    final = Trainer(config(banks, out)).run()
    assert not final["stopped"] and final["stage"] == 3
    stages = [h["stage"] for h in final["history"]]
    assert stages == ["rotation", "generator", "end_to_end"]
    model, data = load_model(out / "checkpoint.pt")
    assert model.config.name == "tiny" and data["state"]["stage"] == 3


def test_torchrun_gloo_smoke(banks, tmp_path: Path) -> None:
    train, val, net = banks
    out = tmp_path / "ddp"
    env = {**os.environ, "OMP_NUM_THREADS": "1"}
    cmd = [
        sys.executable,
        "-m",
        "torch.distributed.run",
        "--nproc_per_node",
        "2",
        "--master_port",
        "29517",
        "-m",
        "rslpf.train",
        "--train-bank",
        str(train),
        "--val-bank",
        str(val),
        "--out",
        str(out),
        "--net",
        str(net),
        "--batch-size",
        "2",
        "--steps",
        "2",
        "2",
        "2",
        "--train-headings",
        "5",
        "--threads",
        "1",
    ]
    proc = subprocess.run(cmd, capture_output=True, text=True, timeout=240, env=env)
    assert proc.returncode == 0, proc.stderr[-3000:]
    assert load_checkpoint(out / "checkpoint.pt")["state"]["stage"] == 3


def test_resume_with_spent_budget_finishes(banks, tmp_path: Path) -> None:
    out = tmp_path / "run"
    Trainer(config(banks, out, stop_after_steps=5)).run()  # stops in the generator stage at step 2
    spent = {"rotation": 3, "generator": 2, "end_to_end": 1}
    final = Trainer(config(banks, out, steps=spent)).run()
    assert final["stage"] == 3 and [h["stage"] for h in final["history"]][-2:] == ["generator", "end_to_end"]


def test_frozen_pretrained_modules_stay_put_end_to_end(banks, tmp_path: Path) -> None:
    """``pretrained_lr_scale=0``: the end-to-end stage moves e_A and e_B only; with the NLL
    term on, the rotation stage still trains h."""
    out = tmp_path / "run"
    cfg = config(banks, out, rotation_nll_weight=0.5, pretrained_lr_scale=0.0)
    assert Trainer(replace(cfg, stop_after_steps=6)).run()["stopped"]  # h and g trained, e2e next
    before = load_checkpoint(out / "checkpoint.pt")["model"]
    Trainer(cfg).run()
    after = load_checkpoint(out / "checkpoint.pt")["model"]
    torch.manual_seed(cfg.seed)  # the trainer's initialisation
    fresh = RSLNet(resolve_net_config(cfg.net)).state_dict()
    for k in after:
        if k.startswith(("rotation.", "generator.")) and after[k].is_floating_point():
            torch.testing.assert_close(after[k], before[k], rtol=0, atol=0)
    moved = [k for k in after if k.startswith("embed_") and not torch.equal(after[k], before[k])]
    assert moved, "the end-to-end stage did not train the embeddings"
    rot_moved = [
        k
        for k in before
        if k.startswith("rotation.") and before[k].is_floating_point() and not torch.equal(before[k], fresh[k])
    ]
    assert rot_moved, "the rotation stage did not train h"


def test_init_from_copies_the_named_modules(banks, tmp_path: Path) -> None:
    """``init_from``: a fresh run starts with another run's h; a zero rotation budget keeps it."""
    first = tmp_path / "first"
    Trainer(config(banks, first, steps={"rotation": 3, "generator": 1, "end_to_end": 1})).run()
    donor = load_checkpoint(first / "checkpoint.pt")["model"]
    second = tmp_path / "second"
    cfg = config(
        banks,
        second,
        seed=5,
        init_from=str(first / "checkpoint.pt"),
        init_modules=("rotation",),
        pretrained_lr_scale=0.0,
        steps={"rotation": 0, "generator": 2, "end_to_end": 1},
    )
    Trainer(cfg).run()
    got = load_checkpoint(second / "checkpoint.pt")["model"]
    for k in donor:
        if k.startswith("rotation.") and donor[k].is_floating_point():
            torch.testing.assert_close(got[k], donor[k], rtol=0, atol=0)
    assert any(not torch.equal(got[k], donor[k]) for k in donor if k.startswith("generator."))


def test_radar_augmentation_changes_only_the_end_to_end_inputs(banks, tmp_path: Path) -> None:
    """The augmentation's own random stream: the same batches and headings as without it, so the
    stages before the end-to-end one end the same, and the embeddings differently."""
    frozen = {"pretrained_lr_scale": 0.0}  # h and g frozen end to end, as for the shipped weights
    plain = Trainer(config(banks, tmp_path / "plain", **frozen)).run()
    aug = Trainer(config(banks, tmp_path / "aug", radar_clutter=20.0, radar_sector_dropout=0.5, **frozen)).run()
    assert plain["history"][1]["train_loss"] == aug["history"][1]["train_loss"]  # generator stage, unaugmented
    a = load_checkpoint(tmp_path / "plain" / "checkpoint.pt")["model"]
    b = load_checkpoint(tmp_path / "aug" / "checkpoint.pt")["model"]
    assert any(not torch.equal(a[k], b[k]) for k in a if k.startswith("embed_"))
    assert all(torch.equal(a[k], b[k]) for k in a if k.startswith("generator."))
    with pytest.raises(ConfigError, match="radar_sector_dropout"):
        config(banks, tmp_path / "bad", radar_sector_dropout=1.5)


def test_cosine_schedule_warms_up_then_decays_to_zero() -> None:
    factors = [lr_factor("cosine", s, 100, 0.05) for s in range(100)]
    assert factors[:5] == pytest.approx([(s + 1) / 6 for s in range(5)])  # warm-up over 5 steps
    assert factors[5] == 1.0 and all(a >= b for a, b in zip(factors[5:], factors[6:], strict=False))
    assert factors[5 + 95 // 2] == pytest.approx(0.5, abs=0.02) and 0 < factors[-1] < 1e-3
    assert lr_factor("constant", 50, 100, 0.05) == 1.0 and lr_factor("cosine", 0, 1, 0.05) == 1.0


def test_the_schedule_sets_the_optimizer_and_resumes(banks, tmp_path: Path) -> None:
    out = tmp_path / "run"
    cfg = config(banks, out, lr=1e-3, lr_schedule="cosine", warmup_share=0.0)
    assert Trainer(replace(cfg, stop_after_steps=2)).run()["stopped"]  # in the rotation stage (3 steps)
    groups = load_checkpoint(out / "checkpoint.pt")["optimizer"]["param_groups"]
    assert [g["lr"] for g in groups] == pytest.approx([1e-3 * lr_factor("cosine", 1, 3, 0.0)] * len(groups))
    assert all(g["base_lr"] == 1e-3 for g in groups)
    assert not Trainer(cfg).run()["stopped"]  # resumes on the same schedule and finishes


@pytest.mark.parametrize("field, value", [("lr_schedule", "linear"), ("warmup_share", 1.0), ("warmup_share", -0.1)])
def test_bad_schedules_are_config_errors(banks, tmp_path: Path, field: str, value: object) -> None:
    with pytest.raises(ConfigError, match=field):
        config(banks, tmp_path / "run", **{field: value})


def test_a_checkpoint_from_before_schedules_resumes(banks, tmp_path: Path) -> None:
    from rslpf.net.checkpoint import save_checkpoint

    out = tmp_path / "run"
    cfg = config(banks, out, lr=1e-3)
    assert Trainer(replace(cfg, stop_after_steps=2)).run()["stopped"]
    data = load_checkpoint(out / "checkpoint.pt")
    for group in data["optimizer"]["param_groups"]:
        del group["base_lr"]
    save_checkpoint(out / "checkpoint.pt", data, write_digest=True)
    assert not Trainer(cfg).run()["stopped"]
