"""Weights and checkpoints: the shipped files match the SHA-256 their provenance records, a
corrupted, truncated or garbage file is one short ConfigError line (never torch's advice to load
unsafely), training checkpoints carry a digest that resume checks, and inference weights
cannot be resumed."""

from __future__ import annotations

import json
import shutil
from dataclasses import replace
from pathlib import Path

import pytest
import torch
from bad_input_cases import write_bank
from tiny_net import TINY

from rslpf.baselines.registry import load_baseline
from rslpf.errors import ConfigError
from rslpf.net import checkpoint
from rslpf.net.checkpoint import (
    digest_path,
    file_sha256,
    load_checkpoint,
    load_model,
    recorded_sha256,
    save_checkpoint,
    verify_sha256,
)
from rslpf.sensor.model import DEFAULT_WEIGHTS
from rslpf.train import TrainConfig, Trainer

SHIPPED = [DEFAULT_WEIGHTS, *sorted((DEFAULT_WEIGHTS.parent / "baselines").glob("*.pt"))]


def flip_middle(path: Path, count: int = 32) -> None:
    """Invert ``count`` bytes in the middle of a file (inside the tensor data of a checkpoint)."""
    data = bytearray(path.read_bytes())
    mid = len(data) // 2
    data[mid : mid + count] = bytes(b ^ 0xFF for b in data[mid : mid + count])
    path.write_bytes(bytes(data))


def copy_with_sidecar(weights: Path, folder: Path) -> Path:
    out = folder / weights.name
    shutil.copyfile(weights, out)
    shutil.copyfile(weights.with_suffix(".json"), out.with_suffix(".json"))
    return out


def one_line_error(info: pytest.ExceptionInfo[ConfigError]) -> str:
    message = str(info.value)
    assert "\n" not in message and "weights_only" not in message and len(message) < 300, message
    return message


@pytest.mark.parametrize("weights", SHIPPED, ids=lambda p: p.name)
def test_shipped_weights_match_their_provenance(weights: Path) -> None:
    recorded = recorded_sha256(weights)
    assert recorded is not None and recorded[1] == weights.with_suffix(".json")
    assert verify_sha256(weights)


