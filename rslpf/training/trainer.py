"""The trainer of RSL-Net's three stages: budgets, resumable checkpoints, validation, DDP.

See ``python -m rslpf.train --help`` for the recipe; this module is the library behind it.
"""

from __future__ import annotations

import argparse
import json
import logging
import math
import os
import sys
from collections.abc import Iterator
from dataclasses import asdict, dataclass, field
from pathlib import Path

import torch
import torch.distributed as dist
import torch.nn.functional as F
from torch import nn
from torch.utils.data import DataLoader, DistributedSampler, RandomSampler

from ..cache import write_report
from ..cli import torch_device
from ..data.pairs import PairBank, PairDataset
from ..errors import ConfigError, RslpfError
from ..geometry import wrap_angle
from ..net.checkpoint import load_checkpoint, require_training_state, save_checkpoint
from ..net.config import NetConfig, resolve_net_config
from ..net.rslnet import RSLNet
from .augment import RadarAugment, augment_radar
from .loop import StageBudget, run_stage
from .losses import StageLoss

__all__ = ["TrainConfig", "Trainer", "STAGES", "STAGE_MODULES", "check_train_config"]

log = logging.getLogger(__name__)
STAGES = ("rotation", "generator", "end_to_end")
#: The modules each stage trains at the full learning rate (end to end, h and g follow at
#: ``pretrained_lr_scale``).
STAGE_MODULES = {
    "rotation": ("rotation",),
    "generator": ("generator",),
    "end_to_end": ("embed_a", "embed_b", "correlation"),
}


@dataclass(frozen=True)
class TrainConfig:
    """Everything a training run depends on (written as JSON beside its checkpoints)."""

    train_bank: str | tuple[str, ...]  # one bank, or several merged
    val_bank: str
    out: str
    net: str = "cpu"
    device: str = "cpu"
    seed: int = 0
    batch_size: int = 8
    lr: float = 3e-4
    weight_decay: float = 1e-5
    steps: dict = field(default_factory=lambda: {"rotation": 1500, "generator": 1500, "end_to_end": 3000})
    minutes: dict = field(default_factory=lambda: {"rotation": 12.0, "generator": 12.0, "end_to_end": 30.0})
    train_headings: int = 11  # headings per sample in training (the true one among them)
    rotation_nll_weight: float = 0.0  # rotation stage: weight of -log alpha(true heading) beside the L1
    pretrained_lr_scale: float = 1.0  # end-to-end: lr of the pre-trained h and g, relative to lr (paper: 1)
    val_every: int = 250
    val_samples: int = 96
    checkpoint_every_s: float = 90.0
    threads: int = 0  # torch intra-op threads (0: torch's default)
    init_from: str | None = None  # a checkpoint whose fitting modules initialise a fresh run
    init_modules: tuple = ("rotation",)  # which modules init_from provides
    stop_after_steps: int = 0  # testing aid: stop (as if killed) after this many steps
    #: end to end: mean returns added to each radar image, share of images with a sector blanked
    #: (``rslpf.training.augment``; 0 and 0: the radar as the bank holds it)
    radar_clutter: float = 0.0
    radar_sector_dropout: float = 0.0
    #: learning rate over each stage's step budget: "constant", or "cosine" (linear warm-up over
    #: ``warmup_share`` of the steps, then a half cosine down to 0 after the last step)
    lr_schedule: str = "constant"
    warmup_share: float = 0.05

    def __post_init__(self) -> None:
        check_train_config(self)


def _require(ok: bool, field_name: str, value: object, allowed: str) -> None:
    if not ok:
        raise ConfigError(f"TrainConfig.{field_name}: {value!r} is not allowed; {allowed}")


def _finite_at_least(value: object, low: float) -> bool:
    return isinstance(value, (int, float)) and math.isfinite(value) and value >= low


LR_SCHEDULES = ("constant", "cosine")


