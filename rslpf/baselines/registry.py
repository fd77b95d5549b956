"""The learned comparison methods by name; building, exporting and loading them.

``python -m rslpf.baselines.registry [--net cpu]`` prints each method's stages and parameter
counts (what is shipped, what is trained) at a net configuration.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import torch

from ..cli import ArgumentParser, cli_main
from ..errors import ConfigError
from ..net.checkpoint import load_checkpoint, save_checkpoint
from ..net.config import NetConfig, resolve_net_config
from .common import Baseline, BaselineConfig
from .direct_regression import DirectRegression
from .generator_only import GeneratorOnly
from .hnets import HNets
from .pix2pix import Pix2Pix
from .rs_regression import RSRegression
from .rs_stn import RSSTN

__all__ = [
    "METHODS",
    "MAX_SHIPPED_BYTES",
    "PRECISIONS",
    "baseline_class",
    "build_baseline",
    "export_baseline",
    "load_baseline",
    "parameter_table",
]

#: Table I's learned comparison methods (the classical one is ``rslpf.baselines.canny_cv``).
METHODS: dict[str, type[Baseline]] = {
    cls.method: cls for cls in (Pix2Pix, HNets, GeneratorOnly, RSRegression, RSSTN, DirectRegression)
}
#: The size limit of a shipped weights file.
MAX_SHIPPED_BYTES = 10 * 1000 * 1000


def baseline_class(method: str) -> type[Baseline]:
    """The class of a method name; ConfigError listing the known names otherwise."""
    try:
        return METHODS[method]
    except KeyError:
        raise ConfigError(f"unknown baseline method {method!r}; known: {sorted(METHODS)}") from None


def build_baseline(config: BaselineConfig) -> Baseline:
    """A freshly initialised model of ``config.method``."""
    return baseline_class(config.method)(config)


PRECISIONS = ("auto", "float", "half", "int8")


def _quantise(w: torch.Tensor) -> dict[str, torch.Tensor]:
    """Symmetric int8 per output slice (dim 0): w ~ q * scale."""
    flat = w.detach().float().reshape(w.shape[0], -1)
    scale = (flat.abs().amax(1) / 127.0).clamp_min(1e-12)
    q = torch.round(flat / scale[:, None]).clamp(-127, 127).to(torch.int8)
    return {"q": q.reshape(w.shape).cpu(), "scale": scale.cpu()}


def _encode(state: dict[str, torch.Tensor], precision: str) -> tuple[dict, dict]:
    plain, quantised = {}, {}
    for k, v in state.items():
        v = v.detach().cpu()
        if not v.is_floating_point() or precision == "float":
            plain[k] = v
        elif precision == "int8" and v.ndim >= 2 and v.numel() >= 1024:
            quantised[k] = _quantise(v)
        else:
            plain[k] = v.half()
    return plain, quantised


def export_baseline(model: Baseline, path: str | Path, meta: dict[str, Any], precision: str = "auto") -> int:
    """Write inference weights (training-only modules dropped) with their config and ``meta``;
    returns the file size in bytes.

    ``precision``: "float", "half", "int8" (weight-only: convolution and linear weights as
    int8 with one float scale per output channel, the rest half) or "auto" (half when that
    fits ``MAX_SHIPPED_BYTES``, else int8: methods carrying all of RSL-Net's cpu modules
    exceed 10 MB in half precision)."""
    if precision not in PRECISIONS:
        raise ConfigError(f"export_baseline: precision must be one of {PRECISIONS}, got {precision!r}")
    state = model.inference_state_dict()
    if precision == "auto":
        half_bytes = sum(
            2 * v.numel() if v.is_floating_point() else v.numel() * v.element_size() for v in state.values()
        )
        precision = "half" if half_bytes <= 0.98 * MAX_SHIPPED_BYTES else "int8"
    plain, quantised = _encode(state, precision)
    save_checkpoint(
        path,
        {
            "net_config": model.config.net.to_dict(),
            "baseline_config": model.config.to_dict(),
            "model": plain,
            "quantized": quantised,
            "meta": {**meta, "precision": precision},
        },
    )
    return Path(path).stat().st_size


def load_baseline(path: str | Path, device: str | torch.device = "cpu") -> tuple[Baseline, dict]:
    """A baseline in eval mode from a training checkpoint or exported weights, and the file's
    payload. Half-precision and int8 weights are restored to float32; only training-only
    modules (e.g. a discriminator) may be missing."""
    data = load_checkpoint(path)
    if "baseline_config" not in data:
        raise ConfigError(f"{path}: not a baseline checkpoint (no baseline_config; an RSL-Net one?)")
    config = BaselineConfig.from_dict(data["baseline_config"])
    model = build_baseline(config)
    state = {k: v.float() if v.is_floating_point() else v for k, v in data["model"].items()}
    for k, qs in (data.get("quantized") or {}).items():
        q, scale = qs["q"], qs["scale"]
        state[k] = (q.float().reshape(q.shape[0], -1) * scale.float()[:, None]).reshape(q.shape)
    result = model.load_state_dict(state, strict=False)
    optional = tuple(f"{name}." for name in model.training_only)
    missing = [k for k in result.missing_keys if not k.startswith(optional)]
    if missing or result.unexpected_keys:
        raise ConfigError(
            f"{path}: weights do not fit {config.method}: missing {missing[:5]}, "
            f"unexpected {result.unexpected_keys[:5]}"
        )
    return model.to(device).eval(), data


def parameter_table(net: NetConfig) -> str:
    """Stages and parameter counts of every method at ``net`` (shipped = inference modules)."""
    rows = [f"{'method':18s} {'stages':38s} {'shipped':>10s} {'total':>10s} {'fp16 MB':>8s}"]
    for name, cls in METHODS.items():
        model = cls(BaselineConfig(method=name, net=net))
        counts = model.parameter_counts()
        rows.append(
            f"{name:18s} {','.join(cls.stages):38s} {counts['inference']:>10,d} "
            f"{counts['total']:>10,d} {2 * counts['inference'] / 1e6:>8.2f}"
        )
    return "\n".join(rows)


@cli_main
def main(argv: list[str] | None = None) -> int:
    p = ArgumentParser(prog="python -m rslpf.baselines.registry", description=__doc__.split("\n\n")[0])
    p.add_argument("--net", default="cpu", help="net config: cpu, paper, or a NetConfig JSON file")
    a = p.parse_args(argv)
    print(parameter_table(resolve_net_config(a.net)))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
