"""Train a learned comparison method: ``python -m rslpf.baselines.train --help``.

    python -m rslpf.baselines.train --method rs_stn --train-bank train.npz --val-bank val.npz \\
        --out runs/rs_stn --init-from runs/rslnet/checkpoint.pt --steps 2000 --minutes 20

Each method's stages (``rslpf.baselines.registry``) run in order on pairs from cached banks
(``rslpf.data.pairs.PairBank``); stages whose modules come from RSL-Net (``--init-from``, frozen
unless ``--fine-tune``) are skipped. ``--steps`` and ``--minutes`` take one total, split over
the stages left by the method's stage weights, or one value per stage. A checkpoint (model,
optimiser, stage, step, RNG state, history) is written atomically every
``--checkpoint-every`` seconds and at stage ends; a rerun with the same ``--out`` resumes from
it. Validation figures (the metrics module's e_x, e_y, e_theta, e_xy on the validation bank)
go into the history; at the end the inference weights are exported to ``OUT/weights.pt``
(half precision, int8 where half exceeds 10 MB) with ``OUT/weights.json`` beside them.
"""

from __future__ import annotations

import argparse
import json
import logging
import sys
from dataclasses import asdict, dataclass, field
from pathlib import Path

import numpy as np
import torch
from torch.utils.data import DataLoader, RandomSampler, Subset

from ..cache import write_report
from ..cli import (
    ArgumentParser,
    cli_main,
    existing_file,
    non_negative_float,
    non_negative_int,
    output_folder,
    positive_float,
    positive_int,
    torch_device,
)
from ..data.pairs import PairBank, PairDataset
from ..errors import ConfigError, RslpfError
from ..evaluation.metrics import summarise
from ..net.checkpoint import load_checkpoint, load_model, require_training_state, save_checkpoint
from ..net.config import resolve_net_config
from ..training.loop import StageBudget, run_stage
from .common import Baseline, BaselineConfig, from_rslnet
from .registry import MAX_SHIPPED_BYTES, METHODS, build_baseline, export_baseline, load_baseline

__all__ = ["BaselineTrainConfig", "BaselineTrainer", "stage_budgets", "main"]

log = logging.getLogger(__name__)


@dataclass(frozen=True)
class BaselineTrainConfig:
    """Everything a baseline training run depends on (written as JSON beside its outputs).

    ``net``: a net config name or JSON file (default ``cpu``, or the ``init_from``
    checkpoint's); ``options``: BaselineConfig fields to override (e.g. widths);
    ``steps``/``minutes``: one total or one value per remaining stage; ``init_weights``: the
    method's own weights (a checkpoint or exported file) to start from, a fine-tune (modules
    taken from ``init_from`` replace theirs)."""

    method: str
    train_bank: str
    val_bank: str
    out: str
    net: str | None = None
    options: dict = field(default_factory=dict)
    init_from: str | None = None
    init_weights: str | None = None
    fine_tune: bool = False
    device: str = "cpu"
    seed: int = 0
    batch_size: int = 8
    lr: float = 2e-4
    weight_decay: float = 1e-5
    steps: tuple = (3000,)
    minutes: tuple = (30.0,)
    val_every: int = 250
    val_samples: int = 96
    checkpoint_every_s: float = 90.0
    threads: int = 0
    precision: str = "auto"
    stop_after_steps: int = 0  # testing aid: stop (as if killed) after this many steps


def stage_budgets(values: tuple, stages: tuple[str, ...], weights: dict[str, float], what: str) -> list[float]:
    """Per-stage budgets: one total split by ``weights`` over ``stages``, or one per stage."""
    values = tuple(values)
    if len(values) == len(stages):
        return [float(v) for v in values]
    if len(values) != 1:
        raise ConfigError(f"--{what}: give one total or one value per stage {stages}, got {list(values)}")
    total = sum(weights[s] for s in stages)
    return [float(values[0]) * weights[s] / total for s in stages]


