"""The retraining pipeline: its plan (every shipped model, the right inputs and order), resuming
by the steps' outputs, failures in one line, and its command line."""

from __future__ import annotations

import json
from dataclasses import replace
from pathlib import Path

import pytest

from rslpf.errors import RslpfError
from rslpf.training.retrain import BASELINES, QUICK, REUSES_RSLNET, Recipe, Step, main, plan, run_plan


def args_of(step: Step) -> dict[str, str]:
    """The step's options as {--name: the value after it}."""
    a = step.args
    return {a[i]: a[i + 1] if i + 1 < len(a) else "" for i in range(len(a)) if a[i].startswith("--")}


class TestPlan:
    def test_every_shipped_model_from_its_own_weights(self, tmp_path: Path) -> None:
        steps = {s.name: s for s in plan(tmp_path, Recipe(), ["range_step_bins=4"])}
        assert {f"train_{m}" for m in BASELINES} <= set(steps)
        assert {"export_rslnet_cpu", "export_rslnet_cpu_osm"} <= set(steps)
        for name in ("rslnet_cpu", "rslnet_cpu_osm"):
            opts = args_of(steps[f"train_{name}"])
            assert opts["--init-from"].endswith(f"weights/{name}.pt") and opts["--steps"] == "0"
            assert steps[f"export_{name}"].output == tmp_path / "weights" / f"{name}.pt"
        for method in BASELINES:
            step = steps[f"train_{method}"]
            opts = args_of(step)
            assert opts["--init-weights"].endswith(f"baselines/{method}.pt")
            # h and g from the new RSL-Net, not the shipped one
            assert (opts.get("--init-from") == str(tmp_path / "weights" / "rslnet_cpu.pt")) == (method in REUSES_RSLNET)
            assert ("export_rslnet_cpu" in step.after) == (method in REUSES_RSLNET)

    def test_the_osm_model_continues_on_augmented_radar_and_that_run_is_exported(self, tmp_path: Path) -> None:
        steps = {s.name: s for s in plan(tmp_path, Recipe())}
        augmented = steps["train_rslnet_cpu_osm_augmented"]
        opts = args_of(augmented)
        first = tmp_path / "runs" / "rslnet_cpu_osm"
        assert opts["--init-from"] == str(first / "checkpoint.pt") and augmented.after == ("train_rslnet_cpu_osm",)
        assert opts["--radar-clutter"] == "30" and opts["--radar-sector-dropout"] == "0.5"
        assert augmented.args[augmented.args.index("--steps") + 1 :][:3] == ("0", "0", "1200")
        assert opts["--seed"] != args_of(steps["train_rslnet_cpu_osm"])["--seed"]  # other batches
        export = steps["export_rslnet_cpu_osm"]
        assert args_of(export)["--run"] == str(tmp_path / "runs" / "rslnet_cpu_osm_augmented")
        assert export.after == ("train_rslnet_cpu_osm_augmented",) and "radar augmentation" in args_of(export)["--note"]
        # the imagery model has no such stage, and none is planned without augmented steps
        assert "radar augmentation" not in args_of(steps["export_rslnet_cpu"])["--note"]
        plain = {s.name: s for s in plan(tmp_path, replace(Recipe(), osm_augmented_steps=0))}
        assert not any("augmented" in name for name in plain)
        assert args_of(plain["export_rslnet_cpu_osm"])["--run"] == str(first)

    def test_banks_carry_the_candidate_and_the_map_kind(self, tmp_path: Path) -> None:
        banks = [
            s for s in plan(tmp_path, QUICK, ["range_step_bins=4", "speckle_bank=8"]) if s.module == "rslpf.data.bank"
        ]
        assert [s.name for s in banks] == ["bank_imagery_train", "bank_imagery_val", "bank_osm_train", "bank_osm_val"]
        for step in banks:
            assert step.args[-4:] == ("--radar", "range_step_bins=4", "--radar", "speckle_bank=8")
            osm = "osm" in step.name
            assert (args_of(step).get("--map") == "osm") == osm and args_of(step)["--net"] == (
                "cpu_osm" if osm else "cpu"
            )

    def test_exports_record_the_pipeline_and_its_recipe(self, tmp_path: Path) -> None:
        steps = {s.name: s for s in plan(tmp_path, Recipe(), command="python -m rslpf.training.retrain --out x")}
        for name in ("rslnet_cpu", "rslnet_cpu_osm"):
            opts = args_of(steps[f"export_{name}"])
            assert opts["--command"] == "python -m rslpf.training.retrain --out x"
            assert f"of the {name} shipped before" in opts["--note"] and "30 training worlds" in opts["--note"]
        assert "--command" not in args_of({s.name: s for s in plan(tmp_path, Recipe())}["export_rslnet_cpu"])

    def test_steps_come_after_what_they_need(self, tmp_path: Path) -> None:
        seen: set[str] = set()
        for step in plan(tmp_path, QUICK):
            assert set(step.after) <= seen, step.name
            seen.add(step.name)


