"""The shared command-line error handling (rslpf.cli)."""

from __future__ import annotations

import pytest

from rslpf.cli import cli_main
from rslpf.errors import ShapeError


class TestCliMain:
    def test_bad_input_is_one_line_and_status_2(self, capsys: pytest.CaptureFixture[str]) -> None:
        @cli_main
        def main(argv: list[str] | None = None) -> int:
            raise ShapeError("scan.png: expected 400 azimuths, got 399")

        assert main([]) == 2
        err = capsys.readouterr().err
        assert err == "error: scan.png: expected 400 azimuths, got 399\n"

    def test_success_and_arguments_pass_through(self) -> None:
        @cli_main
        def main(argv: list[str] | None = None, scale: int = 1) -> int:
            return len(argv or []) * scale

        assert main(["a", "b"], scale=3) == 6
        assert main.__name__ == "main"

    def test_bugs_propagate(self) -> None:
        @cli_main
        def main(argv: list[str] | None = None) -> int:
            raise KeyError("not an input error")

        with pytest.raises(KeyError):
            main([])