class BaselineTrainer:
    """Runs a method's remaining stages, resuming from ``out/checkpoint.pt`` when present."""

    def __init__(self, config: BaselineTrainConfig) -> None:
        if config.method not in METHODS:
            raise ConfigError(f"unknown method {config.method!r}; known: {sorted(METHODS)}")
        self.config = config
        self.out = Path(config.out)
        self.device = torch.device(config.device)
        self.model: Baseline | None = None

    # -- setup ------------------------------------------------------------------------------
    def _fresh_model(self) -> Baseline:
        cfg = self.config
        rslnet = None
        if cfg.init_from:
            rslnet, _ = load_model(cfg.init_from)
        if rslnet is not None:
            net = rslnet.config
            if cfg.net is not None:
                mine, theirs = resolve_net_config(cfg.net).to_dict(), net.to_dict()
                mine.pop("name"), theirs.pop("name")
                if mine != theirs:
                    raise ConfigError(f"{cfg.init_from}: its net config differs from --net {cfg.net}")
        else:
            net = resolve_net_config(cfg.net or "cpu")
        if "method" in cfg.options or "net" in cfg.options:
            raise ConfigError("options may not set method or net (use --method and --net)")
        bcfg = BaselineConfig.from_dict({**cfg.options, "method": cfg.method, "net": net.to_dict()})
        torch.manual_seed(cfg.seed)
        model = build_baseline(bcfg)
        if cfg.init_weights:
            start, _ = load_baseline(cfg.init_weights)
            if start.config.method != cfg.method:
                raise ConfigError(
                    f"--init-weights {cfg.init_weights}: weights of {start.config.method}, not {cfg.method}"
                )
            if start.config.net.to_dict() != bcfg.net.to_dict():
                raise ConfigError(f"--init-weights {cfg.init_weights}: its net config differs from this run's")
            # training-only modules (a discriminator) are not in exported weights: they start afresh
            model.load_state_dict(start.state_dict(), strict=False)
        if rslnet is not None:
            from_rslnet(model, rslnet, freeze=not cfg.fine_tune)
        return model

    def _setup(self) -> None:
        cfg = self.config
        if cfg.threads:
            torch.set_num_threads(cfg.threads)
        self.train_set = PairDataset(PairBank(cfg.train_bank))
        self.val_set = PairDataset(PairBank(cfg.val_bank))
        self.gen = torch.Generator().manual_seed(cfg.seed * 7919 + 1)
        self.state = {"stage": 0, "step": 0, "elapsed_s": 0.0, "history": []}
        path = self.out / "checkpoint.pt"
        data = load_checkpoint(path) if path.is_file() else None
        if data is not None:
            require_training_state(path, data)
            if "baseline_config" not in data:
                raise RslpfError(f"{path}: not a baseline checkpoint; use another --out")
            bcfg = BaselineConfig.from_dict(data["baseline_config"])
            if bcfg.method != cfg.method:
                raise RslpfError(f"{path}: checkpoint is for {bcfg.method}, not {cfg.method}; use another --out")
            self.model = build_baseline(bcfg)
            self.model.load_state_dict(data["model"])
        else:
            self.model = self._fresh_model()
        self.model.to(self.device)
        net = self.model.config.net
        bank = self.train_set.bank.config
        if bank.size != net.image_size or abs(bank.resolution - net.resolution) > 1e-9:
            raise RslpfError(
                f"{cfg.train_bank}: bank images are {bank.size} px at {bank.resolution} "
                f"m/px but net config {net.name!r} needs {net.image_size} px at "
                f"{net.resolution} m/px"
            )
        self.stages = self.model.active_stages()
        self.steps = [int(round(s)) for s in stage_budgets(cfg.steps, self.stages, self.model.stage_weights, "steps")]
        self.seconds = [60.0 * m for m in stage_budgets(cfg.minutes, self.stages, self.model.stage_weights, "minutes")]
        self.optimizer = self._optimizer(0)
        if data is not None:
            self.state = dict(data["state"])
            self.optimizer = self._optimizer(self.state["stage"])
            if data.get("optimizer") is not None and self.state["stage"] < len(self.stages):
                self.optimizer.load_state_dict(data["optimizer"])
            self.gen.set_state(data["generator_state"])
            print(
                f"resumed from {path}: stage {self.state['stage']} of {self.stages}, step {self.state['step']}",
                file=sys.stderr,
            )

    def _optimizer(self, index: int) -> torch.optim.Optimizer | None:
        if index >= len(self.stages):
            return None
        return self.model.make_optimizer(self.stages[index], self.config.lr, self.config.weight_decay)

    def _save(self) -> None:
        save_checkpoint(
            self.out / "checkpoint.pt",
            {
                "net_config": self.model.config.net.to_dict(),
                "baseline_config": self.model.config.to_dict(),
                "train_config": {
                    **asdict(self.config),
                    "steps": list(self.config.steps),
                    "minutes": list(self.config.minutes),
                },
                "model": self.model.state_dict(),
                "optimizer": self.optimizer.state_dict() if self.optimizer else None,
                "state": self.state,
                "generator_state": self.gen.get_state(),
            },
            write_digest=True,
        )

    def _batch(self, batch: dict) -> dict:
        return {k: v.to(self.device, non_blocking=True) for k, v in batch.items()}

    # -- validation ---------------------------------------------------------------------------
    def validate(self, stage: str | None = None) -> dict:
        """Table-I figures of ``predict`` on the validation bank (errors in the true vehicle
        frame) and the mean loss of ``stage``."""
        model = self.model.eval()
        n = min(self.config.val_samples, len(self.val_set))
        loader = DataLoader(Subset(self.val_set, range(n)), batch_size=self.config.batch_size)
        est, truth, losses = [], [], []
        gen = torch.Generator().manual_seed(12345)
        with torch.no_grad():
            for batch in loader:
                b = self._batch(batch)
                pred = model.predict(b["radar"], b["satellite"], b["prior_heading"])
                est.append(torch.cat([pred.offset, pred.heading[:, None]], 1).double().cpu().numpy())
                truth.append(torch.cat([b["offset"], b["true_heading"][:, None]], 1).double().cpu().numpy())
                if stage is not None:
                    losses.append(float(model.loss(b, stage, gen)) * b["offset"].shape[0])
        model.train()
        # Offsets are relative to the prior, so (d_hat, theta_hat) vs (d, theta) gives the
        # same vehicle-frame errors as the absolute poses.
        s = summarise(np.concatenate(est), np.concatenate(truth))
        out = {
            f"val_{k}": s[k]
            for k in ("e_x_mean", "e_y_mean", "e_theta_mean_deg", "e_xy_mean", "e_xy_median", "within_5m")
        }
        if stage is not None:
            out["val_loss"] = sum(losses) / max(n, 1)
        return out

    def _record(self, stage: str, loss: float) -> None:
        entry = {
            "stage": stage,
            "step": self.state["step"],
            "train_loss": loss,
            "time_s": round(self.state["elapsed_s"], 1),
            **self.validate(stage),
        }
        self.state["history"].append(entry)
        log.info("%s", entry)
        print(json.dumps(entry), file=sys.stderr)

    # -- the loop ---------------------------------------------------------------------------
    def _step(self, stage: str, batch: dict) -> float:
        loss = self.model.loss(self._batch(batch), stage, self.gen)
        self.optimizer.zero_grad(set_to_none=True)
        loss.backward()
        params = [p for g in self.optimizer.param_groups for p in g["params"]]
        torch.nn.utils.clip_grad_norm_(params, 5.0)
        self.optimizer.step()
        return float(loss.detach())

    def run(self) -> dict:
        self._setup()
        self.out.mkdir(parents=True, exist_ok=True)
        write_report(
            self.out / "train_config.json",
            (
                {
                    "train": asdict(self.config),
                    "baseline": self.model.config.to_dict(),
                    "stages": self.stages,
                    "steps": self.steps,
                    "seconds": self.seconds,
                }
            ),
        )
        done_this_run = 0
        while self.state["stage"] < len(self.stages):
            i = self.state["stage"]
            stage = self.stages[i]
            sampler = RandomSampler(self.train_set, replacement=True, num_samples=10**9, generator=self.gen)
            batches = iter(
                DataLoader(self.train_set, batch_size=self.config.batch_size, sampler=sampler, drop_last=True)
            )
            budget = StageBudget(
                self.steps[i],
                self.seconds[i],
                self.config.val_every,
                self.config.checkpoint_every_s,
                self.config.stop_after_steps,
            )
            self.model.train()
            result = run_stage(
                lambda batch, stage=stage: self._step(stage, batch),
                batches,
                self.state,
                budget,
                lambda loss, stage=stage: self._record(stage, loss),
                self._save,
                f"{self.config.method}:{stage}",
                done_this_run,
            )
            done_this_run += result.steps_run
            if result.stopped:
                return {"stopped": True, **self.state}
            self._record(stage, result.last_loss if result.last_loss is not None else float("nan"))
            self.state.update(stage=i + 1, step=0, elapsed_s=0.0)
            self.optimizer = self._optimizer(i + 1)
            self._save()
        return {"stopped": False, **self.state, **self._export()}

    def _export(self) -> dict:
        model = self.model.cpu()
        meta = {
            "method": model.method,
            "seed": self.config.seed,
            "stages": list(self.stages),
            "steps": self.steps,
            "parameters": model.parameter_counts(),
            "final": self.state["history"][-1] if self.state["history"] else None,
            "init_from": self.config.init_from,
            "init_weights": self.config.init_weights,
        }
        path = self.out / "weights.pt"
        size = export_baseline(model, path, meta, self.config.precision)
        write_report(self.out / "weights.json", {"meta": meta, "bytes": size, "baseline": model.config.to_dict()})
        if size > MAX_SHIPPED_BYTES:
            log.warning("%s: %d bytes exceeds the %d-byte shipping limit", path, size, MAX_SHIPPED_BYTES)
        model.to(self.device)
        return {"weights": str(path), "weights_bytes": size}


