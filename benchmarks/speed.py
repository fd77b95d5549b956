"""Where the time of one localisation goes, against what this machine can do:
``python benchmarks/speed.py [--quick]``.

Per net config (default ``cpu`` and ``paper``; random weights, timing does not depend on
them): milliseconds (min and median over --repeats after --warmup) and counted FLOPs
(torch.utils.flop_counter.FlopCounterMode counts convolutions and matrix products; the
correlation's FFTs are added as an estimate, the rotations' grid sampling is not counted) of the rotation selector
over all headings, the generator, both embeddings, the correlation and the whole pass; the
particle filter's update with that config's Measurement, and the smoother's incremental
(iSAM2) and batch updates. Measured in the same run, the GFLOP/s this machine reaches on a
plain 3 x 3 convolution and on a matrix product, so that each stage reads as a fraction of
what the hardware allows. Then how time grows with the heading search range, the image size
and the number of particles, and which inference settings help (no_grad against
inference_mode, channels_last, bfloat16 autocast, torch.compile, threads, batching frames and
headings), and ONNX Runtime against PyTorch on the convolutional networks (speed_onnx.py; the
``speed`` extra). Writes OUT/speed.md, OUT/speed.json (with the resolved config) beside each other.
"""

from __future__ import annotations

import argparse
import json
import logging
import os
import platform
import statistics
import sys
import time
from collections.abc import Callable
from dataclasses import asdict, dataclass, replace
from pathlib import Path

import numpy as np
import torch
from torch.utils.flop_counter import FlopCounterMode

sys.path.insert(0, str(Path(__file__).resolve().parent))

from common import json_ready, markdown_table  # noqa: E402
from speed_estimators import time_us  # noqa: E402
from speed_net import EARLIER_DEFAULT, stage_calls, time_ms  # noqa: E402
from speed_onnx import onnx_runtime_rows  # noqa: E402

from rslpf.cache import write_report  # noqa: E402
from rslpf.cli import (  # noqa: E402
    ArgumentParser,
    cli_main,
    non_negative_int,
    output_folder,
    positive_int,
    torch_device,
)
from rslpf.net.config import NetConfig  # noqa: E402
from rslpf.net.rescore import DEFAULT_HEADING_MODE  # noqa: E402
from rslpf.net.rslnet import RSLNet  # noqa: E402

log = logging.getLogger("speed")
RESULTS = Path(__file__).resolve().parent / "results"
STAGES = (
    "rotation_selector",
    "orientation",
    "generator",
    "embeddings",
    "correlation",
    "full_forward",
    "full_forward_earlier",
    "full_forward_default",
)


def fft_passes(config: NetConfig) -> dict[str, int]:
    """FFT correlations per stage (not counted by the FLOP counter): one per pass, plus one per
    heading the embedding volume correlates."""
    return {
        "correlation": 1,
        "full_forward": 1,
        **{
            key: mode.passes + mode.volume_headings(config.num_headings)
            for key, mode in (("full_forward_earlier", EARLIER_DEFAULT), ("full_forward_default", DEFAULT_HEADING_MODE))
        },
    }


ODOMETRY = np.array([2.0, 0.0, 0.01])  # one frame's motion for the filter's predict (m, m, rad)


@dataclass(frozen=True)
class SpeedConfig:
    """What a speed run measured with (written into speed.json)."""

    configs: tuple[str, ...] = ("cpu", "paper")
    out: str = str(RESULTS)
    threads: int = 2
    repeats: int = 10
    warmup: int = 3
    quick: bool = False
    compile: bool = True
    onnx: bool = True
    heading_range_factors: tuple[float, ...] = (0.5, 1.0, 2.0, 4.0)  # times the config's range
    image_size_factors: tuple[float, ...] = (0.5, 0.75, 1.0, 1.25, 1.5)  # times the config's size
    particles: tuple[int, ...] = (500, 2000, 8000, 32000)
    smoother_frames: int = 200
    smoother_lag_s: float = 10.0  # the fixed-lag smoother's window (s) in the smoother rows
    seconds_per_measurement: float = 5.0
    seed: int = 0
    device: str = "cpu"
    run: bool = True  # time the whole pipeline (python -m rslpf.run) on run_drive
    run_drive: str = "robotcar_01"
    run_frames: int = 0  # 0: the whole drive


def timing(samples: list[float]) -> dict[str, float]:
    return {"min_ms": float(min(samples)), "median_ms": float(statistics.median(samples))}


def count_flops(fn: Callable[[], object]) -> int:
    """FLOPs of one call as FlopCounterMode counts them (convolutions, matrix products)."""
    with FlopCounterMode(display=False) as counter:
        fn()
    return int(counter.get_total_flops())


