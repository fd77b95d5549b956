"""Your own real data: a pair bank from a real drive folder and its OpenStreetMap file, and a
fine-tuning run from shipped-style weights on it (files the test writes)."""

from __future__ import annotations

import json
from pathlib import Path
from types import SimpleNamespace

import pytest
import torch
from oxford_folder import make_drive
from tiny_net import TINY

from rslpf.data.bank import main as bank_main
from rslpf.data.pairs import PairBank
from rslpf.errors import ConfigError
from rslpf.evaluate import main as evaluate_main
from rslpf.evaluation.perframe import check_not_trained_on
from rslpf.maps.osm import OSM_CHANNELS
from rslpf.net.checkpoint import export_weights, load_checkpoint
from rslpf.net.rslnet import RSLNet
from rslpf.train import main as train_main
from rslpf.training.trainer import Trainer

pytest.importorskip("osmium")
pyproj = pytest.importorskip("pyproj")

TINY_OSM = TINY.replace(satellite_channels=6, map_kind="osm", map_channels=OSM_CHANNELS)


def write_osm_around(path: Path, centre_xy: tuple[float, float], half_m: float = 300.0) -> None:
    """An OSM file covering a UTM 30 square around ``centre_xy``: a building and a road in it."""
    to_ll = pyproj.Transformer.from_crs("EPSG:32630", "EPSG:4326", always_xy=True)
    x, y = centre_xy
    corners = [(x - half_m, y - half_m), (x + half_m, y + half_m)]
    (lon0, lat0), (lon1, lat1) = (to_ll.transform(*c) for c in corners)
    pts = [(x + 20, y + 20), (x + 40, y + 20), (x + 40, y + 40), (x + 20, y + 40), (x - 200, y), (x + 200, y)]
    nodes = "".join(
        f'<node id="{k + 1}" lat="{la:.8f}" lon="{lo:.8f}"/>'
        for k, (lo, la) in enumerate(to_ll.transform(*p) for p in pts)
    )
    path.write_text(
        f'<?xml version="1.0"?><osm version="0.6"><bounds minlat="{lat0}" minlon="{lon0}" maxlat="{lat1}" '
        f'maxlon="{lon1}"/>{nodes}<way id="10"><nd ref="1"/><nd ref="2"/><nd ref="3"/><nd ref="4"/><nd ref="1"/>'
        '<tag k="building" v="yes"/></way><way id="11"><nd ref="5"/><nd ref="6"/>'
        '<tag k="highway" v="residential"/></way></osm>'
    )


def test_bank_from_a_real_drive_and_a_fine_tuning_run(tmp_path: Path, capsys: pytest.CaptureFixture) -> None:
    folder, truth = make_drive(tmp_path / "drive", frames=12)
    osm = tmp_path / "map.osm"
    write_osm_around(osm, tuple(truth[:, :2].mean(0)))
    net_json = tmp_path / "tiny_osm.json"
    net_json.write_text(json.dumps(TINY_OSM.to_dict()))
    bank = tmp_path / "real.npz"
    args = ["--drive", str(folder), "--map", str(osm), "--net", str(net_json), "--frames-per-drive", "12"]
    assert bank_main([*args, "--out", str(bank)]) == 0
    b = PairBank(bank)
    assert len(b) == 36 and b.config.map_kind == "osm" and b.meta["map_channels"] == list(OSM_CHANNELS)
    assert b.arrays["satellite"].shape[1:] == (6, TINY.image_size, TINY.image_size)
    assert b.arrays["satellite"][:, OSM_CHANNELS.index("road")].any()  # the map's road is in the crops
    torch.manual_seed(0)
    weights = tmp_path / "shipped.pt"
    export_weights(RSLNet(TINY_OSM), weights, {"name": "tiny-osm", "train_bank": {"drives": ["urban:1000:1500"]}})
    out = tmp_path / "finetune"
    modules = ["rotation", "generator", "embed_a", "embed_b", "correlation"]
    train = ["--train-bank", str(bank), "--val-bank", str(bank), "--net", str(net_json), "--batch-size", "2"]
    train += ["--steps", "2", "2", "2", "--val-every", "2", "--threads", "1", "--init-from", str(weights)]
    assert train_main([*train, "--init-modules", *modules, "--out", str(out)]) == 0
    # The checkpoint knows every drive it learnt from, its starting weights' included, and an
    # evaluation of its own training drive is refused before any work.
    meta = load_checkpoint(out / "checkpoint.pt")["meta"]
    assert [Path(d).name for d in meta["train_bank"]["drives"]] == [folder.name, "urban:1000:1500"]
    args = ["--drive", str(folder), "--map", str(osm), "--weights", str(out / "checkpoint.pt")]
    assert evaluate_main([*args, "--out", str(tmp_path / "eval")]) == 2
    assert f"trained on a bank that holds {folder.name}; its scans are not a test" in capsys.readouterr().err
    assert not (tmp_path / "eval").exists()
    # A training checkpoint older than that record: its drives come from its bank.
    old = SimpleNamespace(trained_on=[])
    Trainer._inherit_drives(old, {"train_config": {"train_bank": str(bank)}}, tmp_path / "old.pt")
    assert [Path(d).name for d in old.trained_on] == [folder.name]


