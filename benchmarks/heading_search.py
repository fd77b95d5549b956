"""How RSL-Net should pick its heading: h alone, h's candidates re-scored, or every heading.

On validation pairs (worlds never trained on), every heading of the grid gets one exact pass of
g, e_A, e_B and p, so each strategy below is scored on the same passes:

- ``h (paper)``: the network's own forward pass, heading = argmax alpha (soft-selected radar);
- ``h top-k re-scored``: h's k best headings (non-maximum suppression, ``--spacing`` steps)
  and the one whose correlation has the largest log-partition (``rslpf.net.rescore``);
- ``all headings``: the largest log-partition over the whole grid (k = K; K passes of g);
- ``... + embedding volume``: from a base heading's pass only, e_B rotated by every heading
  offset and correlated with e_A (Pix2Pix's 3D volume on RSL-Net's embeddings; one FFT
  correlation per heading, no further pass of g);
- ``orientation ...``: the same strategies with the headings proposed by the agreement of the
  radar's and the crop's edge orientations (``rslpf.net.orientation``, no network) instead of h.

Prints mean and median e_theta (deg) and e_xy (m, argmax of the chosen surface) per strategy:
``python benchmarks/heading_search.py --val-bank banks/val_v1.npz --pairs 200``.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np
import torch

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from rslpf.cache import write_report  # noqa: E402
from rslpf.cli import cli_main  # noqa: E402
from rslpf.data.pairs import PairBank, PairDataset  # noqa: E402
from rslpf.net.checkpoint import load_model  # noqa: E402
from rslpf.net.correlation import correlation_volume  # noqa: E402
from rslpf.net.orientation import orientation_scores  # noqa: E402
from rslpf.net.rescore import heading_candidates, relative_headings  # noqa: E402
from rslpf.net.rslnet import RSLNet  # noqa: E402
from rslpf.net.warp import rotate_north_up_many  # noqa: E402
from rslpf.sensor.model import DEFAULT_WEIGHTS  # noqa: E402


def _wrap(a: np.ndarray) -> np.ndarray:
    return np.angle(np.exp(1j * a))


@torch.inference_mode()
def pair_scores(model: RSLNet, item: dict, ks: tuple[int, ...], spacing: int) -> dict[str, tuple[float, float]]:
    """(e_theta deg, e_xy m) of every strategy on one validation pair."""
    radar, sat, prior = item["radar"][None], item["satellite"][None], item["prior_heading"][None]
    true_heading, true_offset = float(item["true_heading"]), item["offset"].numpy()

    def err(heading: float, offset: np.ndarray) -> tuple[float, float]:
        return float(np.degrees(abs(_wrap(heading - true_heading)))), float(np.linalg.norm(offset - true_offset))

    paper = model(radar, sat, prior, heading_mode="argmax")
    east, north = paper.offsets_east.numpy(), paper.offsets_north.numpy()
    s = east.size

    def argmax_offset(logits: torch.Tensor) -> np.ndarray:
        flat = int(logits.flatten().argmax())
        return np.array([east[flat % s], north[flat // s]])

    out = {"h (paper)": err(float(paper.heading), paper.offset_argmax[0].numpy())}
    # the paper's pass keeps h's alpha and grid: no second pass of h
    headings = paper.headings[0].numpy()
    k_all = headings.size
    rotated = rotate_north_up_many(radar, paper.headings)[0]
    emb_a = model.embed_a(model.generator(rotated, sat.expand(k_all, -1, -1, -1)))
    emb_b = model.embed_b(rotated)
    logits = model.correlation(emb_a, emb_b).logits
    evidence = torch.logsumexp(logits.flatten(1), 1)

    def pick(index: int) -> tuple[float, float]:
        return err(float(headings[index]), argmax_offset(logits[index]))

    def volume(base: int) -> tuple[float, float]:
        rel = relative_headings(paper.headings, paper.headings[:, base])
        vol = correlation_volume(model.correlation, emb_a[base : base + 1], emb_b[base : base + 1], rel)[0]
        j = int(torch.logsumexp(vol.flatten(1), 1).argmax())
        return err(float(headings[j]), argmax_offset(vol[j]))

    h_best = int(paper.alpha[0].argmax())
    out["h argmax, exact pass"] = pick(h_best)
    out["h argmax + embedding volume"] = volume(h_best)
    for k in ks:
        cand = heading_candidates(paper.alpha, k, spacing)[0]  # the order of alpha is that of h's logits
        best = int(cand[evidence[cand].argmax()])
        out[f"h top-{k} re-scored"] = pick(best)
        out[f"h top-{k} re-scored + embedding volume"] = volume(best)
    orient = orientation_scores(radar, sat, paper.headings)  # (1, K), no network
    o_best = int(orient[0].argmax())
    out["orientation histogram (heading only)"] = err(float(headings[o_best]), np.full(2, np.nan))
    out["orientation, exact pass"] = pick(o_best)
    out["orientation + embedding volume"] = volume(o_best)
    for k in ks:
        cand = heading_candidates(orient, k, spacing)[0]
        best = int(cand[evidence[cand].argmax()])
        out[f"orientation top-{k} re-scored"] = pick(best)
        out[f"orientation top-{k} re-scored + embedding volume"] = volume(best)
    out[f"all {k_all} headings"] = pick(int(evidence.argmax()))
    return out


@cli_main
def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--weights", default=str(DEFAULT_WEIGHTS))
    p.add_argument("--val-bank", required=True, help="pair bank of validation worlds")
    p.add_argument("--pairs", type=int, default=200, help="random validation pairs (seeded)")
    p.add_argument("--candidates", type=int, nargs="+", default=[2, 3, 4, 5])
    p.add_argument("--spacing", type=int, default=3, help="grid steps between candidates")
    p.add_argument("--seed", type=int, default=1)
    p.add_argument("--threads", type=int, default=0, help="torch threads (0: torch's default)")
    p.add_argument("--out", default=None, help="write the table as JSON here")
    a = p.parse_args(argv)
    if a.threads:
        torch.set_num_threads(a.threads)
    model, _ = load_model(a.weights)
    ds = PairDataset(PairBank(a.val_bank))
    idx = np.random.default_rng(a.seed).choice(len(ds), min(a.pairs, len(ds)), replace=False)
    rows: dict[str, list[tuple[float, float]]] = {}
    for n, i in enumerate(idx):
        for name, e in pair_scores(model, ds[int(i)], tuple(a.candidates), a.spacing).items():
            rows.setdefault(name, []).append(e)
        if n % 50 == 0:
            print(f"{n} / {idx.size} pairs", file=sys.stderr)
    table = {}
    print(f"{'strategy':<42}{'e_theta mean':>13}{'median':>8}{'e_xy mean':>11}{'median':>8}")
    for name, errs in rows.items():
        e = np.array(errs)
        table[name] = dict(
            e_theta_mean_deg=float(e[:, 0].mean()),
            e_theta_median_deg=float(np.median(e[:, 0])),
            e_xy_mean=float(e[:, 1].mean()),
            e_xy_median=float(np.median(e[:, 1])),
        )
        t = table[name]
        print(
            f"{name:<42}{t['e_theta_mean_deg']:>13.2f}{t['e_theta_median_deg']:>8.2f}{t['e_xy_mean']:>11.2f}"
            f"{t['e_xy_median']:>8.2f}"
        )
    if a.out:
        write_report(a.out, dict(pairs=int(idx.size), weights=a.weights, table=table))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
