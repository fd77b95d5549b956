"""rslpf.show: the frame figure is written (whole, under the name printed), a partial map when
allowed, and bad frames give one clear error."""

from __future__ import annotations

from pathlib import Path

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


def test_cli_writes_the_png_it_names_and_takes_a_partial_map(tmp_path, capsys) -> None:
    from bad_input_cases import write_osm_square
    from oxford_folder import make_drive

    folder, truth = make_drive(tmp_path / "oxford", frames=12)
    osm = tmp_path / "partial.osm"
    write_osm_square(osm, tuple(truth[0, :2]), 8.0)  # the first poses only
    out, tracks = tmp_path / "figs" / "frame.png", tmp_path / "figs" / "tracks.png"
    args = ["--drive", str(folder), "--map", str(osm), "--frame", "11", "--size", "64", "--resolution", "1"]
    assert main([*args, "--out", str(out)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "(--allow-partial skips the others)" in err[0] and not out.parent.exists()
    assert main([*args, "--allow-partial", "--out", str(out), "--tracks", str(tracks)]) == 0
    assert capsys.readouterr().out.splitlines() == [f"wrote {out}", f"wrote {tracks}"]
    assert out.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n" and tracks.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert sorted(p.name for p in out.parent.iterdir()) == ["frame.png", "tracks.png"]


def test_an_interrupted_figure_leaves_no_file(tmp_path, monkeypatch) -> None:
    from matplotlib.figure import Figure

    def interrupted(self, fname, **kwargs):
        Path(fname).write_bytes(b"\x89PNG half")
        raise KeyboardInterrupt

    monkeypatch.setattr(Figure, "savefig", interrupted)
    with pytest.raises(KeyboardInterrupt):
        frame_figure(landmark_drive(), 1, tmp_path / "f.png", size=64, resolution=1.0)
    assert list(tmp_path.iterdir()) == []
