"""rslpf.cli's argument validators and its ArgumentParser (parse errors as one ConfigError line)."""

from __future__ import annotations

import argparse
from collections.abc import Callable
from pathlib import Path

import pytest

from rslpf import cli
from rslpf.errors import ConfigError

UNWRITABLE = Path("/proc")


@pytest.mark.parametrize(
    ("validator", "good", "bad"),
    [
        (cli.positive_int, {"1": 1, "42": 42}, ["0", "-1", "1.5", "x", ""]),
        (cli.non_negative_int, {"0": 0, "7": 7}, ["-1", "nan"]),
        (cli.int_at_least(2), {"2": 2}, ["1"]),
        (cli.positive_float, {"1e-4": 1e-4, "3": 3.0}, ["0", "-1", "nan", "inf", "x"]),
        (cli.non_negative_float, {"0": 0.0, "2.5": 2.5}, ["-0.5", "inf", "-inf"]),
        (cli.finite_float, {"-3": -3.0}, ["nan", "inf"]),
        (cli.probability, {"0": 0.0, "1": 1.0, "0.3": 0.3}, ["1.01", "-0.01", "nan"]),
        (cli.float_in(0.0, 1.0, high_closed=False), {"0": 0.0, "0.99": 0.99}, ["1", "2"]),
        (cli.float_in(0.0, 1.0, low_closed=False), {"1": 1.0}, ["0"]),
    ],
)
def test_numbers(validator: Callable[[str], object], good: dict[str, object], bad: list[str]) -> None:
    for text, value in good.items():
        assert validator(text) == value
    for text in bad:
        with pytest.raises(argparse.ArgumentTypeError, match=f"got {text!r}"):
            validator(text)


def test_messages_say_what_is_allowed() -> None:
    for validator, allowed in [
        (cli.positive_int, "an integer >= 1"),
        (cli.positive_float, "a number > 0"),
        (cli.probability, "in [0, 1]"),
        (cli.float_in(0.0, 1.0, high_closed=False), "in [0, 1)"),
    ]:
        with pytest.raises(argparse.ArgumentTypeError) as info:
            validator("-5")
        assert str(info.value) == f"must be {allowed}, got '-5'"


class TestPaths:
    def test_output_folder(self, tmp_path: Path) -> None:
        (tmp_path / "f.txt").write_text("x")
        assert cli.output_folder(str(tmp_path)) == tmp_path
        assert cli.output_folder(str(tmp_path / "new" / "deeper")) == tmp_path / "new" / "deeper"
        assert not (tmp_path / "new").exists()  # checked, not created
        with pytest.raises(argparse.ArgumentTypeError, match="is an existing file, expected a folder"):
            cli.output_folder(str(tmp_path / "f.txt"))
        with pytest.raises(argparse.ArgumentTypeError, match="is a file, not a folder"):
            cli.output_folder(str(tmp_path / "f.txt" / "run"))

    def test_output_file(self, tmp_path: Path) -> None:
        assert cli.output_file(str(tmp_path / "a" / "out.json")) == tmp_path / "a" / "out.json"
        with pytest.raises(argparse.ArgumentTypeError, match="is a folder, expected a file name"):
            cli.output_file(str(tmp_path))
        with pytest.raises(argparse.ArgumentTypeError, match="is a folder, expected a file name"):
            cli.output_file(str(tmp_path / "sub") + "/")

    @pytest.mark.skipif(not UNWRITABLE.is_dir(), reason="needs Linux's /proc, where no one can create files")
    def test_unwritable_places(self) -> None:
        with pytest.raises(argparse.ArgumentTypeError, match="is not writable"):
            cli.output_folder(str(UNWRITABLE / "rslpf_run"))
        with pytest.raises(argparse.ArgumentTypeError, match="is not writable"):
            cli.output_file(str(UNWRITABLE / "out.json"))

    def test_existing(self, tmp_path: Path) -> None:
        (tmp_path / "f.npz").write_bytes(b"x")
        assert cli.existing_file(str(tmp_path / "f.npz")) == tmp_path / "f.npz"
        assert cli.existing_folder(str(tmp_path)) == tmp_path
        with pytest.raises(argparse.ArgumentTypeError, match="no such file"):
            cli.existing_file(str(tmp_path / "nope.npz"))
        with pytest.raises(argparse.ArgumentTypeError, match="is a folder, expected a file"):
            cli.existing_file(str(tmp_path))
        with pytest.raises(argparse.ArgumentTypeError, match="no such folder"):
            cli.existing_folder(str(tmp_path / "nope"))


def test_torch_device() -> None:
    import torch

    assert cli.torch_device("cpu") == "cpu"
    for bad in ("banana", "gpu0", "cuda:x"):
        with pytest.raises(argparse.ArgumentTypeError, match="is not a torch device"):
            cli.torch_device(bad)
    if not torch.cuda.is_available():
        with pytest.raises(argparse.ArgumentTypeError, match="'cuda': "):
            cli.torch_device("cuda")
    with pytest.raises(argparse.ArgumentTypeError, match="'cuda:99'"):
        cli.torch_device("cuda:99")


def test_argument_parser_errors_are_one_config_error_line() -> None:
    p = cli.ArgumentParser(prog="x")
    p.add_argument("--n", type=cli.positive_int, required=True)
    assert p.parse_args(["--n", "3"]).n == 3
    with pytest.raises(ConfigError, match=r"^argument --n: must be an integer >= 1, got '0' \(see --help\)$"):
        p.parse_args(["--n", "0"])
    with pytest.raises(ConfigError, match="the following arguments are required: --n"):
        p.parse_args([])
    with pytest.raises(ConfigError, match="unrecognized arguments: --m"):
        p.parse_args(["--n", "1", "--m"])


def test_cli_main_turns_them_into_status_2(capsys: pytest.CaptureFixture[str]) -> None:
    @cli.cli_main
    def main(argv: list[str] | None = None) -> int:
        p = cli.ArgumentParser(prog="x")
        p.add_argument("--rate", type=cli.probability)
        p.parse_args(argv)
        return 0

    assert main(["--rate", "2"]) == 2
    assert capsys.readouterr().err == "error: argument --rate: must be in [0, 1], got '2' (see --help)\n"


def test_name_value_settings() -> None:
    check = cli.name_value({"gain": float, "bins": int})
    assert check("gain=1.5") == ("gain", 1.5) and check(" bins =3") == ("bins", 3.0)
    cases = {
        "gain": "expected NAME=VALUE with NAME one of gain, bins",
        "other=1": "expected NAME=VALUE",
        "gain=x": "'x' is not a number",
        "gain=inf": "must be a finite number",
        "bins=2.5": "bins is an integer",
    }
    for text, message in cases.items():
        with pytest.raises(argparse.ArgumentTypeError, match=message):
            check(text)
    fields = {"late": float}
    lazy = cli.name_value(lambda: fields)  # the fields are read when a value is parsed
    fields["later"] = int
    assert lazy("later=4") == ("later", 4.0)


def test_command_line() -> None:
    import sys

    assert cli.command_line("python benchmarks/x.py", ["--a", "1"]) == "python benchmarks/x.py --a 1"
    assert cli.command_line("prog", None) == " ".join(["prog", *sys.argv[1:]])
