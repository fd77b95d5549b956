"""Checkpoints: data, never code. Saved atomically, loaded with ``weights_only=True`` and
checked against the configuration they claim before any weight is used."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import torch

from ..cache import atomic_path
from ..errors import ConfigError
from .config import NetConfig
from .rslnet import RSLNet

__all__ = ["save_checkpoint", "load_checkpoint", "load_model", "export_weights"]

FORMAT = "rslpf-checkpoint-1"


def save_checkpoint(path: str | Path, payload: dict[str, Any]) -> None:
    """Write ``payload`` (tensors, numbers, strings, nested dicts/lists) atomically."""
    with atomic_path(path) as tmp:
        torch.save({"format": FORMAT, **payload}, tmp)


def load_checkpoint(path: str | Path) -> dict[str, Any]:
    """Read a checkpoint safely (no pickled code); ConfigError naming the file when corrupt."""
    path = Path(path)
    if not path.is_file():
        raise ConfigError(f"{path}: no such checkpoint")
    try:
        data = torch.load(path, map_location="cpu", weights_only=True)
    except Exception as exc:  # torch raises many types for corrupt files; re-raise as ours
        raise ConfigError(f"{path}: not a readable checkpoint ({type(exc).__name__}: {exc})") from exc
    if not isinstance(data, dict) or data.get("format") != FORMAT:
        raise ConfigError(f"{path}: not an rslpf checkpoint (no {FORMAT!r} marker)")
    if "net_config" not in data or "model" not in data:
        raise ConfigError(f"{path}: checkpoint lacks its net_config or model weights")
    return data


def load_model(
    path: str | Path, expect: NetConfig | None = None, device: str | torch.device = "cpu"
) -> tuple[RSLNet, dict]:
    """An RSLNet in eval mode from a checkpoint (full training state or exported weights).

    With ``expect``, a checkpoint of another configuration raises ConfigError. Weights stored
    in half precision are cast back to float32.
    """
    data = load_checkpoint(path)
    config = NetConfig.from_dict(data["net_config"])
    config.validate()
    if expect is not None and config.to_dict() != expect.to_dict():
        raise ConfigError(
            f"{path}: checkpoint is for net config {config.name!r}, which differs from the expected {expect.name!r}"
        )
    model = RSLNet(config)
    state = {k: v.float() if v.is_floating_point() else v for k, v in data["model"].items()}
    try:
        model.load_state_dict(state)
    except RuntimeError as exc:
        raise ConfigError(f"{path}: weights do not fit net config {config.name!r}: {exc}") from exc
    return model.to(device).eval(), data


def export_weights(model: RSLNet, path: str | Path, meta: dict[str, Any], half: bool = True) -> None:
    """Ship inference weights only (half precision by default) with their config and ``meta``."""
    state = {
        k: (v.half() if half and v.is_floating_point() else v).detach().cpu() for k, v in model.state_dict().items()
    }
    save_checkpoint(path, {"net_config": model.config.to_dict(), "model": state, "meta": meta})
