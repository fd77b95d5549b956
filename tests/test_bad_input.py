"""Bad input ends in one line: every case of ``tests/bad_input_cases.py`` (the command lines of
rslpf.train, rslpf.run, rslpf.evaluate, rslpf.show, rslpf.calibrate, rslpf.export,
rslpf.data.bank, rslpf.baselines.train / ship / registry, rslpf.evaluation.real_street,
rslpf.sim.compare_real, the examples and the benchmark scripts, the drive-length cap) exits with
status 2 and prints exactly one ``error:`` line holding the expected fragment, never a
traceback, and leaves no output behind; one case runs as a real subprocess."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest
from bad_input_cases import CASES, Case, bad_input_files, main_of

REPO = Path(__file__).resolve().parents[1]


@pytest.fixture(scope="module")
def files(tmp_path_factory: pytest.TempPathFactory) -> dict[str, Path]:
    return bad_input_files(tmp_path_factory.mktemp("bad_input"))


def run_case(case: Case, files: dict[str, Path], capsys: pytest.CaptureFixture[str]) -> tuple[int, str]:
    """(exit status, stderr) of ``main(argv)`` in-process; argparse's own exit counts as status."""
    main = main_of(case.module)
    try:
        status = main(case.resolved(files))
    except SystemExit as exc:  # a command line on plain argparse: usage and an error line
        status = exc.code
    return status, capsys.readouterr().err


@pytest.mark.parametrize("case", CASES, ids=lambda c: c.id)
def test_bad_input_is_one_error_line(case: Case, files: dict[str, Path], capsys: pytest.CaptureFixture[str]) -> None:
    status, err = run_case(case, files, capsys)
    errors = [line for line in err.splitlines() if "error:" in line]
    assert status == 2, err
    assert "Traceback" not in err
    assert len(errors) == 1, err
    assert case.fragment in errors[0], errors[0]


def test_nothing_was_written_by_the_refused_runs(files: dict[str, Path]) -> None:
    """Arguments are checked before any work: no refused command created its run folder."""
    assert not files["out"].exists()


def test_subprocess_exit_status_and_no_traceback(files: dict[str, Path]) -> None:
    argv = ["--train-bank", str(files["train"]), "--val-bank", str(files["val"]), "--out", str(files["out"])]
    proc = subprocess.run(
        [sys.executable, "-m", "rslpf.train", *argv, "--batch-size", "0"],
        capture_output=True,
        text=True,
        timeout=120,
        cwd=REPO,
    )
    assert proc.returncode == 2
    assert "Traceback" not in proc.stderr
    assert proc.stderr.strip().splitlines() == [
        "error: argument --batch-size: must be an integer >= 1, got '0' (see --help)"
    ]
