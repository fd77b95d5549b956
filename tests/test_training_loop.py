"""rslpf.training.loop: budgets, cadence and resumption of one training stage."""

from __future__ import annotations

import itertools

from rslpf.training.loop import StageBudget, run_stage


class Recorder:
    def __init__(self) -> None:
        self.steps: list[int] = []
        self.validated: list[float] = []
        self.saves = 0

    def step(self, batch: dict) -> float:
        self.steps.append(batch["i"])
        return 1.0 / (1 + batch["i"])


def batches():
    return ({"i": i} for i in itertools.count())


def run(state: dict, budget: StageBudget, rec: Recorder, steps_before: int = 0):
    def save() -> None:
        rec.saves += 1

    return run_stage(
        rec.step, batches(), state, budget, rec.validated.append, save, "test", steps_before, show_progress=False
    )


class TestRunStage:
    def test_step_budget_and_validation_cadence(self) -> None:
        rec, state = Recorder(), {"step": 0, "elapsed_s": 0.0}
        result = run(state, StageBudget(steps=7, seconds=60.0, val_every=3, checkpoint_every_s=1e9), rec)
        assert not result.stopped and result.steps_run == 7 and state["step"] == 7
        assert rec.steps == list(range(7)) and result.last_loss == 1.0 / 7
        assert rec.validated == [1.0 / 3, 1.0 / 6] and rec.saves == 0  # the caller saves at the end
        assert state["elapsed_s"] > 0

    def test_a_spent_budget_runs_no_step(self) -> None:
        rec = Recorder()
        for state, budget in (
            ({"step": 5, "elapsed_s": 0.0}, StageBudget(5, 60.0, 1, 1e9)),
            ({"step": 0, "elapsed_s": 120.0}, StageBudget(5, 60.0, 1, 1e9)),
        ):
            result = run(state, budget, rec)
            assert result.steps_run == 0 and result.last_loss is None and not result.stopped
        assert rec.steps == []

    def test_stop_after_steps_counts_earlier_stages_and_saves(self) -> None:
        rec, state = Recorder(), {"step": 0, "elapsed_s": 0.0}
        result = run(state, StageBudget(10, 60.0, 100, 1e9, stop_after_steps=5), rec, steps_before=3)
        assert result.stopped and result.steps_run == 2 and state["step"] == 2 and rec.saves == 1

    def test_resumed_stage_continues_its_count_and_clock(self) -> None:
        rec, state = Recorder(), {"step": 4, "elapsed_s": 30.0}
        result = run(state, StageBudget(6, 60.0, 100, 0.0), rec)
        assert result.steps_run == 2 and state["step"] == 6 and state["elapsed_s"] >= 30.0
        assert rec.saves == 2  # checkpoint_every_s = 0: after every step
