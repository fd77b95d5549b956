"""ONNX Runtime against PyTorch on RSL-Net's convolutional networks (for benchmarks/speed.py).

The warps of the rotation selector, the softmax and the FFT correlation stay in PyTorch
(ONNX has no real FFT operator for the exporter to target); what ONNX Runtime could take over
are the networks where the time goes: h's scoring network over all headings, g, e_A and e_B.
Each is exported (``torch.onnx.export``, opset 18) and timed in ONNX Runtime (CPU execution
provider, graph optimisations on, the same intra-op threads as torch) and in PyTorch
(inference_mode, channels_last as ``SensorModel`` uses on CPU) on the same inputs. Needs the
``speed`` extra (onnx, onnxscript, onnxruntime); without it the row says so.
"""

from __future__ import annotations

import contextlib
import io
import tempfile
from collections.abc import Callable
from pathlib import Path

import torch
from torch import nn

from rslpf.net.layers import standardise
from rslpf.net.rslnet import RSLNet


class HeadingScorer(nn.Module):
    """h's shared scoring network on the (B * K, 1 + C, n, n) radar-satellite pairs -> (B * K,)."""

    def __init__(self, net: RSLNet) -> None:
        super().__init__()
        self.rotation = net.rotation

    def forward(self, pair: torch.Tensor) -> torch.Tensor:
        r = self.rotation
        if r.standardise_inputs:
            pair = standardise(pair)
        return r.head(r.blocks(r.down(pair))).mean(dim=(1, 2, 3))


def conv_networks(net: RSLNet, batch: int = 1) -> dict[str, tuple[nn.Module, tuple[torch.Tensor, ...]]]:
    """The four networks and random inputs of one localisation's shapes (all headings)."""
    cfg = net.config
    n, k, c, m = cfg.image_size, cfg.num_headings, cfg.satellite_channels, cfg.rotation_input_size
    gen = torch.Generator().manual_seed(0)
    rand = lambda *shape: torch.rand(*shape, generator=gen)  # noqa: E731
    return {
        "rotation_scoring": (HeadingScorer(net), (rand(batch * k, 1 + c, m, m),)),
        "generator": (net.generator, (rand(batch, 1, n, n), rand(batch, c, n, n))),
        "embed_a": (net.embed_a, (rand(batch, 1, n, n),)),
        "embed_b": (net.embed_b, (rand(batch, 1, n, n),)),
    }


def onnx_runtime_rows(net: RSLNet, timer: Callable[[Callable[[], object]], dict], threads: int) -> dict:
    """Per network: PyTorch and ONNX Runtime min/median ms, speed-up, max |difference|; plus
    their sums. ``timer(fn)`` returns {"min_ms", "median_ms"} (speed.py's measure)."""
    try:
        import onnxruntime as ort
    except ImportError:
        return {"error": "onnxruntime not installed (pip install -e '.[speed]')"}
    net = net.eval()
    options = ort.SessionOptions()
    options.intra_op_num_threads = threads
    options.inter_op_num_threads = 1
    options.graph_optimization_level = ort.GraphOptimizationLevel.ORT_ENABLE_ALL
    # Idle ORT threads otherwise spin and steal the cores from the PyTorch timings.
    options.add_session_config_entry("session.intra_op.allow_spinning", "0")
    rows: dict[str, dict] = {}
    with tempfile.TemporaryDirectory() as tmp:
        for name, (module, inputs) in conv_networks(net).items():
            path = Path(tmp) / f"{name}.onnx"
            with torch.inference_mode():
                ref = module(*inputs).clone()
                module.to(memory_format=torch.channels_last)
                inputs_cl = tuple(x.contiguous(memory_format=torch.channels_last) for x in inputs)
                t_torch = timer(lambda m=module, x=inputs_cl: m(*x))
                module.to(memory_format=torch.contiguous_format)
            with contextlib.redirect_stdout(io.StringIO()):  # the exporter prints its progress
                torch.onnx.export(module, inputs, str(path), opset_version=18, dynamo=True, optimize=True)
            session = ort.InferenceSession(str(path), options, providers=["CPUExecutionProvider"])
            feed = {i.name: x.numpy() for i, x in zip(session.get_inputs(), inputs, strict=True)}
            out = session.run(None, feed)[0]
            t_ort = timer(lambda s=session, f=feed: s.run(None, f))
            del session
            rows[name] = {
                "torch_min_ms": t_torch["min_ms"],
                "torch_median_ms": t_torch["median_ms"],
                "onnxruntime_min_ms": t_ort["min_ms"],
                "onnxruntime_median_ms": t_ort["median_ms"],
                "speedup": t_torch["min_ms"] / t_ort["min_ms"],
                "max_abs_diff": float((torch.from_numpy(out) - ref).abs().max()),
            }
    total_torch = sum(r["torch_min_ms"] for r in rows.values())
    total_ort = sum(r["onnxruntime_min_ms"] for r in rows.values())
    rows["sum"] = {"torch_min_ms": total_torch, "onnxruntime_min_ms": total_ort, "speedup": total_torch / total_ort}
    return rows


def main(argv: list[str] | None = None) -> int:
    """``python benchmarks/speed_onnx.py [--config cpu] [--threads 2]``: the comparison alone."""
    import argparse
    import json
    import statistics
    import time

    from rslpf.net.config import resolve_net_config

    p = argparse.ArgumentParser(prog="python benchmarks/speed_onnx.py", description=__doc__.split("\n\n")[0])
    p.add_argument("--config", default="cpu", help="net config: cpu, paper or a NetConfig JSON file")
    p.add_argument("--threads", type=int, default=2)
    p.add_argument("--repeats", type=int, default=20)
    a = p.parse_args(argv)
    torch.set_num_threads(a.threads)

    def timer(fn: Callable[[], object]) -> dict:
        for _ in range(3):
            fn()
        times = []
        for _ in range(a.repeats):
            t0 = time.perf_counter()
            fn()
            times.append(1e3 * (time.perf_counter() - t0))
        return {"min_ms": min(times), "median_ms": statistics.median(times)}

    torch.manual_seed(0)
    rows = onnx_runtime_rows(RSLNet(resolve_net_config(a.config)), timer, a.threads)
    print(json.dumps(rows, indent=2))
    return 0 if "error" not in rows else 1


if __name__ == "__main__":
    raise SystemExit(main())