def _parser() -> ArgumentParser:
    """The command line; every option is checked while parsing (``rslpf.cli``'s validators)."""
    p = ArgumentParser(prog="python -m rslpf.baselines.train", description=__doc__.split("\n\n")[0])
    p.add_argument("--method", required=True, choices=sorted(METHODS))
    p.add_argument("--train-bank", required=True, type=existing_file, help="pair bank .npz (python -m rslpf.data.bank)")
    p.add_argument("--val-bank", required=True, type=existing_file, help="validation pair bank .npz (held-out worlds)")
    p.add_argument(
        "--out", required=True, type=output_folder, help="run folder: checkpoint.pt, train_config.json, weights.pt"
    )
    p.add_argument(
        "--net",
        default=None,
        help="net config: cpu (default), paper, or a NetConfig JSON file; with --init-from, the checkpoint's",
    )
    p.add_argument("--options", type=existing_file, default=None, help="JSON file of BaselineConfig fields to override")
    p.add_argument(
        "--init-from", type=existing_file, default=None, help="RSL-Net checkpoint whose h (and g) the method reuses"
    )
    p.add_argument(
        "--init-weights",
        type=existing_file,
        default=None,
        help="the method's own weights (checkpoint or exported) to start from: a fine-tune",
    )
    p.add_argument("--fine-tune", action="store_true", help="train the modules taken from RSL-Net too")
    p.add_argument("--device", default="cpu", type=torch_device, help="cpu, cuda, cuda:N (where this torch has it)")
    p.add_argument("--seed", type=non_negative_int, default=0)
    p.add_argument("--batch-size", type=positive_int, default=8)
    p.add_argument("--lr", type=positive_float, default=2e-4)
    p.add_argument("--steps", type=non_negative_int, nargs="+", default=[3000], help="total, or one per stage")
    p.add_argument("--minutes", type=non_negative_float, nargs="+", default=[30.0], help="total, or one per stage")
    p.add_argument("--val-every", type=positive_int, default=250, help="validate every N steps (>= 1)")
    p.add_argument("--val-samples", type=positive_int, default=96, help="validation pairs (>= 1)")
    p.add_argument("--checkpoint-every", type=positive_float, default=90.0, help="seconds between checkpoints")
    p.add_argument("--threads", type=non_negative_int, default=0, help="torch threads (0: torch's default)")
    p.add_argument("--precision", default="auto", choices=["auto", "float", "half", "int8"])
    p.add_argument("--stop-after-steps", type=non_negative_int, default=0, help=argparse.SUPPRESS)
    return p