class TestCorruptWeights:
    def test_flipped_bytes_in_the_tensor_data(self, tmp_path: Path) -> None:
        weights = copy_with_sidecar(DEFAULT_WEIGHTS, tmp_path)
        flip_middle(weights)
        with pytest.raises(ConfigError) as info:
            load_model(weights)
        message = one_line_error(info)
        assert "rslnet_cpu.pt: SHA-256" in message and "recorded in rslnet_cpu.json" in message

    def test_flipped_baseline_weights(self, tmp_path: Path) -> None:
        weights = copy_with_sidecar(DEFAULT_WEIGHTS.parent / "baselines" / "pix2pix.pt", tmp_path)
        flip_middle(weights)
        with pytest.raises(ConfigError, match=r"pix2pix.pt: SHA-256 \w+\.\.\. differs"):
            load_baseline(weights)

    def test_truncated_with_and_without_its_provenance(self, tmp_path: Path) -> None:
        weights = copy_with_sidecar(DEFAULT_WEIGHTS, tmp_path)
        weights.write_bytes(weights.read_bytes()[: weights.stat().st_size // 2])
        with pytest.raises(ConfigError, match="differs from"):
            load_model(weights)
        weights.with_suffix(".json").unlink()
        with pytest.raises(ConfigError) as info:
            load_model(weights)
        assert "not a readable checkpoint: truncated or not a torch archive" in one_line_error(info)

    @pytest.mark.parametrize(
        ("content", "reason"),
        [
            (b"", "empty or truncated file"),
            (bytes(range(256)) * 40, "not plain tensors and data"),
            (b"hello world, not a checkpoint " * 20, "not a torch archive"),
            (b'{"format": "rslpf-checkpoint-1"}\n', "not plain tensors and data"),
        ],
    )
    def test_garbage(self, tmp_path: Path, content: bytes, reason: str) -> None:
        weights = tmp_path / "garbage.pt"
        weights.write_bytes(content)
        with pytest.raises(ConfigError) as info:
            load_checkpoint(weights)
        message = one_line_error(info)
        assert message.startswith(f"{weights}: not a readable checkpoint: ") and reason in message

    def test_unsafe_content_is_refused_not_loaded(self, tmp_path: Path) -> None:
        weights = tmp_path / "pickled_object.pt"
        torch.save({"format": "rslpf-checkpoint-1", "obj": Path("x")}, weights)
        with pytest.raises(ConfigError) as info:
            load_checkpoint(weights)
        assert "Unsupported global" in one_line_error(info)

    def test_a_bad_digest_or_provenance_file_is_named(self, tmp_path: Path) -> None:
        weights = copy_with_sidecar(DEFAULT_WEIGHTS, tmp_path)
        weights.with_suffix(".json").write_text("{ not json")
        with pytest.raises(ConfigError, match="rslnet_cpu.json: provenance of rslnet_cpu.pt is not valid JSON"):
            load_checkpoint(weights)
        digest_path(weights).write_text("deadbeef  rslnet_cpu.pt\n")
        with pytest.raises(ConfigError, match="rslnet_cpu.pt.sha256: not a SHA-256 digest file"):
            load_checkpoint(weights)


# -- training checkpoints --------------------------------------------------------------------
@pytest.fixture()
def tiny_run(tmp_path: Path) -> TrainConfig:
    write_bank(tmp_path / "train.npz", 16, 0)
    write_bank(tmp_path / "val.npz", 4, 1)
    (tmp_path / "tiny.json").write_text(json.dumps(TINY.to_dict()))
    return TrainConfig(
        train_bank=str(tmp_path / "train.npz"),
        val_bank=str(tmp_path / "val.npz"),
        out=str(tmp_path / "run"),
        net=str(tmp_path / "tiny.json"),
        batch_size=4,
        steps={"rotation": 2, "generator": 2, "end_to_end": 2},
        val_every=100,
        val_samples=4,
        train_headings=5,
        threads=1,
    )


class TestTrainingCheckpoints:
    def test_the_digest_is_written_and_checked_at_resume(self, tiny_run: TrainConfig) -> None:
        assert Trainer(replace(tiny_run, stop_after_steps=3)).run()["stopped"]
        ckpt = Path(tiny_run.out) / "checkpoint.pt"
        digest = digest_path(ckpt)
        assert digest.read_text() == f"{file_sha256(ckpt)}  checkpoint.pt\n"
        flip_middle(ckpt)
        with pytest.raises(ConfigError, match="checkpoint.pt: SHA-256 .* recorded in checkpoint.pt.sha256"):
            Trainer(tiny_run).run()

    def test_an_interrupted_save_leaves_no_false_mismatch(self, tmp_path: Path, monkeypatch) -> None:
        path = tmp_path / "checkpoint.pt"
        save_checkpoint(path, {"net_config": {}, "model": {}, "n": 1}, write_digest=True)
        assert verify_sha256(path)

        def killed(*args, **kwargs) -> None:
            raise KeyboardInterrupt

        monkeypatch.setattr(checkpoint.torch, "save", killed)
        with pytest.raises(KeyboardInterrupt):
            save_checkpoint(path, {"net_config": {}, "model": {}, "n": 2}, write_digest=True)
        monkeypatch.undo()
        assert not digest_path(path).exists()  # removed before the new save began
        assert load_checkpoint(path)["n"] == 1  # the old checkpoint, unverified but whole

    def test_resume_from_inference_weights_is_one_line(self, tiny_run: TrainConfig) -> None:
        out = Path(tiny_run.out)
        out.mkdir()
        shutil.copyfile(DEFAULT_WEIGHTS, out / "checkpoint.pt")
        with pytest.raises(ConfigError) as info:
            Trainer(tiny_run).run()
        message = one_line_error(info)
        assert "inference weights without training state" in message and "--init-from" in message