def test_bank_map_must_fit_the_net(tmp_path: Path, capsys: pytest.CaptureFixture) -> None:
    folder, truth = make_drive(tmp_path / "drive", frames=12)
    osm = tmp_path / "map.osm"
    write_osm_around(osm, tuple(truth[:, :2].mean(0)))
    args = ["--drive", str(folder), "--map", str(osm), "--net", "cpu", "--out", str(tmp_path / "b.npz")]
    assert bank_main(args) == 2
    assert "takes imagery maps, this is osm" in capsys.readouterr().err
    assert bank_main(["--drive", str(folder), "--map", "osm", "--out", str(tmp_path / "b.npz")]) == 2


def test_weights_never_evaluate_their_own_training_drive() -> None:
    meta = {"train_bank": {"drives": ["../data/oxford_radar_tiny", "urban:1000:1500"]}}
    with pytest.raises(ConfigError, match="holds oxford_radar_tiny"):
        check_not_trained_on(meta, "oxford_radar_tiny", "w.pt")
    with pytest.raises(ConfigError):
        check_not_trained_on(meta, "urban:1000:1500", "w.pt")
    check_not_trained_on(meta, "robotcar_01", "w.pt")
    check_not_trained_on({}, "oxford_radar_tiny", "w.pt")


def test_a_simulated_bank_with_other_radar_physics(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    """--radar reaches every drive's loader and the bank records it (the drive here a stand-in:
    the synthetic Oxford folder, so that no world is generated)."""
    import rslpf.data.drives as drives
    from rslpf.sim.radar import RadarConfig, with_overrides

    folder, truth = make_drive(tmp_path / "drive", frames=12)
    osm = tmp_path / "map.osm"
    write_osm_around(osm, tuple(truth[:, :2].mean(0)))
    stand_in = drives.load_drive(folder, map=osm)
    seen = []
    monkeypatch.setattr(drives, "load_drive", lambda name, map=None, **kw: seen.append((name, kw)) or stand_in)  # noqa: A006
    net_json = tmp_path / "tiny_osm.json"
    net_json.write_text(json.dumps(TINY_OSM.to_dict()))
    bank = tmp_path / "louder.npz"
    argv = ["--split", "val", "--worlds", "2", "--frames-per-drive", "2", "--map", "osm", "--net", str(net_json)]
    assert bank_main([*argv, "--radar", "gain_db=70", "--radar", "streak_db=-30", "--out", str(bank)]) == 0
    want = with_overrides(RadarConfig(), {"gain_db": 70.0, "streak_db": -30.0})
    assert len(seen) == 2 and all(kw == {"radar": want} for _, kw in seen)
    assert PairBank(bank).meta["radar_settings"] == {"gain_db": 70.0, "streak_db": -30.0}
    assert not list(tmp_path.glob("louder.parts*"))  # the parts go once the bank is written
    interrupted = tmp_path / "louder.parts-0123456789"  # parts of a build with other settings
    interrupted.mkdir()
    (interrupted / "0000_val_urban.npz").write_bytes(b"not a bank part")
    assert bank_main([*argv, "--radar", "gain_db=71", "--out", str(bank)]) == 0  # builds afresh
    assert len(seen) == 4 and PairBank(bank).meta["radar_settings"] == {"gain_db": 71.0}