def fake_steps(tmp_path: Path, fail: str = "") -> list[Step]:
    """Steps of a tiny module that writes its output file (or fails, for the step named ``fail``)."""
    (tmp_path / "fake_step.py").write_text(
        "import sys, pathlib\nif sys.argv[2] == 'fail': sys.exit(3)\npathlib.Path(sys.argv[1]).write_text('done')\n"
    )
    out = tmp_path / "out"
    out.mkdir(exist_ok=True)
    names = ("bank", "train", "export")
    return [
        Step(name, "fake_step", (str(out / name), "fail" if name == fail else "ok"), out / name, names[:i])
        for i, name in enumerate(names)
    ]


class TestRunPlan:
    def test_runs_missing_steps_and_skips_done_ones(self, tmp_path: Path, monkeypatch) -> None:
        monkeypatch.setenv("PYTHONPATH", str(tmp_path))
        steps = fake_steps(tmp_path)
        steps[0].output.write_text("from before")
        done = run_plan(steps, tmp_path / "logs", jobs=2)
        assert done["bank"]["skipped"] and steps[0].output.read_text() == "from before"
        assert all(done[n]["minutes"] >= 0 for n in ("train", "export")) and steps[2].output.read_text() == "done"
        assert (tmp_path / "logs" / "train.log").is_file()

    def test_a_failed_step_stops_the_pipeline_in_one_line(self, tmp_path: Path, monkeypatch) -> None:
        monkeypatch.setenv("PYTHONPATH", str(tmp_path))
        steps = fake_steps(tmp_path, fail="train")
        with pytest.raises(RslpfError, match=r"retrain step train failed \(exit 3\); see .*train.log"):
            run_plan(steps, tmp_path / "logs")
        assert steps[0].output.exists() and not steps[2].output.exists()

    def test_a_marker_marks_a_command_without_an_output_of_its_own(self, tmp_path: Path, monkeypatch) -> None:
        monkeypatch.setenv("PYTHONPATH", str(tmp_path))
        (tmp_path / "quiet.py").write_text("pass\n")
        marker = tmp_path / "trained"
        run_plan([Step("train", "quiet", (), marker, marker=True)], tmp_path / "logs")
        assert marker.read_text().startswith("python -m quiet")


def test_cli_dry_run_and_bad_radar(tmp_path: Path, capsys) -> None:
    assert main(["--out", str(tmp_path / "r"), "--dry-run", "--quick", "--radar", "range_step_bins=4"]) == 0
    lines = capsys.readouterr().out.splitlines()
    assert len(lines) == len(plan(tmp_path, QUICK)) and lines[0].startswith("python -m rslpf.data.bank")
    assert main(["--out", str(tmp_path / "r"), "--dry-run", "--train-worlds", "12", "--rslnet-steps", "40", "80"]) == 0
    lines = capsys.readouterr().out.splitlines()
    train = next(x for x in lines if "rslpf.train" in x)
    assert "--worlds 12 --first-world 20" in lines[0] and "--steps 0 40 80" in train
    assert main(["--out", str(tmp_path / "r"), "--dry-run", "--radar", "range_step_bins=0"]) == 2
    assert "range_step_bins=0" in capsys.readouterr().err
    assert not (tmp_path / "r" / "banks").exists()


@pytest.mark.slow
def test_quick_recipe_retrains_every_model_end_to_end(tmp_path: Path, monkeypatch) -> None:
    monkeypatch.setenv("RSLPF_CACHE", str(tmp_path / "cache"))
    out = tmp_path / "retrain"
    assert main(["--out", str(out), "--quick", "--jobs", "2", "--workers", "1"]) == 0
    for name in ("rslnet_cpu", "rslnet_cpu_osm"):
        assert (out / "weights" / f"{name}.pt").is_file()
    assert all((out / "runs" / m / "weights.pt").is_file() for m in BASELINES)
    report = json.loads((out / "retrain.json").read_text())
    assert set(report["validation"]) == {"rslnet_cpu", "rslnet_cpu_osm", *BASELINES}
