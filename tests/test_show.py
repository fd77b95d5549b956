"""rslpf.show: the frame figure is written, and bad frames give one clear error."""

from __future__ import annotations

import pytest
from landmark_scene import landmark_drive

from rslpf.errors import RslpfError
from rslpf.show import frame_figure, main


def test_frame_figure(tmp_path) -> None:
    path = frame_figure(landmark_drive(), 1, tmp_path / "f.png", size=64, resolution=1.0)
    assert path.is_file() and path.stat().st_size > 10_000


def test_bad_frame(tmp_path) -> None:
    with pytest.raises(RslpfError, match="out of range"):
        frame_figure(landmark_drive(), 7, tmp_path / "f.png")


def test_cli_unknown_drive(capsys) -> None:
    assert main(["--drive", "nowhere_99"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("error:")