def parse_args(argv: list[str] | None = None) -> BaselineTrainConfig:
    """The BaselineTrainConfig of a command line; ConfigError (one line) for any bad option."""
    a = _parser().parse_args(argv)
    if not any(a.steps) or not any(a.minutes):
        raise ConfigError(
            f"--steps {' '.join(map(str, a.steps))} --minutes {' '.join(f'{m:g}' for m in a.minutes)}: "
            "no stage has both steps > 0 and minutes > 0; nothing would be trained"
        )
    options: dict = {}
    if a.options:
        path = Path(a.options)
        try:
            options = json.loads(path.read_text())
        except json.JSONDecodeError as exc:
            raise RslpfError(f"{path}: line {exc.lineno}: not valid JSON ({exc.msg})") from exc
        except UnicodeDecodeError:
            raise RslpfError(f"{path}: not a text file (expected a JSON object of BaselineConfig fields)") from None
        if not isinstance(options, dict):
            raise RslpfError(f"{path}: expected a JSON object of BaselineConfig fields, got {type(options).__name__}")
    return BaselineTrainConfig(
        method=a.method,
        train_bank=str(a.train_bank),
        val_bank=str(a.val_bank),
        out=str(a.out),
        net=a.net,
        options=options,
        init_from=None if a.init_from is None else str(a.init_from),
        init_weights=None if a.init_weights is None else str(a.init_weights),
        fine_tune=a.fine_tune,
        device=a.device,
        seed=a.seed,
        batch_size=a.batch_size,
        lr=a.lr,
        steps=tuple(a.steps),
        minutes=tuple(a.minutes),
        val_every=a.val_every,
        val_samples=a.val_samples,
        checkpoint_every_s=a.checkpoint_every,
        threads=a.threads,
        precision=a.precision,
        stop_after_steps=a.stop_after_steps,
    )


@cli_main
def main(argv: list[str] | None = None) -> int:
    result = BaselineTrainer(parse_args(argv)).run()
    hist = result.get("history") or []
    print(
        json.dumps(
            {
                "final": hist[-1] if hist else None,
                "weights": result.get("weights"),
                "weights_bytes": result.get("weights_bytes"),
            }
        )
    )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
