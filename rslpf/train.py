"""Train RSL-Net in the paper's three stages: ``python -m rslpf.train --help``.

1. ``rotation``: the rotation selector h, L1 between its alpha-weighted image and the radar
   rotated north-up by the true heading;
2. ``generator``: g fed the TRUE rotated radar, L1 against the radar shifted into the crop's pose;
3. ``end_to_end``: everything, with only an L1 loss on the translation (metres); h and g at
   ``--pretrained-lr-scale`` x the learning rate (0 freezes them, as the shipped weights did).

Beyond the paper, and off by default where it changes the recipe: ``--rotation-nll-weight``
adds -log alpha(true heading) to stage 1's L1; the sampled training headings always include the
true bin's near neighbours; ``--init-from`` starts a fresh run from another run's modules.

Pairs come from cached banks (``python -m rslpf.data.bank``). Each stage has a budget in steps
and minutes; a checkpoint (model, optimiser, stage, step, RNG states, history) is written
atomically every ``checkpoint_every_s`` and at stage ends, and a rerun with the same ``--out``
resumes from it. Runs unchanged on CUDA (``--device cuda``) and under ``torchrun`` (DDP; gloo
on CPU, NCCL on GPU).
"""

from __future__ import annotations

import argparse
import json
from dataclasses import replace

from .cli import (
    ArgumentParser,
    cli_main,
    existing_file,
    int_at_least,
    non_negative_float,
    non_negative_int,
    output_folder,
    positive_float,
    positive_int,
    torch_device,
)
from .training.trainer import STAGE_MODULES, STAGES, TrainConfig, Trainer

__all__ = ["TrainConfig", "Trainer", "main", "parse_args", "STAGES", "STAGE_MODULES"]


def _parser() -> ArgumentParser:
    """The command line; every option is checked while parsing (``rslpf.cli``'s validators)."""
    p = ArgumentParser(prog="python -m rslpf.train", description=__doc__.split("\n\n")[0])
    p.add_argument(
        "--train-bank",
        required=True,
        nargs="+",
        type=existing_file,
        help="pair bank .npz (python -m rslpf.data.bank); several are merged",
    )
    p.add_argument("--val-bank", required=True, type=existing_file, help="validation pair bank .npz (held-out worlds)")
    p.add_argument(
        "--out", required=True, type=output_folder, help="run folder: checkpoint.pt, train_config.json, history"
    )
    p.add_argument("--net", default="cpu", help="net config: cpu, paper, or a NetConfig JSON file")
    p.add_argument("--device", default="cpu", type=torch_device, help="cpu, cuda, cuda:N (where this torch has it)")
    p.add_argument("--seed", type=non_negative_int, default=0)
    p.add_argument("--batch-size", type=positive_int, default=8)
    p.add_argument("--lr", type=positive_float, default=3e-4)
    p.add_argument(
        "--lr-schedule",
        choices=("constant", "cosine"),
        default="constant",
        help="learning rate over each stage's steps: constant, or a short linear warm-up then a half cosine to 0",
    )
    p.add_argument(
        "--steps", type=non_negative_int, nargs=3, metavar=("ROT", "GEN", "E2E"), help="step budget per stage"
    )
    p.add_argument(
        "--minutes", type=non_negative_float, nargs=3, metavar=("ROT", "GEN", "E2E"), help="time budget per stage"
    )
    p.add_argument("--train-headings", type=int_at_least(2), default=11, help="headings per training sample (>= 2)")
    p.add_argument(
        "--rotation-nll-weight",
        type=non_negative_float,
        default=0.0,
        help="rotation stage: add this weight x -log alpha at the true heading to the paper's L1 loss",
    )
    p.add_argument(
        "--pretrained-lr-scale",
        type=non_negative_float,
        default=1.0,
        help="end-to-end stage: learning rate of the pre-trained h and g relative to --lr (0 freezes them)",
    )
    p.add_argument("--val-every", type=positive_int, default=250, help="validate every N steps (>= 1)")
    p.add_argument("--threads", type=non_negative_int, default=0, help="torch threads (0: torch's default)")
    p.add_argument(
        "--init-from",
        type=existing_file,
        help="checkpoint whose --init-modules initialise a fresh run (e.g. a trained h)",
    )
    p.add_argument(
        "--init-modules",
        nargs="+",
        default=["rotation"],
        choices=["rotation", "generator", "embed_a", "embed_b", "correlation"],
    )
    p.add_argument(
        "--radar-clutter",
        type=non_negative_float,
        default=0.0,
        help="end to end: mean point returns added to each training radar image (rslpf.training.augment; 0: none)",
    )
    p.add_argument(
        "--radar-sector-dropout",
        type=non_negative_float,
        default=0.0,
        help="end to end: share of training radar images with a random sector blanked (0-1; 0: none)",
    )
    p.add_argument("--stop-after-steps", type=non_negative_int, default=0, help=argparse.SUPPRESS)
    return p


def parse_args(argv: list[str] | None = None) -> TrainConfig:
    """The TrainConfig of a command line; ConfigError (one line) for any bad option."""
    a = _parser().parse_args(argv)
    banks = [str(b) for b in a.train_bank]
    cfg = TrainConfig(
        train_bank=banks[0] if len(banks) == 1 else tuple(banks),
        val_bank=str(a.val_bank),
        out=str(a.out),
        net=a.net,
        device=a.device,
        seed=a.seed,
        batch_size=a.batch_size,
        lr=a.lr,
        lr_schedule=a.lr_schedule,
        train_headings=a.train_headings,
        rotation_nll_weight=a.rotation_nll_weight,
        pretrained_lr_scale=a.pretrained_lr_scale,
        val_every=a.val_every,
        threads=a.threads,
        init_from=None if a.init_from is None else str(a.init_from),
        init_modules=tuple(a.init_modules),
        stop_after_steps=a.stop_after_steps,
        radar_clutter=a.radar_clutter,
        radar_sector_dropout=a.radar_sector_dropout,
    )
    if a.steps:
        cfg = replace(cfg, steps=dict(zip(STAGES, a.steps, strict=True)))
    if a.minutes:
        cfg = replace(cfg, minutes=dict(zip(STAGES, a.minutes, strict=True)))
    return cfg


@cli_main
def main(argv: list[str] | None = None) -> int:
    cfg = parse_args(argv)
    result = Trainer(cfg).run()
    hist = result.get("history") or []
    if hist:
        print(json.dumps(hist[-1]))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
