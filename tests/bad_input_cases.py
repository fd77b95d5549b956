"""Bad command lines and the error line each must give: a table that test files import
(``tests/test_bad_input.py`` runs it). Not collected by pytest.

A ``Case`` names the command's module (``rslpf.train``) or example script
(``examples/ekf_filterpy.py``), its argv, and a fragment of the one ``error:`` line it must
print. Arguments may hold ``{placeholders}`` that ``bad_input_files`` fills with files made in a
temporary folder: ``{train}`` / ``{val}`` (small valid pair banks), ``{net}`` (the tiny net's
JSON), ``{truncated_bank}``, ``{garbage_bank}``, ``{missing}`` (a path that does not exist),
``{file}`` (an existing file), ``{folder}`` (an empty existing folder), ``{out}`` (a fresh run
folder), ``{shipped_run}`` (a run folder whose checkpoint.pt is the shipped inference weights),
``{garbage_weights}``. To cover another command, append rows to ``CASES`` (or a list of your
own) and, where it needs other inputs, a placeholder to ``bad_input_files``.
"""

from __future__ import annotations

import importlib
import json
import shutil
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import torch
from example_helpers import load_example
from tiny_net import TINY

from rslpf.data.pairs import PairConfig
from rslpf.sensor.model import DEFAULT_WEIGHTS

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
    """The ``main(argv)`` of a module or of an example script."""
    if module.startswith("examples/"):
        return load_example(Path(module).stem).main
    return importlib.import_module(module).main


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
        "unwritable": UNWRITABLE,
    }
    write_bank(files["train"], 24, 0)
    write_bank(files["val"], 8, 1)
    files["net"].write_text(json.dumps(TINY.to_dict()))
    data = files["train"].read_bytes()
    files["truncated_bank"].write_bytes(data[: len(data) // 2])
    files["garbage_bank"].write_bytes(np.random.default_rng(0).bytes(4096))
    files["garbage_weights"].write_bytes(np.random.default_rng(1).bytes(4096))
    files["file"].write_text("not a folder\n")
    files["folder"].mkdir()
    files["shipped_run"].mkdir()
    shutil.copyfile(DEFAULT_WEIGHTS, files["shipped_run"] / "checkpoint.pt")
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

CASES = TRAIN_CASES + COMPARE_CASES + EXAMPLE_CASES + DRIVE_CASES