def lr_factor(schedule: str, step: int, total: int, warmup_share: float) -> float:
    """The learning rate of step ``step`` (0-based) of a stage of ``total`` steps, relative to the
    configured one: 1 for "constant"; for "cosine" a linear rise over the first ``warmup_share``
    of the steps, then a half cosine from 1 down to 0 after the last step."""
    if schedule == "constant" or total <= 1:
        return 1.0
    warmup = int(round(warmup_share * total))
    if step < warmup:
        return (step + 1) / (warmup + 1)
    return 0.5 * (1.0 + math.cos(math.pi * min(step - warmup, total - warmup) / max(total - warmup, 1)))


def _check_budgets(config: TrainConfig) -> None:
    """Steps and minutes name every stage with a budget >= 0; at least one stage has both."""
    for name, low in (("steps", 0), ("minutes", 0.0)):
        budget = getattr(config, name)
        _require(isinstance(budget, dict) and set(budget) == set(STAGES), name, budget, f"one entry per {STAGES}")
        for stage, value in budget.items():
            _require(_finite_at_least(value, low), f"{name}[{stage!r}]", value, "must be a finite number >= 0")
    if not any(config.steps[s] > 0 and config.minutes[s] > 0 for s in STAGES):
        raise ConfigError(
            f"TrainConfig: no stage has both steps > 0 and minutes > 0 (steps {config.steps}, "
            f"minutes {config.minutes}); nothing would be trained"
        )


def check_train_config(config: TrainConfig) -> None:
    """ConfigError (one line, naming the field and the value) for a config no run can use."""
    _require(isinstance(config.batch_size, int) and config.batch_size >= 1, "batch_size", config.batch_size, ">= 1")
    _require(_finite_at_least(config.lr, 0.0) and config.lr > 0, "lr", config.lr, "must be > 0")
    _require(_finite_at_least(config.weight_decay, 0.0), "weight_decay", config.weight_decay, "must be >= 0")
    _require(
        isinstance(config.train_headings, int) and config.train_headings >= 2,
        "train_headings",
        config.train_headings,
        "must be an integer >= 2 (the true heading and at least one other)",
    )
    _require(isinstance(config.val_every, int) and config.val_every >= 1, "val_every", config.val_every, ">= 1")
    _require(isinstance(config.val_samples, int) and config.val_samples >= 1, "val_samples", config.val_samples, ">= 1")
    _require(
        _finite_at_least(config.checkpoint_every_s, 0.0),
        "checkpoint_every_s",
        config.checkpoint_every_s,
        "must be >= 0 s",
    )
    _require(
        _finite_at_least(config.radar_sector_dropout, 0.0) and config.radar_sector_dropout <= 1,
        "radar_sector_dropout",
        config.radar_sector_dropout,
        "must lie in [0, 1]",
    )
    _require(config.lr_schedule in LR_SCHEDULES, "lr_schedule", config.lr_schedule, f"one of {LR_SCHEDULES}")
    _require(
        _finite_at_least(config.warmup_share, 0.0) and config.warmup_share < 1,
        "warmup_share",
        config.warmup_share,
        "must lie in [0, 1)",
    )
    for name in ("rotation_nll_weight", "pretrained_lr_scale", "radar_clutter"):
        _require(_finite_at_least(getattr(config, name), 0.0), name, getattr(config, name), "must be >= 0")
    for name in ("seed", "threads", "stop_after_steps"):
        value = getattr(config, name)
        _require(isinstance(value, int) and value >= 0, name, value, "must be an integer >= 0")
    _check_budgets(config)
    try:
        torch_device(config.device)
    except argparse.ArgumentTypeError as exc:
        raise ConfigError(f"TrainConfig.device: {exc}") from None


