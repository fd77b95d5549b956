"""Bad command lines and the error line each must give: a table that test files import
(``tests/test_bad_input.py`` runs it). Not collected by pytest.

A ``Case`` names the command's module (``rslpf.train``) or example script
(``examples/ekf_filterpy.py``), its argv, and a fragment of the one ``error:`` line it must
print. Arguments may hold ``{placeholders}`` that ``bad_input_files`` fills with files made in a
temporary folder: ``{train}`` / ``{val}`` (small valid pair banks), ``{net}`` (the tiny net's
JSON), ``{truncated_bank}``, ``{garbage_bank}``, ``{missing}`` (a path that does not exist),
``{file}`` (an existing file), ``{folder}`` (an empty existing folder), ``{out}`` (a fresh run
folder), ``{shipped_run}`` (a run folder whose checkpoint.pt is the shipped inference weights),
``{garbage_weights}``, ``{weights}`` / ``{osm_weights}`` (the tiny net's inference weights for
imagery / OSM maps), ``{oxford}`` (a 12-frame synthetic Oxford drive folder) with ``{near_osm}``
(an OSM map around it, 20 m beyond its poses: each crop of the tiny net would leave it) and
``{far_osm}`` (an OSM map 5 km away), ``{unfinished_run}`` (a training checkpoint still in its
first stage), ``{garbage_run}`` (a run folder whose checkpoint.pt is garbage) and
``{shipped_baseline_run}`` (a folder with a weights.pt and, as checkpoint.pt, inference weights).
Modules are dotted names, ``examples/<name>.py`` or ``benchmarks/<name>.py``. To cover another
command, append rows to ``CASES`` (or a list of your own) and, where it needs other inputs, a
placeholder to ``bad_input_files``.
"""

from __future__ import annotations

import importlib
import json
import shutil
import sys
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import torch
from example_helpers import load_example
from oxford_folder import make_drive
from tiny_net import TINY

from rslpf.data.pairs import PairConfig
from rslpf.maps.osm import OSM_CHANNELS
from rslpf.net.checkpoint import export_weights, save_checkpoint
from rslpf.net.rslnet import RSLNet
from rslpf.sensor.model import DEFAULT_WEIGHTS

BENCHMARKS = Path(__file__).resolve().parents[1] / "benchmarks"
TINY_OSM = TINY.replace(satellite_channels=6, map_kind="osm", map_channels=OSM_CHANNELS)

#: A folder no one may create files in, even root (Linux; absent elsewhere).
UNWRITABLE = Path("/proc")


@dataclass(frozen=True)
class Case:
    """One bad command line: ``module`` (dotted, or ``examples/<name>.py``), ``argv``
    (with placeholders) and a ``fragment`` of the expected error line."""

    module: str
    argv: tuple[str, ...]
    fragment: str

    @property
    def id(self) -> str:
        return f"{self.module.rsplit('/', 1)[-1].removesuffix('.py')}: {' '.join(self.argv)}"[:90]

    def resolved(self, files: dict[str, Path]) -> list[str]:
        """argv with its placeholders filled from ``files``."""
        named = {k: str(v) for k, v in files.items()}
        return [a.format(**named) for a in self.argv]


def main_of(module: str) -> Callable[[list[str]], int]:
    """The ``main(argv)`` of a module, an example script or a benchmark script."""
    if module.startswith("examples/"):
        return load_example(Path(module).stem).main
    if module.startswith("benchmarks/"):
        if str(BENCHMARKS) not in sys.path:
            sys.path.insert(0, str(BENCHMARKS))  # as tests/test_benchmarks.py imports them
        return importlib.import_module(Path(module).stem).main
    return importlib.import_module(module).main


def write_osm_square(path: Path, centre_xy: tuple[float, float], half_m: float) -> None:
    """An OSM file whose bounds are a UTM 30 square of half-side ``half_m`` around
    ``centre_xy``, one building in it."""
    import pyproj

    to_ll = pyproj.Transformer.from_crs("EPSG:32630", "EPSG:4326", always_xy=True)
    x, y = centre_xy
    (lon0, lat0), (lon1, lat1) = (to_ll.transform(x + s * half_m, y + s * half_m) for s in (-1, 1))
    corners = [(x + 2, y + 2), (x + 6, y + 2), (x + 6, y + 6), (x + 2, y + 6)]
    nodes = "".join(
        f'<node id="{k + 1}" lat="{la:.8f}" lon="{lo:.8f}"/>'
        for k, (lo, la) in enumerate(to_ll.transform(*c) for c in corners)
    )
    path.write_text(
        f'<?xml version="1.0"?><osm version="0.6"><bounds minlat="{lat0}" minlon="{lon0}" maxlat="{lat1}" '
        f'maxlon="{lon1}"/>{nodes}<way id="10"><nd ref="1"/><nd ref="2"/><nd ref="3"/><nd ref="4"/>'
        '<nd ref="1"/><tag k="building" v="yes"/></way></osm>'
    )


