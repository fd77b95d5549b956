"""One training stage under a step and time budget, shared by ``rslpf.train`` (RSL-Net) and
``rslpf.baselines.train`` (the comparison methods).

The stage's progress lives in ``state`` ({"step", "elapsed_s", ...}, saved in the trainers'
checkpoints), so a resumed stage continues where it stopped: the step counter, and the clock
from the time already spent.
"""

from __future__ import annotations

import time
from collections.abc import Callable, Iterator
from dataclasses import dataclass

__all__ = ["StageBudget", "StageResult", "run_stage"]


@dataclass(frozen=True)
class StageBudget:
    """Limits and cadence of a stage: at most ``steps`` steps and ``seconds`` of training;
    ``validate`` every ``val_every`` steps, ``save`` every ``checkpoint_every_s`` seconds;
    ``stop_after_steps`` > 0 stops (as if killed) after that many steps of this process."""

    steps: int
    seconds: float
    val_every: int
    checkpoint_every_s: float
    stop_after_steps: int = 0


@dataclass(frozen=True)
class StageResult:
    """``stopped`` by ``stop_after_steps``; the ``last_loss`` (None if no step ran) and the
    steps this call ran."""

    stopped: bool
    last_loss: float | None
    steps_run: int


def run_stage(
    step: Callable[[dict], float],
    batches: Iterator[dict],
    state: dict,
    budget: StageBudget,
    validate: Callable[[float], None],
    save: Callable[[], None],
    desc: str,
    steps_before: int = 0,
    show_progress: bool = True,
) -> StageResult:
    """Run ``step(batch) -> loss`` on ``batches`` until the budget is spent, updating
    ``state["step"]`` and ``state["elapsed_s"]``, with a tqdm bar (loss, time left).
    ``steps_before``: steps this process already ran in earlier stages (for
    ``stop_after_steps``). Neither validates nor saves at the end: the caller does."""
    from tqdm import tqdm

    bar = tqdm(total=budget.steps, initial=state["step"], desc=desc, disable=not show_progress, dynamic_ncols=True)
    last_save = time.monotonic()
    t_start = time.monotonic() - state["elapsed_s"]
    loss, done = None, 0
    try:
        while state["step"] < budget.steps and time.monotonic() - t_start < budget.seconds:
            loss = step(next(batches))
            state["step"] += 1
            state["elapsed_s"] = time.monotonic() - t_start
            done += 1
            bar.update(1)
            bar.set_postfix(loss=f"{loss:.4f}")
            if state["step"] % budget.val_every == 0:
                validate(loss)
            if time.monotonic() - last_save > budget.checkpoint_every_s:
                save()
                last_save = time.monotonic()
            if budget.stop_after_steps and steps_before + done >= budget.stop_after_steps:
                save()
                return StageResult(True, loss, done)
    finally:
        bar.close()
    return StageResult(False, loss, done)