class Trainer:
    """Runs the stages of a TrainConfig, resuming from ``out/checkpoint.pt`` when present."""

    def __init__(self, config: TrainConfig) -> None:
        self.config = config
        self.out = Path(config.out)
        self.rank = int(os.environ.get("RANK", "0"))
        self.world = int(os.environ.get("WORLD_SIZE", "1"))
        self.device = torch.device(config.device)
        self.net_config: NetConfig = resolve_net_config(config.net)
        self.model: RSLNet | None = None

    # -- setup ------------------------------------------------------------------------------
    def _setup(self) -> None:
        if self.config.threads:
            torch.set_num_threads(self.config.threads)
        if self.world > 1 and not dist.is_initialized():
            dist.init_process_group("nccl" if self.device.type == "cuda" else "gloo")
        self.train_set = PairDataset(PairBank.open(self.config.train_bank))
        self.val_set = PairDataset(PairBank(self.config.val_bank))
        per_rank = len(self.train_set) // self.world
        if self.config.batch_size > per_rank:
            raise ConfigError(
                f"batch size {self.config.batch_size} exceeds the {per_rank} training pairs per process of "
                f"{self.config.train_bank}"
            )
        bank_cfg = self.train_set.bank.config
        if bank_cfg.size != self.net_config.image_size or abs(bank_cfg.resolution - self.net_config.resolution) > 1e-9:
            raise RslpfError(
                f"{self.config.train_bank}: bank images are {bank_cfg.size} px at {bank_cfg.resolution} m/px "
                f"but net config {self.net_config.name!r} needs {self.net_config.image_size} px at "
                f"{self.net_config.resolution} m/px"
            )
        torch.manual_seed(self.config.seed + self.rank)
        self.model = RSLNet(self.net_config).to(self.device)
        self.gen = torch.Generator().manual_seed(self.config.seed * 7919 + self.rank)
        # a stream of its own, so that augmenting leaves the batches and headings drawn as without
        self.augment_gen = torch.Generator().manual_seed(self.config.seed * 7919 + self.rank + 104729)
        self.augment = RadarAugment(
            clutter_per_image=self.config.radar_clutter, sector_dropout=self.config.radar_sector_dropout
        )
        self.state = {"stage": 0, "step": 0, "elapsed_s": 0.0, "history": []}
        self.optimizer = None
        # Every drive these weights learnt from, those of the weights they started from included:
        # the checkpoint records them, so that no evaluation takes its training scans for a test.
        self.trained_on = list(dict.fromkeys(str(d) for d in self.train_set.bank.meta.get("drives", [])))
        if self.config.init_from and not (self.out / "checkpoint.pt").is_file():
            self._init_from(Path(self.config.init_from), self.config.init_modules)
        self._resume()

    def _init_from(self, path: Path, modules: tuple) -> None:
        """Copy the weights of ``modules`` (e.g. a pre-trained h) from another run's checkpoint;
        each must fit this run's net config exactly."""
        data = load_checkpoint(path)
        state = data["model"]
        self._inherit_drives(data, path)
        for name in modules:
            module = getattr(self.model, name, None)
            if not isinstance(module, nn.Module):
                raise RslpfError(f"--init-modules: RSL-Net has no module {name!r}")
            prefix = f"{name}."
            part = {k[len(prefix) :]: v.float() for k, v in state.items() if k.startswith(prefix)}
            try:
                module.load_state_dict(part)
            except RuntimeError as exc:
                reason = " ".join(line.strip() for line in str(exc).splitlines() if line.strip())[:200]
                net = self.net_config.name
                raise RslpfError(f"{path}: its {name} does not fit net config {net!r}: {reason}") from exc
        print(f"initialised {', '.join(modules)} from {path}", file=sys.stderr)

    def _inherit_drives(self, data: dict, path: Path) -> None:
        """Add the drives the weights in ``data`` (read from ``path``) learnt from: their recorded
        list, or for a training checkpoint older than that record its bank's, where it still opens."""
        drives = ((data.get("meta") or {}).get("train_bank") or {}).get("drives")
        bank = (data.get("train_config") or {}).get("train_bank")
        if drives is None and bank:
            try:
                drives = PairBank.open(bank).meta.get("drives", [])
            except (RslpfError, OSError, ValueError):
                drives = None
        if drives is None:
            log.warning("%s records no training drives: no evaluation can refuse the drives it learnt from", path)
        self.trained_on = list(dict.fromkeys([*self.trained_on, *(str(d) for d in drives or [])]))

    def _optimizer_for(self, stage: str) -> torch.optim.Optimizer:
        """AdamW over the stage's modules. End to end, the pre-trained h and g move at
        ``pretrained_lr_scale`` x lr (0 freezes them): the translation loss alone would
        otherwise pull g away from radar-like images while the new embeddings are random."""
        m, lr = self.model, self.config.lr
        pretrained = self.config.pretrained_lr_scale * lr
        groups = [(getattr(m, name), lr) for name in STAGE_MODULES[stage]]
        if stage == "end_to_end":
            groups += [(m.rotation, pretrained), (m.generator, pretrained)]
        for p in m.parameters():
            p.requires_grad_(False)
        param_groups = []
        for module, group_lr in groups:
            if group_lr <= 0:
                continue
            params = list(module.parameters())
            for p in params:
                p.requires_grad_(True)
            if params:
                param_groups.append({"params": params, "lr": group_lr, "base_lr": group_lr})
        return torch.optim.AdamW(param_groups, lr=lr, weight_decay=self.config.weight_decay)

    def _resume(self) -> None:
        path = self.out / "checkpoint.pt"
        stage = STAGES[self.state["stage"]]
        self.optimizer = self._optimizer_for(stage)
        if not path.is_file():
            return
        data = load_checkpoint(path)
        require_training_state(path, data)
        if data["net_config"] != self.net_config.to_dict():
            raise RslpfError(f"{path}: checkpoint is for another net config; use another --out")
        self.model.load_state_dict(data["model"])
        self._inherit_drives(data, path)
        self.state = dict(data["state"])
        self.optimizer = self._optimizer_for(STAGES[min(self.state["stage"], len(STAGES) - 1)])
        if data.get("optimizer") is not None:
            self.optimizer.load_state_dict(data["optimizer"])
        self.gen.set_state(data["generator_state"])
        if "augment_generator_state" in data:
            self.augment_gen.set_state(data["augment_generator_state"])
        log.info("resumed %s at stage %s step %d", path, STAGES[min(self.state["stage"], 2)], self.state["step"])
        print(
            f"resumed from {path}: stage {STAGES[min(self.state['stage'], 2)]}, step {self.state['step']}",
            file=sys.stderr,
        )

    def _save(self) -> None:
        """Write ``checkpoint.pt`` atomically, then its ``checkpoint.pt.sha256`` (checked at resume)."""
        if self.rank != 0:
            return
        save_checkpoint(
            self.out / "checkpoint.pt",
            {
                "net_config": self.net_config.to_dict(),
                "train_config": asdict(self.config),
                "model": self.model.state_dict(),
                "optimizer": self.optimizer.state_dict() if self.optimizer else None,
                "state": self.state,
                "generator_state": self.gen.get_state(),
                "augment_generator_state": self.augment_gen.get_state(),
                "meta": {"train_bank": {"drives": self.trained_on}},
            },
            write_digest=True,
        )

    # -- losses -----------------------------------------------------------------------------
    def _batch(self, batch: dict) -> dict:
        return {k: v.to(self.device, non_blocking=True) for k, v in batch.items()}

    @torch.inference_mode()
    def validate(self) -> dict:
        """Stage-independent figures on the validation bank with the full heading grid."""
        m = self.model.eval()
        n = min(self.config.val_samples, len(self.val_set))
        loader = DataLoader(torch.utils.data.Subset(self.val_set, range(n)), batch_size=self.config.batch_size)
        e_theta, e_xy, l_h, l_g = [], [], [], []
        for batch in loader:
            b = self._batch(batch)
            out = m(b["radar"], b["satellite"], b["prior_heading"])
            dth = wrap_angle(out.heading - b["true_heading"])
            e_theta.append(dth.abs().rad2deg())
            e_xy.append((out.offset_argmax - b["offset"]).norm(dim=1))
            l_h.append(F.l1_loss(out.rotated, b["target_rotated"], reduction="none").mean((1, 2, 3)))
            l_g.append(
                F.l1_loss(m.generator(b["target_rotated"], b["satellite"]), b["target_shifted"], reduction="none").mean(
                    (1, 2, 3)
                )
            )
        m.train()
        cat = lambda xs: torch.cat(xs).float()  # noqa: E731
        return {
            "val_e_theta_mean_deg": cat(e_theta).mean().item(),
            "val_e_xy_mean": cat(e_xy).mean().item(),
            "val_e_xy_median": cat(e_xy).median().item(),
            "val_loss_rotation": cat(l_h).mean().item(),
            "val_loss_generator": cat(l_g).mean().item(),
        }

    # -- the loop ---------------------------------------------------------------------------
    def _batches(self, sampler) -> Iterator[dict]:
        """Batches for ever (a DistributedSampler's epoch moves on with each pass)."""
        epoch = self.state["step"]
        while True:
            if isinstance(sampler, DistributedSampler):
                sampler.set_epoch(epoch)
            yield from DataLoader(self.train_set, batch_size=self.config.batch_size, sampler=sampler, drop_last=True)
            epoch += 1

    def run(self) -> dict:
        self._setup()
        self.out.mkdir(parents=True, exist_ok=True)
        if self.rank == 0:
            write_report(
                self.out / "train_config.json", {"train": asdict(self.config), "net": self.net_config.to_dict()}
            )
        steps_done_this_run = 0
        while self.state["stage"] < len(STAGES):
            stage = STAGES[self.state["stage"]]
            stage_model: nn.Module = StageLoss(
                self.model, self.config.train_headings, self.gen, self.config.rotation_nll_weight
            )
            if self.world > 1:
                stage_model = nn.parallel.DistributedDataParallel(stage_model, find_unused_parameters=True)
            sampler = (
                DistributedSampler(self.train_set, seed=self.config.seed + self.state["stage"])
                if self.world > 1
                else RandomSampler(self.train_set, replacement=True, num_samples=10**9, generator=self.gen)
            )

            def step(batch: dict, stage_model: nn.Module = stage_model, stage: str = stage) -> float:
                if stage == "end_to_end" and self.augment.active:
                    res = self.net_config.resolution
                    batch = {**batch, "radar": augment_radar(batch["radar"], res, self.augment, self.augment_gen)}
                loss = stage_model(stage, self._batch(batch))
                self.optimizer.zero_grad(set_to_none=True)
                loss.backward()
                torch.nn.utils.clip_grad_norm_(self.model.parameters(), 5.0)
                c = self.config
                factor = lr_factor(c.lr_schedule, self.state["step"], int(c.steps[stage]), c.warmup_share)
                for group in self.optimizer.param_groups:  # a checkpoint from before schedules: its lr
                    group["lr"] = group.setdefault("base_lr", group["lr"]) * factor
                self.optimizer.step()
                return loss.item()

            budget = StageBudget(
                int(self.config.steps[stage]),
                float(self.config.minutes[stage]) * 60.0,
                self.config.val_every,
                self.config.checkpoint_every_s,
                self.config.stop_after_steps,
            )
            self.model.train()
            result = run_stage(
                step,
                self._batches(sampler),
                self.state,
                budget,
                lambda loss, stage=stage: self._record(stage, loss),
                self._save,
                stage,
                steps_done_this_run,
                show_progress=self.rank == 0,
            )
            steps_done_this_run += result.steps_run
            if result.stopped:
                return {"stopped": True, **self.state}
            self._record(stage, result.last_loss if result.last_loss is not None else float("nan"))
            self.state.update(stage=self.state["stage"] + 1, step=0, elapsed_s=0.0)
            if self.state["stage"] < len(STAGES):
                self.optimizer = self._optimizer_for(STAGES[self.state["stage"]])
            self._save()
        if self.world > 1:
            dist.barrier()
        return {"stopped": False, **self.state}

    def _record(self, stage: str, loss: float) -> None:
        entry = {
            "stage": stage,
            "step": self.state["step"],
            "train_loss": loss,
            "time_s": round(self.state["elapsed_s"], 1),
            **self.validate(),
        }
        self.state["history"].append(entry)
        if self.rank == 0:
            log.info("%s", entry)
            print(json.dumps(entry), file=sys.stderr)