def correlation_fft_flops(config: NetConfig, batch: int = 1) -> int:
    """An estimate of the correlation's FFT work, which FlopCounterMode does not count: two
    real 2-D FFTs per embedding channel and one inverse (~2.5 L^2 log2 L^2 each on the padded
    L x L grid), plus the complex products (8 flops per bin and channel)."""
    from rslpf.net.correlation import fast_fft_size

    n, m, c = config.image_size, config.search_radius_px, config.embedding.out_channels
    size = fast_fft_size(n + m)
    one = 2.5 * size * size * np.log2(size * size)
    return int(batch * ((2 * c + 1) * one + 8 * c * size * (size // 2 + 1)))


def _sync(device: torch.device) -> Callable[[], None]:
    return torch.cuda.synchronize if device.type == "cuda" else (lambda: None)


def measure(fn: Callable[[], object], cfg: SpeedConfig, device: torch.device) -> dict[str, float]:
    """min and median ms of ``fn`` over ``cfg.repeats`` runs after ``cfg.warmup``; slow calls
    (the paper config on a CPU) get fewer repeats, about ``cfg.seconds_per_measurement`` in all."""
    sync = _sync(device)
    t0 = time.perf_counter()
    fn()  # the first warm-up run, timed to size the rest
    sync()
    first = time.perf_counter() - t0
    repeats = max(2, min(cfg.repeats, int(cfg.seconds_per_measurement / max(first, 1e-6))))
    warmup = max(0, min(cfg.warmup - 1, repeats))
    return {**timing(time_ms(fn, warmup, repeats, sync)), "repeats": repeats}


def hardware_peaks(cfg: SpeedConfig, device: torch.device) -> dict:
    """GFLOP/s of a plain float32 3 x 3 convolution (64 -> 64 channels at 128 px) and of a
    square matrix product (float32 and bfloat16), timed like the stages (min over repeats)."""
    gen = torch.Generator().manual_seed(cfg.seed)
    n = 512 if cfg.quick else 1024
    a, b = (torch.rand(n, n, generator=gen).to(device) for _ in range(2))
    a16, b16 = a.bfloat16(), b.bfloat16()
    x = torch.rand(1, 64, 128, 128, generator=gen).to(device)
    w = torch.rand(64, 64, 3, 3, generator=gen).to(device)
    out = {}
    with torch.inference_mode():
        for name, fn, label in (
            ("matmul", lambda: a @ b, f"{n} x {n} @ {n} x {n}"),
            ("matmul_bf16", lambda: a16 @ b16, f"{n} x {n} @ {n} x {n}, bfloat16"),
            ("conv3x3", lambda: torch.nn.functional.conv2d(x, w, padding=1), "64 -> 64 ch, 128 x 128 px"),
        ):
            flops = count_flops(fn)
            t = measure(fn, cfg, device)
            out[name] = {"shape": label, "gflop": flops / 1e9, **t, "gflops": flops / 1e9 / (t["min_ms"] * 1e-3)}
    return out


def best_peaks(*runs: dict) -> dict:
    """Per benchmark, the run with the shortest time: a shared machine's peak is what it
    reaches when nothing slows it down, so it is measured at the start and at the end."""
    return {k: min((r[k] for r in runs), key=lambda t: t["min_ms"]) for k in runs[0]}


def with_peak_fractions(nets: dict, conv_gflops: float) -> None:
    """Add each stage's share of the convolution peak (GFLOP/s over GFLOP/s)."""
    for net in nets.values():
        for stage in net["stages"].values():
            stage["fraction_of_conv_peak"] = stage["gflops"] / conv_gflops


def random_inputs(net: RSLNet, batch: int, seed: int, device: torch.device) -> tuple[torch.Tensor, ...]:
    gen = torch.Generator().manual_seed(seed)
    n, c = net.config.image_size, net.config.satellite_channels
    return (
        torch.rand(batch, 1, n, n, generator=gen).to(device),
        torch.rand(batch, c, n, n, generator=gen).to(device),
        torch.zeros(batch, device=device),
    )


def net_stages(config: NetConfig, cfg: SpeedConfig, device: torch.device) -> dict:
    """Per-stage time and FLOPs of one localisation (batch 1); ``with_peak_fractions`` adds
    each stage's share of the conv peak."""
    torch.manual_seed(cfg.seed)
    net = RSLNet(config).eval().to(device)
    radar, sat, theta0 = random_inputs(net, 1, cfg.seed, device)
    stages = {}
    fft, passes = correlation_fft_flops(config), fft_passes(config)
    with torch.inference_mode():
        for key, label, fn in stage_calls(net, radar, sat, theta0):
            flops = count_flops(fn) + fft * passes.get(key, 0)
            t = measure(fn, cfg, device)
            achieved = flops / 1e9 / (t["min_ms"] * 1e-3)
            stages[key] = {"label": label, **t, "gflop": flops / 1e9, "gflops": achieved}
        out = net(radar, sat, theta0)
    return {
        "net_config": config.to_dict(),
        "parameters": net.parameter_counts(),
        "stages": stages,
        "estimators": estimator_updates(net, out, cfg, (cfg.particles[0] if cfg.quick else 2000,)),
    }


def estimator_updates(net: RSLNet, out, cfg: SpeedConfig, particles: tuple[int, ...]) -> dict:
    """The particle filter's predict and update (with this net's Measurement, N particles), in
    the config ``python -m rslpf.run`` uses (GNSS bias model and map alignment on)."""
    from rslpf.estimators.filter import ParticleFilter, ParticleFilterConfig
    from rslpf.sensor.model import SensorModel

    m = SensorModel(net).measurements_from_output(out, np.zeros((1, 3)), {})[0]
    rows = {}
    for n in particles:
        rng = np.random.default_rng(cfg.seed)
        pf = ParticleFilter(replace(ParticleFilterConfig(), n_particles=n))
        pf.initialise(np.zeros(2), 5.0, 0.0, 0.1, rng)
        reps = max(cfg.repeats * 3, 5)
        rows[str(n)] = {
            "predict": _us_to_ms(time_us(lambda pf=pf, rng=rng: pf.predict(ODOMETRY, rng, 0.25), reps, cfg.warmup)),
            "update": _us_to_ms(time_us(lambda pf=pf: pf.update(m), reps, cfg.warmup)),
        }
    return {"filter": rows, "surface_cells": int(m.log_surface.size), "headings": int(m.headings.size)}


def _us_to_ms(t: tuple[float, float]) -> dict[str, float]:
    return {"min_ms": t[0] * 1e-3, "median_ms": t[1] * 1e-3}


def smoother_updates(cfg: SpeedConfig) -> dict:
    """ms per frame of the smoother over a synthetic drive, in the config ``python -m rslpf.run``
    uses (GNSS bias model and map alignment), the same with a fixed lag of ``smoother_lag_s``, and
    without bias and alignment (each fix an independent prior): incremental add_frame (median, and
    over the last quarter of the drive, where the graph is largest) and batch Levenberg-Marquardt."""
    from rslpf.estimators.presets import smoother_preset
    from rslpf.estimators.smoother import PoseGraphSmoother, SmootherConfig, smooth_drive
    from rslpf.estimators.synthetic import (
        SyntheticDriveConfig,
        SyntheticSensorConfig,
        synthetic_drive,
        synthetic_measurements,
    )

    rng = np.random.default_rng(cfg.seed)
    n = 40 if cfg.quick else cfg.smoother_frames
    drive = synthetic_drive(SyntheticDriveConfig(n_frames=n), rng)
    meas = synthetic_measurements(drive.poses, SyntheticSensorConfig(), rng)
    dts = np.diff(drive.timestamps.astype(np.float64)) * 1e-6
    pipeline = SmootherConfig()  # the tuned preset, which rslpf.run runs
    configs = {
        "pipeline": pipeline,
        "pipeline_lag": replace(pipeline, fixed_lag_s=cfg.smoother_lag_s),
        "plain": smoother_preset("plain"),
    }
    res: dict = {"frames": n}
    for name, config in configs.items():
        sm = PoseGraphSmoother(config, incremental=True)
        per = []
        for i in range(n):
            t0 = time.perf_counter()
            sm.add_frame(
                drive.odometry[i],
                meas[i],
                drive.gnss[i],
                float(drive.gnss_sigma[i]),
                dts[i - 1] if i else None,
                drive.poses[0] if i == 0 else None,
            )
            per.append(1e3 * (time.perf_counter() - t0))
        res[name] = {
            "config": asdict(config),
            "isam2_add_frame": timing(per),
            "isam2_last_quarter": timing(per[-max(1, n // 4) :]),
        }
        if config.fixed_lag_s is None:  # batch ignores the lag
            t0 = time.perf_counter()
            smooth_drive(drive, meas, config, covariances=False)
            res[name]["batch_lm_per_frame_ms"] = 1e3 * (time.perf_counter() - t0) / n
    return res


def scaled_config(config: NetConfig, size_factor: float = 1.0, range_factor: float = 1.0) -> NetConfig:
    """``config`` at another image size (the selector's input size and the search radius in
    pixels scaled alike) and/or heading range (same step)."""
    d = config.to_dict()
    n = max(16, int(round(config.image_size * size_factor / 8)) * 8)
    s = n / config.image_size
    d["image_size"] = n
    if config.rotation.input_size:
        d["rotation"]["input_size"] = max(8, int(round(config.rotation.input_size * s)))
    d["correlation"]["search_radius_m"] = max(1, int(round(config.search_radius_px * s))) * config.resolution
    d["heading_range_rad"] = min(config.heading_range_rad * range_factor, np.pi - 1e-6)
    d["name"] = f"{config.name}@{n}px,±{np.degrees(d['heading_range_rad']):.4g}deg"
    return NetConfig.from_dict(d)


def forward_ms(config: NetConfig, cfg: SpeedConfig, device: torch.device, batch: int = 1) -> dict:
    torch.manual_seed(cfg.seed)
    net = RSLNet(config).eval().to(device)
    radar, sat, theta0 = random_inputs(net, batch, cfg.seed, device)
    with torch.inference_mode():
        rot = measure(lambda: net.rotation(radar, sat, theta0), cfg, device)
        full = measure(lambda: net(radar, sat, theta0), cfg, device)
    return {"rotation_selector": rot, "full_forward": full}


def scaling(config: NetConfig, cfg: SpeedConfig, device: torch.device) -> dict:
    """Time against the heading search range, the image size and the number of particles."""
    heading = []
    for f in cfg.heading_range_factors:
        c = scaled_config(config, range_factor=f)
        heading.append(
            {
                "range_deg": float(np.degrees(c.heading_range_rad)),
                "headings": c.num_headings,
                **forward_ms(c, cfg, device),
            }
        )
    size = []
    for f in cfg.image_size_factors:
        c = scaled_config(config, size_factor=f)
        size.append(
            {
                "image_size": c.image_size,
                "rotation_input_size": c.rotation_input_size,
                "search_radius_px": c.search_radius_px,
                **forward_ms(c, cfg, device),
            }
        )
    torch.manual_seed(cfg.seed)
    net = RSLNet(config).eval().to(device)
    with torch.inference_mode():
        out = net(*random_inputs(net, 1, cfg.seed, device))
    filt = estimator_updates(net, out, cfg, cfg.particles)["filter"]
    particles = [{"particles": int(n), **v} for n, v in filt.items()]
    return {"heading_range": heading, "image_size": size, "particles": particles}


def _agreement(ref, out) -> dict[str, float]:
    """How far an optimised pass's outputs are from the reference (float32, inference_mode)."""
    return {
        "max_abs_diff_alpha": float((out.alpha.float() - ref.alpha).abs().max()),
        "max_abs_diff_surface": float((out.surface.float() - ref.surface).abs().max()),
        "max_abs_diff_offset_soft_m": float((out.offset_soft.float() - ref.offset_soft).abs().max()),
    }


def optimisations(config: NetConfig, cfg: SpeedConfig, device: torch.device) -> dict:
    """Full-pass time (batch 1 unless said) under each inference setting, its speed-up over
    inference_mode in float32 and how far its outputs move."""
    import copy

    torch.manual_seed(cfg.seed)
    net = RSLNet(config).eval().to(device)
    radar, sat, theta0 = random_inputs(net, 1, cfg.seed, device)
    rows: dict[str, dict] = {}

    def attempt(name: str, run: Callable[[], dict]) -> None:
        try:
            rows[name] = run()
        except (RuntimeError, NotImplementedError, TypeError) as exc:  # an unsupported setting is a result
            rows[name] = {"error": f"{type(exc).__name__}: {exc}"[:400]}

    with torch.inference_mode():
        ref = net(radar, sat, theta0)
        rows["inference_mode"] = measure(lambda: net(radar, sat, theta0), cfg, device)

    def no_grad() -> dict:
        with torch.no_grad():
            return measure(lambda: net(radar, sat, theta0), cfg, device)

    def channels_last() -> dict:
        cl = torch.channels_last
        net_cl = copy.deepcopy(net).to(memory_format=cl)
        r, s = radar.contiguous(memory_format=cl), sat.contiguous(memory_format=cl)
        with torch.inference_mode():
            return {**measure(lambda: net_cl(r, s, theta0), cfg, device), **_agreement(ref, net_cl(r, s, theta0))}

    def bfloat16() -> dict:
        with torch.inference_mode(), torch.autocast(device.type, dtype=torch.bfloat16):
            t = measure(lambda: net(radar, sat, theta0), cfg, device)
            return {**t, **_agreement(ref, net(radar, sat, theta0))}

    def one_thread() -> dict:
        before = torch.get_num_threads()
        torch.set_num_threads(1)
        try:
            with torch.inference_mode():
                return measure(lambda: net(radar, sat, theta0), cfg, device)
        finally:
            torch.set_num_threads(before)

    def batch_of_4() -> dict:
        r4, s4, t4 = random_inputs(net, 4, cfg.seed, device)
        with torch.inference_mode():
            t = measure(lambda: net(r4, s4, t4), cfg, device)
        return {"min_ms": t["min_ms"] / 4, "median_ms": t["median_ms"] / 4, "note": "per frame of a batch of 4"}

    def headings_one_by_one() -> dict:
        grid = net.rotation.default_deltas

        def loop() -> None:
            for k in range(grid.numel()):
                net.rotation(radar, sat, theta0, grid[k : k + 1])

        with torch.inference_mode():
            batched = measure(lambda: net.rotation(radar, sat, theta0), cfg, device)
            looped = measure(loop, cfg, device)
        return {
            **looped,
            "note": f"rotation selector only, {grid.numel()} calls of one heading",
            "batched_min_ms": batched["min_ms"],
        }

    for name, run in (
        ("no_grad", no_grad),
        ("channels_last", channels_last),
        ("bfloat16_autocast", bfloat16),
        ("threads_1", one_thread),
        ("batch_4", batch_of_4),
        ("headings_one_by_one", headings_one_by_one),
    ):
        attempt(name, run)
    if cfg.compile:
        attempt("torch_compile", lambda: compiled(net, radar, sat, theta0, ref, cfg, device))
    base = rows["inference_mode"]["min_ms"]
    for r in rows.values():
        if "min_ms" in r:
            ref_ms = r.get("batched_min_ms", base)
            r["speedup"] = ref_ms / r["min_ms"]
    return rows


def compiled(net: RSLNet, radar, sat, theta0, ref, cfg: SpeedConfig, device: torch.device) -> dict:
    """torch.compile (inductor): the first call's time (compilation) and the steady state."""
    try:
        fn = torch.compile(net)
        t0 = time.perf_counter()
        with torch.inference_mode():
            out = fn(radar, sat, theta0)
            first = time.perf_counter() - t0
            t = measure(lambda: fn(radar, sat, theta0), cfg, device)
    except Exception as exc:  # inductor fails in backend-specific ways (compiler, codegen): report it
        return {"error": f"{type(exc).__name__}: {exc}"[:400]}
    return {**t, "compile_s": first, **_agreement(ref, out)}


def speed_markdown(res: dict) -> str:
    m, hw = res["machine"], res["hardware"]
    conv, mm = hw["conv3x3"]["gflops"], hw["matmul"]["gflops"]
    busy = m["load_average_1min"] > 0.5 * (m["cores"] or 1)
    lines = (
        ["# Speed", ""]
        + (
            [
                f"**Warning: the machine was busy (load average {m['load_average_1min']:.1f} on "
                f"{m['cores']} cores): other processes share the cores, so these timings "
                "(multi-threaded ones above all) are not the hardware's.**",
                "",
            ]
            if busy
            else []
        )
        + [
            f"{m['cpu']} ({m['cores']} cores, load average {m['load_average_1min']:.1f} at the start), torch "
            f"{m['torch']}, {m['threads']} threads, device {m['device']}. "
            f"Min over {res['config']['repeats']} runs after {res['config']['warmup']} warm-up runs (fewer for "
            f"calls slower than {res['config']['seconds_per_measurement'] / res['config']['repeats']:.2g} s)"
            + (" (**quick run**: few repeats, not for quoting)" if res["config"]["quick"] else "")
            + ".",
            "",
            f"What the hardware reaches, measured in this run (the better of a measurement at its start and one "
            f"at its end): matrix product {mm:.1f} GFLOP/s "
            f"({hw['matmul']['shape']}; in bfloat16 {hw['matmul_bf16']['gflops']:.1f}), 3 x 3 convolution "
            f"{conv:.1f} GFLOP/s ({hw['conv3x3']['shape']}).",
            "",
        ]
    )
    for name, r in res["nets"].items():
        rows = [
            [s["label"], s["min_ms"], s["median_ms"], s["gflop"], s["gflops"], 100 * s["fraction_of_conv_peak"]]
            for s in r["stages"].values()
        ]
        est = r["estimators"]
        for n, f in est["filter"].items():
            rows += [
                [
                    f"particle filter predict ({n} particles)",
                    f["predict"]["min_ms"],
                    f["predict"]["median_ms"],
                    None,
                    None,
                    None,
                ],
                [
                    f"particle filter update ({n} particles, {est['surface_cells']} cells, {est['headings']} headings)",
                    f["update"]["min_ms"],
                    f["update"]["median_ms"],
                    None,
                    None,
                    None,
                ],
            ]
        lines += [
            f"## Net config `{name}` ({r['net_config']['image_size']} px at {r['net_config']['resolution']} "
            f"m/px, {r['parameters']['total']:,} parameters)",
            "",
            markdown_table(["stage", "min ms", "median ms", "GFLOP", "GFLOP/s", "% of conv peak"], rows),
            "",
        ]
    sm, rows = res["smoother"], []
    lag = res["config"]["smoother_lag_s"]
    for name, label in (
        ("pipeline", "as rslpf.run (GNSS bias, map alignment)"),
        ("pipeline_lag", f"the same, fixed lag {lag:g} s"),
        ("plain", "fixes as priors"),
    ):
        r, online = sm[name], "fixed-lag add_frame" if name == "pipeline_lag" else "iSAM2 add_frame"
        rows += [
            [
                f"{label}: {online} ({sm['frames']} frames)",
                r["isam2_add_frame"]["min_ms"],
                r["isam2_add_frame"]["median_ms"],
            ],
            [
                f"{label}: {online}, last quarter",
                r["isam2_last_quarter"]["min_ms"],
                r["isam2_last_quarter"]["median_ms"],
            ],
        ]
        if "batch_lm_per_frame_ms" in r:
            rows.append([f"{label}: batch Levenberg-Marquardt, whole drive / frames", r["batch_lm_per_frame_ms"], None])
    lines += ["## Smoother", "", markdown_table(["update", "ms per frame (min)", "median"], rows), ""]
    sc, base = res["scaling"], res["config"]["configs"][0]
    lines += [
        f"## Scaling (`{base}`)",
        "",
        "Heading search range (1 degree steps):",
        "",
        markdown_table(
            ["range (°)", "headings", "h min ms", "full pass min ms"],
            [
                [r["range_deg"], r["headings"], r["rotation_selector"]["min_ms"], r["full_forward"]["min_ms"]]
                for r in sc["heading_range"]
            ],
        ),
        "",
        "Image size (selector input and search radius in pixels scaled alike):",
        "",
        markdown_table(
            ["image px", "h input px", "search radius px", "h min ms", "full pass min ms"],
            [
                [
                    r["image_size"],
                    r["rotation_input_size"],
                    r["search_radius_px"],
                    r["rotation_selector"]["min_ms"],
                    r["full_forward"]["min_ms"],
                ]
                for r in sc["image_size"]
            ],
        ),
        "",
        "Particles:",
        "",
        markdown_table(
            ["particles", "predict min ms", "update min ms"],
            [[r["particles"], r["predict"]["min_ms"], r["update"]["min_ms"]] for r in sc["particles"]],
            digits=3,
        ),
        "",
    ]
    rows = []
    for name, r in res["optimisations"].items():
        if "error" in r:
            rows.append([name, "failed", None, None, r["error"][:120]])
            continue
        diff = r.get("max_abs_diff_surface")
        rows.append(
            [
                name,
                r["min_ms"],
                r.get("speedup"),
                diff,
                r.get("note", "") + (f" compile {r['compile_s']:.0f} s" if "compile_s" in r else ""),
            ]
        )
    lines += [
        f"## What makes inference faster (`{base}`, full pass)",
        "",
        markdown_table(["setting", "min ms", "speed-up", "max |Δ surface|", "note"], rows, digits=3),
        "",
        f"Verdict: {verdict(res['optimisations'])}",
        "",
    ]
    lines += onnx_markdown(res.get("onnxruntime"), base)
    lines += run_markdown(res.get("run"))
    return "\n".join(lines)


def onnx_markdown(rows: dict | None, base: str) -> list[str]:
    """The ONNX Runtime section of speed.md (empty when it was not run)."""
    if rows is None:
        return []
    head = [f"## ONNX Runtime against PyTorch (`{base}`, the convolutional networks)", ""]
    if "error" in rows:
        return [*head, f"Not measured: {rows['error']}.", ""]
    table = [
        [name, r["torch_min_ms"], r["onnxruntime_min_ms"], r["speedup"], r.get("max_abs_diff")]
        for name, r in rows.items()
    ]
    return [
        *head,
        "PyTorch in inference_mode with channels_last; ONNX Runtime's CPU provider, all graph "
        "optimisations, the same threads. Warps, softmax and the FFT correlation stay in PyTorch.",
        "",
        markdown_table(
            ["network", "torch min ms", "onnxruntime min ms", "speed-up", "max |Δ output|"], table, digits=3
        ),
        "",
    ]


def verdict(rows: dict) -> str:
    """One sentence naming the settings that beat float32 inference_mode by more than 5%."""
    helps = [
        f"{k} ({r['speedup']:.2f}x)"
        for k, r in rows.items()
        if r.get("speedup", 0) > 1.05 and k not in ("inference_mode", "threads_1")
    ]
    return ("helps: " + ", ".join(helps)) if helps else "nothing beat float32 inference_mode by more than 5%."


RUN_STAGES = (
    ("seconds_per_frame", "whole frame (loop and smoother)"),
    ("seconds_per_frame_scan", "scan simulated or read"),
    ("seconds_per_frame_data", "loop's wait for the scan"),
    ("seconds_per_frame_network", "network at both priors"),
    ("seconds_per_frame_filter", "particle filter"),
    ("seconds_per_frame_smoother", "smoother (batch, per frame)"),
)


RUN_TIMEOUT_S = 3600  # the whole run's limit (robotcar_01 takes about 3 minutes on 2 cores)


def end_to_end(cfg: SpeedConfig) -> dict:
    """``python -m rslpf.run`` on ``cfg.run_drive`` in a process of its own (its own peak
    memory), as a user runs it: its per-frame stages from its metrics.json, and the wall clock."""
    import subprocess
    import tempfile

    with tempfile.TemporaryDirectory(prefix="rslpf-speed-run-") as tmp:
        out = Path(tmp) / "run"
        cmd = [sys.executable, "-m", "rslpf.run", "--drive", cfg.run_drive, "--out", str(out), "--device", cfg.device]
        if cfg.run_frames:
            cmd += ["--frames", str(cfg.run_frames)]
        t0 = time.perf_counter()
        try:
            done = subprocess.run(cmd, capture_output=True, text=True, timeout=RUN_TIMEOUT_S)
        except subprocess.TimeoutExpired:
            return {"error": f"{' '.join(cmd[1:5])} took over {RUN_TIMEOUT_S} s"}
        wall = time.perf_counter() - t0
        if done.returncode != 0:
            tail = (done.stderr.strip().splitlines() or ["(no output)"])[-1]
            return {"error": f"{' '.join(cmd[1:5])} failed with status {done.returncode}: {tail}"}
        metrics = json.loads((out / "metrics.json").read_text())
    return {
        "command": "python -m rslpf.run --drive "
        + cfg.run_drive
        + (f" --frames {cfg.run_frames}" if cfg.run_frames else ""),
        "frames": metrics["frames"],
        "wall_clock_s": wall,
        "seconds_total": metrics["seconds_total"],
        "seconds_load_drive": metrics["seconds_load_drive"],
        "peak_rss_mb": metrics["peak_rss_mb"],
        "heap_trim_history_mb": metrics.get("heap_trim_history_mb"),
        "torch_threads": metrics.get("torch_threads"),
        "prefetch": metrics.get("prefetch"),
        "heading_mode": metrics["heading_mode"],
        "ms_per_frame": {key: 1e3 * metrics[key] for key, _ in RUN_STAGES if key in metrics},
        "e_xy_mean": {k: metrics[k]["e_xy_mean"] for k in ("per_frame", "particle_filter", "smoother")},
    }


def run_markdown(run: dict | None) -> list[str]:
    """The whole-run section of speed.md (empty when it was not run)."""
    if run is None:
        return []
    head = ["## The whole run", ""]
    if "error" in run:
        return [*head, f"Not measured: {run['error']}.", ""]
    rows = [[label, run["ms_per_frame"][key]] for key, label in RUN_STAGES if key in run["ms_per_frame"]]
    e = run["e_xy_mean"]
    return [
        *head,
        f"`{run['command']}`: {run['frames']} frames in {run['wall_clock_s']:.0f} s wall clock "
        f"({run['seconds_load_drive']:.1f} s to load or generate the drive), peak resident memory "
        f"{run['peak_rss_mb']:.0f} MB; heading mode {run['heading_mode']}, {run['torch_threads']} torch "
        f"thread(s), scans {'prefetched in a background thread' if run['prefetch'] else 'made in the loop'}. "
        "Mean e_xy: "
        + ", ".join(
            f"{label} {'-' if e[k] is None else f'{e[k]:.2f} m'}"
            for k, label in (("per_frame", "per-frame"), ("particle_filter", "filter"), ("smoother", "smoother"))
        )
        + ".",
        "",
        markdown_table(["stage", "ms per frame"], rows),
        "",
        "With prefetching the scan is made beside the network, so the stages add up to more than the frame.",
        "",
    ]


def run_speed(cfg: SpeedConfig) -> dict:
    from rslpf.net.config import resolve_net_config

    torch.set_num_threads(cfg.threads)
    device = torch.device(cfg.device)
    configs = {name: resolve_net_config(name) for name in cfg.configs}
    hw = hardware_peaks(cfg, device)
    cpu = (
        next(
            (
                ln.split(":", 1)[1].strip()
                for ln in Path("/proc/cpuinfo").read_text().splitlines()
                if ln.startswith("model name")
            ),
            platform.processor(),
        )
        if Path("/proc/cpuinfo").is_file()
        else platform.processor()
    )
    res = {
        "config": asdict(cfg),
        "machine": {
            "cpu": cpu,
            "cores": os.cpu_count(),
            "threads": torch.get_num_threads(),
            "torch": torch.__version__,
            "device": str(device),
            "load_average_1min": os.getloadavg()[0],
        },
        "hardware": hw,
        "nets": {},
    }
    for name, config in configs.items():
        print(f"stages of {name} ...", file=sys.stderr)
        res["nets"][name] = net_stages(config, cfg, device)
    first = configs[cfg.configs[0]]
    print("smoother, scaling, optimisations ...", file=sys.stderr)
    res["smoother"] = smoother_updates(cfg)
    res["scaling"] = scaling(first, cfg, device)
    res["optimisations"] = optimisations(first, cfg, device)
    if cfg.onnx and device.type == "cpu":
        print("onnxruntime ...", file=sys.stderr)
        torch.manual_seed(cfg.seed)
        res["onnxruntime"] = onnx_runtime_rows(RSLNet(first), lambda fn: measure(fn, cfg, device), cfg.threads)
    if cfg.run:
        print(f"python -m rslpf.run --drive {cfg.run_drive} ...", file=sys.stderr)
        res["run"] = end_to_end(cfg)
    res["hardware"] = best_peaks(hw, hardware_peaks(cfg, device))
    with_peak_fractions(res["nets"], res["hardware"]["conv3x3"]["gflops"])
    out = Path(cfg.out)
    out.mkdir(parents=True, exist_ok=True)
    write_report(out / "speed.json", json_ready(res))
    (out / "speed.md").write_text(speed_markdown(res))
    return res


def parse_args(argv: list[str] | None = None) -> SpeedConfig:
    """The SpeedConfig of a command line; every option is checked while parsing."""
    p = ArgumentParser(prog="python benchmarks/speed.py", description=__doc__.split("\n\n")[0])
    p.add_argument(
        "--configs",
        nargs="+",
        default=None,
        help="net configs: cpu, paper or NetConfig JSON files (default cpu paper; --quick: cpu)",
    )
    p.add_argument("--threads", type=positive_int, default=2, help="torch threads (>= 1)")
    p.add_argument(
        "--repeats", type=positive_int, default=None, help="timed runs per measurement (default 10; quick 2)"
    )
    p.add_argument("--warmup", type=non_negative_int, default=None, help="untimed runs first (default 3; quick 1)")
    p.add_argument("--quick", action="store_true", help="few repeats, short sweeps, no torch.compile (CI)")
    p.add_argument("--no-compile", action="store_true", help="skip torch.compile (it can take minutes)")
    p.add_argument("--no-onnx", action="store_true", help="skip the ONNX Runtime comparison")
    p.add_argument("--device", default="cpu", type=torch_device)
    p.add_argument("--seed", type=non_negative_int, default=0)
    p.add_argument(
        "--run",
        action=argparse.BooleanOptionalAction,
        default=None,
        help="time the whole pipeline, python -m rslpf.run, in a process of its own (default on; --quick off)",
    )
    p.add_argument("--run-drive", default=SpeedConfig.run_drive, help="the drive of --run")
    p.add_argument("--run-frames", type=non_negative_int, default=0, help="frames of --run (0: the whole drive)")
    p.add_argument("--out", type=output_folder, default=str(RESULTS), help="folder for speed.md and speed.json")
    a = p.parse_args(argv)
    if a.configs:
        from rslpf.net.config import resolve_net_config

        for name in a.configs:  # unknown names and unreadable files, before any timing
            resolve_net_config(name)
    cfg = SpeedConfig(
        out=str(a.out),
        threads=a.threads,
        quick=a.quick,
        compile=not (a.no_compile or a.quick),
        onnx=not (a.no_onnx or a.quick),
        seed=a.seed,
        device=a.device,
    )
    if a.quick:
        cfg = replace(
            cfg,
            configs=("cpu",),
            repeats=2,
            warmup=1,
            heading_range_factors=(0.5, 1.0),
            image_size_factors=(0.75, 1.0),
            particles=(500, 2000),
            run=False,
        )
    if a.configs:
        cfg = replace(cfg, configs=tuple(a.configs))
    return replace(
        cfg,
        run=cfg.run if a.run is None else a.run,
        run_drive=a.run_drive,
        run_frames=a.run_frames,
        repeats=a.repeats if a.repeats is not None else cfg.repeats,
        warmup=a.warmup if a.warmup is not None else cfg.warmup,
    )


@cli_main
def main(argv: list[str] | None = None) -> int:
    cfg = parse_args(argv)
    res = run_speed(cfg)
    print(speed_markdown(res))
    print(f"wrote {cfg.out}/speed.md and speed.json")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