def write_bank(path: Path, n: int, seed: int) -> None:
    """A small valid bank in PairBank's format for the tiny net (as tests/test_train.py)."""
    rng = np.random.default_rng(seed)
    size = TINY.image_size
    meta = dict(config=vars(PairConfig(size=size, resolution=1.0)), seed=seed, samples=n)
    np.savez(
        path,
        meta=np.array(json.dumps(meta)),
        radar=(rng.random((n, size, size)) * 60).astype(np.uint8),
        satellite=(rng.random((n, 3, size, size)) * 255).astype(np.uint8),
        prior_heading=rng.uniform(-3, 3, n),
        true_heading=rng.uniform(-3, 3, n),
        offset=rng.uniform(-10, 10, (n, 2)).astype(np.float32),
    )


def bad_input_files(root: Path) -> dict[str, Path]:
    """The files the placeholders name, made under ``root``."""
    files = {
        "train": root / "train.npz",
        "val": root / "val.npz",
        "net": root / "tiny.json",
        "truncated_bank": root / "truncated.npz",
        "garbage_bank": root / "garbage.npz",
        "missing": root / "no_such_file.npz",
        "file": root / "a_file.txt",
        "folder": root / "empty_folder",
        "out": root / "run",
        "shipped_run": root / "shipped_run",
        "garbage_weights": root / "garbage.pt",
        "text_weights": root / "passwd.pt",
        "unwritable": UNWRITABLE,
        "weights": root / "tiny.pt",
        "osm_weights": root / "tiny_osm.pt",
        "near_osm": root / "near.osm",
        "far_osm": root / "far.osm",
        "unfinished_run": root / "unfinished_run",
        "garbage_run": root / "garbage_run",
        "shipped_baseline_run": root / "shipped_baseline_run",
    }
    write_bank(files["train"], 24, 0)
    write_bank(files["val"], 8, 1)
    files["net"].write_text(json.dumps(TINY.to_dict()))
    data = files["train"].read_bytes()
    files["truncated_bank"].write_bytes(data[: len(data) // 2])
    files["garbage_bank"].write_bytes(np.random.default_rng(0).bytes(4096))
    files["garbage_weights"].write_bytes(np.random.default_rng(1).bytes(4096))
    files["file"].write_text("not a folder\n")
    files["text_weights"].write_text(
        "root:x:0:0:root:/root:/bin/bash\ndaemon:x:1:1:daemon:/usr/sbin:/usr/sbin/nologin\n"
    )
    files["folder"].mkdir()
    files["shipped_run"].mkdir()
    shutil.copyfile(DEFAULT_WEIGHTS, files["shipped_run"] / "checkpoint.pt")
    torch.manual_seed(0)
    export_weights(RSLNet(TINY), files["weights"], {"name": "tiny-random"})
    export_weights(RSLNet(TINY_OSM), files["osm_weights"], {"name": "tiny-osm-random"})
    files["oxford"], truth = make_drive(root / "oxford", frames=12)
    centre = truth[:, :2].mean(0)
    write_osm_square(files["near_osm"], tuple(centre), 20.0)  # poses inside, crops (32 m half-width) not
    write_osm_square(files["far_osm"], (centre[0] + 5000.0, centre[1]), 300.0)
    files["unfinished_run"].mkdir()
    model = RSLNet(TINY)
    state = {"stage": 0, "step": 3, "elapsed_s": 1.0, "history": []}
    payload = {"net_config": TINY.to_dict(), "model": model.state_dict(), "optimizer": None, "state": state}
    payload.update(generator_state=torch.Generator().get_state(), train_config={"train_bank": str(files["train"])})
    save_checkpoint(files["unfinished_run"] / "checkpoint.pt", payload)
    files["garbage_run"].mkdir()
    shutil.copyfile(files["garbage_weights"], files["garbage_run"] / "checkpoint.pt")
    files["shipped_baseline_run"].mkdir()
    files["shipped_baseline_run"].joinpath("weights.pt").write_bytes(b"weights")
    shutil.copyfile(files["weights"], files["shipped_baseline_run"] / "checkpoint.pt")
    return files


def _where_unwritable(case: Case) -> list[Case]:
    """``[case]`` where the system has the ``UNWRITABLE`` folder, else no case."""
    return [case] if UNWRITABLE.is_dir() else []


_BANKS = ("--train-bank", "{train}", "--val-bank", "{val}", "--net", "{net}")
_TRAIN = (*_BANKS, "--out", "{out}")


def _train(*argv: str, fragment: str) -> Case:
    return Case("rslpf.train", tuple(argv), fragment)


TRAIN_CASES = [
    _train(*_TRAIN, "--batch-size", "0", fragment="argument --batch-size: must be an integer >= 1, got '0'"),
    _train(*_TRAIN, "--steps", "-1", "-1", "-1", fragment="argument --steps: must be an integer >= 0, got '-1'"),
    _train(*_TRAIN, "--steps", "0", "0", "0", fragment="nothing would be trained"),
    _train(*_TRAIN, "--minutes", "1", "-2", "1", fragment="argument --minutes: must be a number >= 0, got '-2'"),
    _train(*_TRAIN, "--minutes", "0", "0", "0", fragment="nothing would be trained"),
    _train(*_TRAIN, "--lr", "0", fragment="argument --lr: must be a number > 0, got '0'"),
    _train(*_TRAIN, "--lr", "-0.001", fragment="argument --lr: must be a number > 0"),
    _train(*_TRAIN, "--lr", "nan", fragment="argument --lr: must be a finite number, got 'nan'"),
    _train(*_TRAIN, "--train-headings", "1", fragment="argument --train-headings: must be an integer >= 2, got '1'"),
    _train(*_TRAIN, "--val-every", "0", fragment="argument --val-every: must be an integer >= 1, got '0'"),
    _train(*_TRAIN, "--batch-size", "500", fragment="batch size 500 exceeds the 24 training pairs"),
    _train(*_TRAIN, "--device", "banana", fragment="argument --device: 'banana' is not a torch device"),
    _train(*_TRAIN, "--device", "cuda:99", fragment="argument --device: 'cuda:99'"),
    *(
        []
        if torch.cuda.is_available()
        else [_train(*_TRAIN, "--device", "cuda", fragment="argument --device: 'cuda': ")]
    ),
    _train(
        "--train-bank",
        "{truncated_bank}",
        "--val-bank",
        "{val}",
        "--net",
        "{net}",
        "--out",
        "{out}",
        fragment="truncated.npz: not a readable pair bank (.npz)",
    ),  # fmt: skip
    _train(
        "--train-bank",
        "{garbage_bank}",
        "--val-bank",
        "{val}",
        "--net",
        "{net}",
        "--out",
        "{out}",
        fragment="garbage.npz: not a readable pair bank (.npz): no .npz (zip) or .npy header",
    ),  # fmt: skip
    _train(
        "--train-bank",
        "{train}",
        "--val-bank",
        "{missing}",
        "--net",
        "{net}",
        "--out",
        "{out}",
        fragment="argument --val-bank: ",
    ),  # fmt: skip
    _train(
        "--train-bank",
        "{folder}",
        "--val-bank",
        "{val}",
        "--net",
        "{net}",
        "--out",
        "{out}",
        fragment="is a folder, expected a file",
    ),  # fmt: skip
    _train(*_BANKS, "--out", "{file}", fragment="argument --out: "),
    _train(*_BANKS, "--out", "{file}/run", fragment="is a file, not a folder"),
    *_where_unwritable(_train(*_BANKS, "--out", "{unwritable}/rslpf_run", fragment="is not writable")),
    _train(*_BANKS, "--out", "{shipped_run}", fragment="inference weights without training state"),
    _train(*_TRAIN, "--init-from", "{garbage_weights}", fragment="garbage.pt: not a readable checkpoint"),
    _train(*_TRAIN, "--net", "banana", fragment="unknown net config 'banana'"),
    _train("--out", "{out}", fragment="the following arguments are required: --train-bank, --val-bank"),
]

_COMPARE = "rslpf.sim.compare_real"
COMPARE_CASES = [
    Case(_COMPARE, ("--scans", "0"), "argument --scans: must be an integer >= 1, got '0'"),
    Case(_COMPARE, ("--scans", "100000"), "argument --scans: must be at most 200"),
    Case(_COMPARE, ("--world", "urban:abc"), "argument --world: 'urban:abc': SEED 'abc' must be an integer >= 0"),
    Case(_COMPARE, ("--world", "moon:3"), "world kind 'moon' is not one of urban, highway, street"),
    Case(_COMPARE, ("--data", "{folder}"), "no radar scans (expected"),
    Case(_COMPARE, ("--data", "{missing}"), "no such folder"),
    Case(_COMPARE, ("--image", "{folder}"), "argument --image: "),
    *_where_unwritable(Case(_COMPARE, ("--image", "{unwritable}/compare.png"), "is not writable")),
    Case(_COMPARE, ("--image", "{folder}/compare.jpg"), "name it *.png"),
    Case(_COMPARE, ("--json", "{folder}"), "argument --json: "),
    *_where_unwritable(Case(_COMPARE, ("--json", "{unwritable}/compare.json"), "is not writable")),
    Case(_COMPARE, ("--json", "{file}/compare.json"), "is a file, not a folder"),
    Case(_COMPARE, ("--image-size", "0"), "argument --image-size: must be an integer >= 1"),
    Case(_COMPARE, ("--image-res", "0"), "argument --image-res: must be a number > 0"),
    Case(_COMPARE, ("--radar", "bins=3"), "argument --radar: 'bins=3': expected NAME=VALUE with NAME one of"),
    Case(_COMPARE, ("--radar", "gain_db=loud"), "argument --radar: 'gain_db=loud': 'loud' is not a number"),
    Case(_COMPARE, ("--radar", "rays_per_azimuth=2.5"), "rays_per_azimuth is an integer"),
    Case(_COMPARE, ("--radar", "range_step_bins=0"), "radar settings out of range: range_step_bins=0 (in [1, 64])"),
    Case(_COMPARE, ("--radar", "beam_height=-1"), "radar settings out of range: beam_height=-1 (> 0)"),
    Case(_COMPARE, ("--radar", "gain_db=70", "--radar", "gain_db=71"), "--radar: gain_db given more than once"),
]

_EKF, _GRAPH = "examples/ekf_filterpy.py", "examples/gtsam_own_graph.py"
EXAMPLE_CASES = [
    case
    for script in (_EKF, _GRAPH)
    for case in (
        Case(script, ("--outlier-rate", "2"), "argument --outlier-rate: must be in [0, 1), got '2'"),
        Case(script, ("--outlier-rate", "1"), "argument --outlier-rate: must be in [0, 1), got '1'"),
        Case(script, ("--outlier-rate", "-0.1"), "argument --outlier-rate: must be in [0, 1)"),
        Case(script, ("--frames", "0"), "argument --frames: must be an integer >= 1, got '0'"),
        Case(script, ("--frames", "10000000"), "argument --frames: must be at most 10000"),
        Case(script, ("--seed", "-3"), "argument --seed: must be an integer >= 0"),
        Case(script, ("--out", "{folder}"), "argument --out: "),
        *_where_unwritable(Case(script, ("--out", "{unwritable}/example.json"), "is not writable")),
        Case(script, ("--drive", "urban:3:300", "--weights", "{missing}"), "argument --weights: "),
        Case(script, ("--drive", "banana"), "'banana': not a drive name"),
    )
] + [Case(_GRAPH, ("--gnss-sigma-scale", "0"), "argument --gnss-sigma-scale: must be a number > 0")]

#: The drive-length cap (``rslpf.data.drives.parse_drive_name``) seen from the command that hit it.
DRIVE_CASES = [
    Case("rslpf.run", ("--drive", "urban:1:1e7"), "drive length 1e+07 m exceeds the 15000 m cap"),
    Case("rslpf.run", ("--drive", "urban:1:inf"), "drive length inf m must be a finite number > 0"),
]

_NO_CUDA = not torch.cuda.is_available()


def _cases(module: str, *rows: tuple[tuple[str, ...], str] | None) -> list[Case]:
    """Cases of one module from (argv, fragment) rows; None rows (not on this machine) are left out."""
    return [Case(module, argv, fragment) for argv, fragment in (r for r in rows if r is not None)]


def _unwritable(row: tuple[tuple[str, ...], str]) -> tuple[tuple[str, ...], str] | None:
    return row if UNWRITABLE.is_dir() else None


def _no_cuda(row: tuple[tuple[str, ...], str]) -> tuple[tuple[str, ...], str] | None:
    return row if _NO_CUDA else None


_OUT = ("--out", "{out}")
_W = ("--weights", "{weights}")
_OX = ("--drive", "{oxford}")

#: rslpf.run and rslpf.evaluate share these (the same options, the same checks)
_RUN_AND_EVALUATE = [
    (("--frames", "-5", *_OUT), "argument --frames: must be an integer >= 0, got '-5'"),
    (("--every", "0", *_OUT), "argument --every: must be an integer >= 1, got '0'"),
    (("--every", "-1", *_OUT), "argument --every: must be an integer >= 1, got '-1'"),
    (("--device", "banana", *_OUT), "argument --device: 'banana' is not a torch device"),
    _no_cuda((("--device", "cuda", *_OUT), "argument --device: 'cuda': ")),
    (("--threads", "-1", *_OUT), "argument --threads: must be an integer >= 0"),
    (("--seed", "-1", *_OUT), "argument --seed: must be an integer >= 0"),
    (("--out", "{file}"), "argument --out: "),
    (("--out", "{file}/run"), "is a file, not a folder"),
    _unwritable((("--out", "{unwritable}/rslpf_run"), "is not writable")),
    (("--weights", "{missing}", *_OUT), "argument --weights: "),
    (("--weights", "{folder}", *_OUT), "is a folder, expected a file"),
    (("--weights", "{garbage_weights}", *_OUT), "garbage.pt: not a readable checkpoint"),
    (("--weights", "{text_weights}", *_OUT), "passwd.pt: not a readable checkpoint: not a torch archive (its bytes"),
    (("--map", "banana", *_OUT), "argument --map: 'banana' is neither imagery nor osm nor a map file"),
    (("--map", "osm", "--satellite", "{file}", *_OUT), "--map and --satellite both name a map"),
    (("--heading-mode", "sideways", *_OUT), "argument --heading-mode: unknown heading mode 'sideways'"),
    (("--heading-mode", "top1", *_OUT), "argument --heading-mode: HeadingMode: candidates must be 0 or >= 2"),
    (("--extrinsics", "{missing}", *_OUT), "argument --extrinsics: "),
    (("--extrinsics", "{folder}", *_OUT), "only an Oxford drive folder takes extrinsics, not 'robotcar_01'"),
    ((*_OX, *_OUT), "a real drive needs its map; pass --map"),
    ((*_OX, "--map", "osm", *_OUT), "--map osm: a real drive's map is a file"),
    ((*_OX, "--map", "{far_osm}", *_W, *_OUT), "far.osm covers ["),
    ((*_OX, "--map", "{far_osm}", "--allow-partial", *_W, *_OUT), "0 of 12 points lie 0 m inside it"),
    ((*_OX, "--map", "{near_osm}", "--weights", "{osm_weights}", *_OUT), "(--allow-partial skips the others)"),
    ((*_OX, "--map", "{near_osm}", *_W, *_OUT), "the weights (tiny) take imagery maps"),
    (("--drive", "{folder}", "--map", "{near_osm}", *_W, *_OUT), "holds no gt/radar_odometry.csv, gps/ or applanix/"),
    (("--drive", "banana", *_W, *_OUT), "'banana': not a drive name"),
]

RUN_CASES = _cases(
    "rslpf.run",
    *_RUN_AND_EVALUATE,
    (("--particles", "1", *_OUT), "argument --particles: must be an integer >= 2, got '1'"),
    (("--gnss-exponent", "2", *_OUT), "argument --gnss-exponent: must be in [0, 1], got '2'"),
    (("--likelihood-exponent", "0", *_OUT), "argument --likelihood-exponent: must be in (0, 1], got '0'"),
    (("--gnss-outlier-weight", "1", *_OUT), "argument --gnss-outlier-weight: must be in [0, 1), got '1'"),
    (("--smoother-factor", "banana", *_OUT), "argument --smoother-factor: invalid choice: 'banana'"),
)

EVALUATE_CASES = _cases(
    "rslpf.evaluate",
    *_RUN_AND_EVALUATE,
    (("--max-offset", "-10", *_OUT), "argument --max-offset: must be a number >= 0, got '-10'"),
    (("--batch-size", "0", *_OUT), "argument --batch-size: must be an integer >= 1, got '0'"),
    (("--priors-per-frame", "0", *_OUT), "argument --priors-per-frame: must be an integer >= 1, got '0'"),
    (("--figures", "-1", *_OUT), "argument --figures: must be an integer >= 0"),
    (("--map-shift", "1", "nan", *_OUT), "argument --map-shift: must be a finite number, got 'nan'"),
    (("--min-range", "-5", *_OUT), "argument --min-range: must be a number >= 0, got '-5'"),
    (("--radar", "gain_db=1", "--radar", "gain_db=2", *_OUT), "--radar: gain_db given more than once"),
    (("--radar", "range_step_bins=0", *_OUT), "range_step_bins=0"),
)

_SHOW_OUT = ("--out", "{out}/frame.png")
SHOW_CASES = _cases(
    "rslpf.show",
    (("--frame", "-1", *_SHOW_OUT), "argument --frame: must be an integer >= 0, got '-1'"),
    ((*_OX, "--map", "{near_osm}", "--frame", "12", *_SHOW_OUT), "--frame 12: oxford has frames 0 to 11"),
    (("--out", "{folder}"), "argument --out: "),
    (("--out", "{out}/frame"), "the figure is written as PNG; name it *.png"),
    (("--out", "{out}/frame.jpg"), "name it *.png"),
    (("--out", "{file}/frame.png"), "is a file, not a folder"),
    _unwritable((("--out", "{unwritable}/frame.png"), "is not writable")),
    (("--tracks", "{folder}", *_SHOW_OUT), "argument --tracks: "),
    (("--size", "0", *_SHOW_OUT), "argument --size: must be an integer >= 8"),
    (("--resolution", "0", *_SHOW_OUT), "argument --resolution: must be a number > 0"),
    (("--map", "banana", *_SHOW_OUT), "argument --map: 'banana' is neither imagery nor osm nor a map file"),
    ((*_OX, *_SHOW_OUT), "a real drive needs its map; pass --map"),
    ((*_OX, "--map", "{far_osm}", *_SHOW_OUT), "far.osm covers ["),
    (("--drive", "banana", *_SHOW_OUT), "'banana': not a drive name"),
)

_BANK_OUT = ("--out", "{out}/bank.npz")
_SPLIT = ("--split", "train")
BANK_CASES = _cases(
    "rslpf.data.bank",
    ((*_SPLIT, "--worlds", "0", *_BANK_OUT), "argument --worlds: must be an integer >= 1, got '0'"),
    ((*_SPLIT, "--worlds", "-1", *_BANK_OUT), "argument --worlds: must be an integer >= 1, got '-1'"),
    ((*_SPLIT, "--frames-per-drive", "0", *_BANK_OUT), "argument --frames-per-drive: must be an integer >= 1"),
    ((*_SPLIT, "--highway-share", "2", *_BANK_OUT), "argument --highway-share: must be in [0, 1], got '2'"),
    ((*_SPLIT, "--pairs-per-scan", "0", *_BANK_OUT), "argument --pairs-per-scan: must be an integer >= 1"),
    ((*_SPLIT, "--workers", "0", *_BANK_OUT), "argument --workers: must be an integer >= 1"),
    ((*_SPLIT, "--length", "-5", *_BANK_OUT), "argument --length: must be a number > 0"),
    ((*_SPLIT, "--length", "1e7", *_BANK_OUT), "drive length 1e+07 m exceeds the 15000 m cap"),
    ((*_SPLIT, "--length", "0.5", *_BANK_OUT), "--length 0.5: a drive is at least 1 m long"),
    ((*_SPLIT, "--first-world", "5000", *_BANK_OUT), "train: only "),
    ((*_SPLIT, "--out", "{folder}"), "argument --out: "),
    ((*_SPLIT, "--out", "{out}/bank"), "a pair bank is an .npz file; name it *.npz"),
    ((*_SPLIT, "--out", "{file}/bank.npz"), "is a file, not a folder"),
    _unwritable(((*_SPLIT, "--out", "{unwritable}/bank.npz"), "is not writable")),
    ((*_SPLIT, "--map", "{near_osm}", *_BANK_OUT), "--map "),
    ((*_SPLIT, "--extrinsics", "{folder}", *_BANK_OUT), "only with --drive"),
    ((*_SPLIT, "--net", "banana", *_BANK_OUT), "unknown net config 'banana'"),
    ((*_SPLIT, "--radar", "azimuths=100", *_BANK_OUT), "argument --radar: 'azimuths=100': expected NAME=VALUE"),
    ((*_SPLIT, "--radar", "rays_per_azimuth=1000", *_BANK_OUT), "rays_per_azimuth=1000 (in [1, 16])"),
    ((*_OX, "--map", "{near_osm}", "--radar", "gain_db=70", *_BANK_OUT), "--radar: only for simulated worlds"),
    ((*_BANK_OUT,), "one of the arguments --split --drive is required"),
    ((*_OX, *_BANK_OUT), "--map imagery: a real drive's map is a file"),
    (("--drive", "{missing}", *_BANK_OUT), "argument --drive: "),
    ((*_OX, "--map", "{missing}", *_BANK_OUT), "argument --map: "),
    ((*_OX, "--map", "{near_osm}", "--extrinsics", "{missing}", *_BANK_OUT), "argument --extrinsics: "),
)

_VAL = ("--val-bank", "{val}")
CALIBRATE_CASES = _cases(
    "rslpf.calibrate",
    ((*_VAL, *_W, "--samples", "0"), "argument --samples: must be an integer >= 1, got '0'"),
    ((*_VAL, *_W, "--heading-mode", "sideways"), "argument --heading-mode: unknown heading mode 'sideways'"),
    (("--val-bank", "{missing}", *_W), "argument --val-bank: "),
    (("--val-bank", "{garbage_bank}", *_W), "garbage.npz: not a readable pair bank (.npz)"),
    ((*_VAL, "--weights", "{garbage_weights}"), "garbage.pt: not a readable checkpoint"),
    ((*_VAL,), "bank images are 64 px at 1 m/px but net config 'cpu' needs 128 px at 1.3 m/px"),
    ((*_VAL, "--weights", "{osm_weights}"), "bank crops are imagery; net 'tiny' takes osm maps"),
    ((*_VAL, *_W, "--out", "{folder}"), "argument --out: "),
    ((*_VAL, *_W, "--out", "{file}/calibration.json"), "is a file, not a folder"),
    _unwritable(((*_VAL, *_W, "--out", "{unwritable}/calibration.json"), "is not writable")),
    ((*_W,), "the following arguments are required: --val-bank"),
    ((*_VAL, *_W, "--make-default"), "--make-default and --note need --store"),
    ((*_VAL, *_W, "--store", "{out}/weights.txt"), "weights are written as a .pt file; name it *.pt"),
    ((*_VAL, *_W, "--store", "{folder}"), "argument --store: "),
)

_EXPORT_OUT = ("--out", "{out}/weights.pt")
EXPORT_CASES = _cases(
    "rslpf.export",
    (("--run", "{shipped_run}", *_VAL, *_EXPORT_OUT), "inference weights without training state"),
    (("--run", "{unfinished_run}", *_VAL, *_EXPORT_OUT), "training has not finished all three stages (stage 0)"),
    (("--run", "{garbage_run}", *_VAL, *_EXPORT_OUT), "checkpoint.pt: not a readable checkpoint"),
    (("--run", "{folder}", *_VAL, *_EXPORT_OUT), "checkpoint.pt: no such checkpoint"),
    (("--run", "{missing}", *_VAL, *_EXPORT_OUT), "argument --run: "),
    (("--run", "{file}", *_VAL, *_EXPORT_OUT), "argument --run: "),
    (("--run", "{shipped_run}", "--val-bank", "{missing}", *_EXPORT_OUT), "argument --val-bank: "),
    (("--run", "{shipped_run}", *_VAL, "--out", "{out}/weights.json"), "weights are written as a .pt file"),
    (("--run", "{shipped_run}", *_VAL, "--out", "{folder}"), "argument --out: "),
    _unwritable((("--run", "{shipped_run}", *_VAL, "--out", "{unwritable}/w.pt"), "is not writable")),
    (("--run", "{shipped_run}", *_VAL, *_EXPORT_OUT, "--card", "{folder}"), "argument --card: "),
    (("--run", "{shipped_run}", *_VAL, *_EXPORT_OUT, "--heading-modes", "argmax", "sideways"), "heading mode"),
)

_BT = ("--method", "direct_regression", "--train-bank", "{train}", "--val-bank", "{val}")
BASELINE_TRAIN_CASES = _cases(
    "rslpf.baselines.train",
    ((*_BT, *_OUT, "--batch-size", "0"), "argument --batch-size: must be an integer >= 1, got '0'"),
    ((*_BT, *_OUT, "--lr", "0"), "argument --lr: must be a number > 0, got '0'"),
    ((*_BT, *_OUT, "--steps", "-1"), "argument --steps: must be an integer >= 0, got '-1'"),
    ((*_BT, *_OUT, "--steps", "0"), "nothing would be trained"),
    ((*_BT, *_OUT, "--minutes", "-1"), "argument --minutes: must be a number >= 0"),
    ((*_BT, *_OUT, "--minutes", "0", "0"), "nothing would be trained"),
    ((*_BT, *_OUT, "--val-every", "0"), "argument --val-every: must be an integer >= 1"),
    ((*_BT, *_OUT, "--val-samples", "0"), "argument --val-samples: must be an integer >= 1"),
    ((*_BT, *_OUT, "--checkpoint-every", "0"), "argument --checkpoint-every: must be a number > 0"),
    ((*_BT, *_OUT, "--device", "banana"), "argument --device: 'banana' is not a torch device"),
    ((*_BT, *_OUT, "--seed", "-1"), "argument --seed: must be an integer >= 0"),
    ((*_BT, *_OUT, "--method", "banana"), "argument --method: invalid choice: 'banana'"),
    (("--method", "direct_regression", "--train-bank", "{missing}", "--val-bank", "{val}", *_OUT), "--train-bank"),
    (
        ("--method", "direct_regression", "--train-bank", "{garbage_bank}", "--val-bank", "{val}", *_OUT),
        "garbage.npz: not a readable pair bank (.npz)",
    ),
    ((*_BT, "--out", "{file}"), "argument --out: "),
    _unwritable(((*_BT, "--out", "{unwritable}/rslpf_run"), "is not writable")),
    ((*_BT, "--out", "{shipped_run}"), "inference weights without training state"),
    ((*_BT, *_OUT, "--init-from", "{garbage_weights}"), "garbage.pt: not a readable checkpoint"),
    ((*_BT, *_OUT, "--init-from", "{missing}"), "argument --init-from: "),
    ((*_BT, *_OUT, "--options", "{file}"), "a_file.txt: line 1: not valid JSON"),
    ((*_BT, *_OUT, "--options", "{garbage_bank}"), "garbage.npz: not a text file"),
    ((*_BT, *_OUT, "--options", "{missing}"), "argument --options: "),
)

SHIP_CASES = _cases(
    "rslpf.baselines.ship",
    (("--run", "{missing}", "--dest", "{out}"), "argument --run: "),
    (("--run", "{shipped_run}", "--dest", "{out}"), "no weights.pt (has its training finished?)"),
    (("--run", "{shipped_baseline_run}", "--dest", "{out}"), "inference weights without training state"),
    (("--run", "{shipped_baseline_run}", "--dest", "{file}"), "argument --dest: "),
    _unwritable((("--run", "{shipped_baseline_run}", "--dest", "{unwritable}/baselines"), "is not writable")),
)

REGISTRY_CASES = _cases("rslpf.baselines.registry", (("--net", "banana"), "unknown net config 'banana'"))

_RS = ("--drive", "{oxford}", "--map", "{near_osm}")
_RS_OUT = ("--out", "{out}")
REAL_STREET_CASES = _cases(
    "rslpf.evaluation.real_street",
    (("--drive", "{missing}", "--map", "{near_osm}", *_RS_OUT), "argument --drive: "),
    (("--drive", "{oxford}", "--map", "{file}", *_RS_OUT), "a_file.txt': not an OpenStreetMap file"),
    (("--drive", "{oxford}", "--map", "{missing}", *_RS_OUT), "argument --map: "),
    (("--drive", "{oxford}", "--map", "{far_osm}", *_RS_OUT), "far.osm covers ["),
    ((*_RS, "--shifts", "0", *_RS_OUT), "argument --shifts: must be an integer >= 1, got '0'"),
    ((*_RS, "--seed", "-1", *_RS_OUT), "argument --seed: must be an integer >= 0"),
    ((*_RS, "--radar", "gain_db=inf", *_RS_OUT), "argument --radar: 'gain_db=inf': must be a finite number"),
    ((*_RS, "--extrinsics", "{missing}", *_RS_OUT), "argument --extrinsics: "),
    ((*_RS, "--out", "{file}"), "argument --out: "),
    ((*_RS, "--out", "{file}/street"), "is a file, not a folder"),
    _unwritable(((*_RS, "--out", "{unwritable}/street"), "is not writable")),
    ((*_RS_OUT,), "the following arguments are required: --drive, --map"),
)

BENCHMARK_CASES = [
    *_cases(
        "benchmarks/compare.py",
        (("--every", "0", *_OUT), "argument --every: must be an integer >= 1, got '0'"),
        (("--every", "5", "--pipeline-every", "2", *_OUT), "--every 5 must be a multiple of --pipeline-every 2"),
        (("--frames", "-1", *_OUT), "argument --frames: must be an integer >= 0"),
        (("--quick-frames", "0", *_OUT), "argument --quick-frames: must be an integer >= 1"),
        (("--max-offset", "-1", *_OUT), "argument --max-offset: must be a number >= 0"),
        (("--particles", "1", *_OUT), "argument --particles: must be an integer >= 2"),
        (("--batch-size", "0", *_OUT), "argument --batch-size: must be an integer >= 1"),
        (("--device", "banana", *_OUT), "argument --device: 'banana' is not a torch device"),
        (("--weights", "{missing}", *_OUT), "argument --weights: "),
        (("--baseline-dir", "{missing}", *_OUT), "argument --baseline-dir: "),
        (("--satellite", "no-equals-sign", *_OUT), "argument --satellite: 'no-equals-sign': expected DRIVE=IMAGERY"),
        (("--satellite", "d={missing}", *_OUT), "argument --satellite: "),
        (("--canny-config", "{folder}", *_OUT), "argument --canny-config: "),
        (("--train-missing", *_OUT), "--train-missing needs --train-bank and --val-bank"),
        (("--out", "{file}"), "argument --out: "),
        (("--out", "{file}/results"), "is a file, not a folder"),
    ),
    *_cases(
        "benchmarks/speed.py",
        (("--threads", "0", *_OUT), "argument --threads: must be an integer >= 1, got '0'"),
        (("--repeats", "0", *_OUT), "argument --repeats: must be an integer >= 1"),
        (("--warmup", "-1", *_OUT), "argument --warmup: must be an integer >= 0"),
        (("--device", "banana", *_OUT), "argument --device: 'banana' is not a torch device"),
        (("--configs", "banana", *_OUT), "unknown net config 'banana'"),
        (("--out", "{file}"), "argument --out: "),
    ),
    *_cases(
        "benchmarks/canny_cv_check.py",
        (("--every", "0", "--out", "{out}/c.json"), "argument --every: must be an integer >= 1"),
        (("--tune-frames", "0", "--out", "{out}/c.json"), "argument --tune-frames: must be an integer >= 1"),
        (("--search-radius", "0", "--out", "{out}/c.json"), "argument --search-radius: must be a number > 0"),
        (("--map", "banana", "--out", "{out}/c.json"), "argument --map: invalid choice: 'banana'"),
        (("--out", "{folder}"), "argument --out: "),
    ),
    *_cases(
        "benchmarks/fixed_lag.py",
        (("--frames", "1"), "argument --frames: must be an integer >= 2, got '1'"),
        (("--lags", "10", "0"), "argument --lags: must be a number > 0, got '0'"),
        (("--json", "{folder}"), "argument --json: "),
        (("--json", "{file}/lag.json"), "is a file, not a folder"),
    ),
    *_cases(
        "benchmarks/map_check.py",
        (("--frames", "1"), "argument --frames: must be an integer >= 2, got '1'"),
        (("--maps", "lidar"), "argument --maps: invalid choice: 'lidar'"),
        (("--radius", "0"), "argument --radius: must be a number > 0, got '0'"),
        (("--json", "{folder}"), "argument --json: "),
    ),
    *_cases(
        "benchmarks/quality_gate.py",
        (("--frames", "10"), "argument --frames: must be an integer >= 160, got '10'"),
        (("--false-alarms", "1"), "argument --false-alarms: must be in [0, 1), got '1'"),
        (("--particles", "1"), "argument --particles: must be an integer >= 2"),
        (("--json", "{folder}"), "argument --json: "),
        (("--suite", "{file}"), "a_file.txt: not a benchmarks/worlds.py record file"),
    ),
    *_cases(
        "benchmarks/radar_calibration.py",
        (("--candidate", "gain_db=1,gain_db=2"), "argument --candidate: 'gain_db=1,gain_db=2': a setting given more"),
        (("--candidate", "bins=3"), "argument --candidate: 'bins=3': expected NAME=VALUE"),
        (("--candidate", "range_step_bins=0", "--data", "{folder}"), "radar settings out of range: range_step_bins=0"),
        (("--candidate", "", "--scans", "0"), "argument --scans: must be an integer >= 1"),
        (("--candidate", "", "--scans", "100000"), "argument --scans: must be at most 200"),
        (("--candidate", "", "--data", "{missing}"), "argument --data: "),
        (("--candidate", "", "--json", "{folder}"), "argument --json: "),
    ),
    *_cases(
        "benchmarks/worlds.py",
        (("--split", "train"), "argument --split: invalid choice: 'train'"),
        (("--urban-length", "0"), "argument --urban-length: must be a number > 0, got '0'"),
        (("--particles", "1"), "argument --particles: must be an integer >= 2, got '1'"),
        (
            ("--set", "particles=5"),
            "argument --set: 'particles=5': expected NAME=VALUE with NAME one of likelihood_exponent",
        ),
        (("--set", "likelihood_exponent=x"), "argument --set: "),
        (("--json", "{folder}"), "argument --json: "),
    ),
]

CASES = (
    TRAIN_CASES
    + COMPARE_CASES
    + EXAMPLE_CASES
    + DRIVE_CASES
    + RUN_CASES
    + EVALUATE_CASES
    + SHOW_CASES
    + BANK_CASES
    + CALIBRATE_CASES
    + EXPORT_CASES
    + BASELINE_TRAIN_CASES
    + SHIP_CASES
    + REGISTRY_CASES
    + REAL_STREET_CASES
    + BENCHMARK_CASES
)
