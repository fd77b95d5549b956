"""Per-stage timing of RSL-Net on the CPU (or any device): one localisation, all headings.

    python benchmarks/speed_net.py --config cpu --threads 2
    python benchmarks/speed_net.py --config cpu --set image_size=96 --set rotation.input_size=48
    python benchmarks/speed_net.py --config cpu --channels-last

Prints milliseconds per stage (min and median over --repeats, after --warmup runs) under
torch.inference_mode: the rotation selector h over all headings (rotations, scoring,
weighted sum), the generator g, both embeddings e_A + e_B, the correlation p, and the whole
forward pass; then the parameter counts per module. Inputs are random images (timing does
not depend on content). The resolved config is printed as JSON.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import statistics
import sys
import time
from collections.abc import Callable

import torch

from rslpf.errors import RslpfError
from rslpf.net.config import CONFIG_NAMES, NetConfig, get_config
from rslpf.net.rescore import DEFAULT_HEADING_MODE, HeadingMode
from rslpf.net.rslnet import RSLNet

EARLIER_DEFAULT = HeadingMode.parse("top3+volume")  # the shipped default before orient+volume6


def _parse_value(text: str) -> object:
    try:
        return json.loads(text)
    except json.JSONDecodeError:
        return text


def apply_overrides(config: NetConfig, items: list[str]) -> NetConfig:
    """Apply ``key=value`` overrides (``rotation.input_size=64``) to a config."""
    data = config.to_dict()
    for item in items:
        key, _, value = item.partition("=")
        target = data
        *parents, leaf = key.split(".")
        for p in parents:
            target = target[p]
        if leaf not in target:
            raise RslpfError(f"--set {item}: unknown field {key!r}")
        target[leaf] = _parse_value(value)
    return NetConfig.from_dict(data)


def time_ms(fn: Callable[[], object], warmup: int, repeats: int, sync: Callable[[], None]) -> list[float]:
    for _ in range(warmup):
        fn()
    sync()
    out = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        fn()
        sync()
        out.append(1e3 * (time.perf_counter() - t0))
    return out


def stage_calls(
    net: RSLNet, radar: torch.Tensor, sat: torch.Tensor, theta0: torch.Tensor
) -> list[tuple[str, str, Callable[[], object]]]:
    """(key, label, call) per stage of one localisation: the rotation selector over all
    headings, the edge-orientation heading proposer, g, e_A + e_B, p and the full forward pass
    in the paper's mode, the earlier default and the shipped default, each stage on the previous
    stage's output (computed here once). Call under torch.inference_mode."""
    config = net.config
    rot = net.rotation(radar, sat, theta0)
    synth = net.generator(rot.rotated, sat)
    ea, eb = net.embed_a(synth), net.embed_b(rot.rotated)
    return [
        (
            "rotation_selector",
            f"rotation selector h ({config.num_headings} headings @ {config.rotation_input_size} px)",
            lambda: net.rotation(radar, sat, theta0),
        ),
        (
            "orientation",
            f"edge-orientation headings ({config.num_headings} headings, no h)",
            lambda: net._orientation(radar, sat, theta0, None),
        ),
        ("generator", "generator g", lambda: net.generator(rot.rotated, sat)),
        ("embeddings", "embeddings e_A + e_B", lambda: (net.embed_a(synth), net.embed_b(rot.rotated))),
        ("correlation", f"correlation p ({2 * config.search_radius_px + 1}^2 cells)", lambda: net.correlation(ea, eb)),
        ("full_forward", "full forward, argmax alpha (paper)", lambda: net(radar, sat, theta0)),
        (
            "full_forward_earlier",
            f"full forward, {EARLIER_DEFAULT.describe()} (the default before)",
            lambda: net(radar, sat, theta0, heading_mode=EARLIER_DEFAULT),
        ),
        (
            "full_forward_default",
            f"full forward, {DEFAULT_HEADING_MODE.describe()} (shipped default)",
            lambda: net(radar, sat, theta0, heading_mode=DEFAULT_HEADING_MODE),
        ),
    ]


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--config", default="cpu", choices=CONFIG_NAMES)
    ap.add_argument(
        "--set",
        action="append",
        default=[],
        metavar="KEY=VALUE",
        help="override a config field, e.g. rotation.input_size=64 (repeatable)",
    )
    ap.add_argument("--threads", type=int, default=2)
    ap.add_argument("--batch", type=int, default=1)
    ap.add_argument("--repeats", type=int, default=10)
    ap.add_argument("--warmup", type=int, default=3)
    ap.add_argument("--channels-last", action="store_true")
    ap.add_argument("--device", default="cpu")
    ap.add_argument("--seed", type=int, default=0)
    args = ap.parse_args(argv)
    try:
        config = apply_overrides(get_config(args.config), args.set)
    except (RslpfError, KeyError, TypeError) as exc:
        print(f"speed_net: {exc}", file=sys.stderr)
        return 2

    torch.set_num_threads(args.threads)
    device = torch.device(args.device)
    sync = torch.cuda.synchronize if device.type == "cuda" else (lambda: None)
    gen = torch.Generator().manual_seed(args.seed)
    net = RSLNet(config).eval().to(device)
    fmt = torch.channels_last if args.channels_last else torch.contiguous_format
    net = net.to(memory_format=fmt)
    n, b = config.image_size, args.batch
    radar = torch.rand(b, 1, n, n, generator=gen).to(device).contiguous(memory_format=fmt)
    sat = torch.rand(b, config.satellite_channels, n, n, generator=gen).to(device)
    sat = sat.contiguous(memory_format=fmt)
    theta0 = torch.zeros(b, device=device)

    rows: list[tuple[str, list[float]]] = []
    with torch.inference_mode():
        for _, name, fn in stage_calls(net, radar, sat, theta0):
            rows.append((name, time_ms(fn, args.warmup, args.repeats, sync)))

    print(json.dumps(dataclasses.asdict(config)))
    print(
        f"device={device} threads={args.threads} batch={b} channels_last={args.channels_last} "
        f"image={n}px@{config.resolution}m/px fov={n * config.resolution:.1f}m"
    )
    print(f"{'stage':<48} {'min ms':>8} {'median ms':>10}")
    for name, ms in rows:
        print(f"{name:<48} {min(ms):8.1f} {statistics.median(ms):10.1f}")
    print("parameters: " + ", ".join(f"{k}={v:,}" for k, v in net.parameter_counts().items()))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
