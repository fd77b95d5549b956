"""What every rslpf command line shares: logging set up once, bad input ends in one line on
stderr and exit status 2, Ctrl-C in one line and exit status 130.

Command lines check their arguments before any work, in two places:

- **while parsing**: ``ArgumentParser`` (a drop-in ``argparse.ArgumentParser``) turns every
  parse error into a ``ConfigError``, so that ``cli_main`` prints it as the one line
  ``error: argument --batch-size: must be an integer >= 1, got '0' (see --help)`` and returns 2
  (no usage block, no ``SystemExit``). The ``type=`` validators below raise
  ``argparse.ArgumentTypeError`` with what is allowed; they work with a plain
  ``argparse.ArgumentParser`` too (exit status 2 with argparse's usage line).
- **after parsing**, for what depends on several arguments or on files: raise an
  ``RslpfError`` subclass from ``main``.

Validators (each ``str -> value``, for ``add_argument(type=...)``): ``positive_int``,
``non_negative_int``, ``int_at_least(n)``, ``positive_float``, ``non_negative_float``,
``finite_float``, ``float_in(low, high, ...)`` and ``probability`` ([0, 1]),
``existing_file``, ``existing_folder``, ``output_folder`` (creatable and writable; created by
the command, not here), ``output_file`` (not a folder, its folder creatable and writable) and
``torch_device`` (a device this torch build has: ``cuda`` on a CPU-only build is refused);
``name_value(fields)`` for ``NAME=VALUE`` settings. ``command_line`` is how a command's record
files write the command that made them.
"""

from __future__ import annotations

import argparse
import functools
import logging
import math
import os
import sys
import tempfile
from collections.abc import Callable, Mapping, Sequence
from pathlib import Path
from typing import NoReturn, ParamSpec

from .errors import ConfigError, RslpfError

__all__ = [
    "cli_main",
    "configure_logging",
    "ArgumentParser",
    "positive_int",
    "non_negative_int",
    "int_at_least",
    "positive_float",
    "non_negative_float",
    "finite_float",
    "float_in",
    "probability",
    "existing_file",
    "existing_folder",
    "output_folder",
    "output_file",
    "torch_device",
    "weights_file",
    "available_cores",
]

P = ParamSpec("P")
LOG_FORMAT = "%(levelname)s %(name)s: %(message)s"


def configure_logging() -> None:
    """Log warnings and worse to stderr (``RSLPF_LOG_LEVEL``, e.g. INFO or DEBUG, for more).
    Called by the command lines only: importing rslpf configures nothing."""
    level = os.environ.get("RSLPF_LOG_LEVEL", "WARNING").upper()
    logging.basicConfig(level=getattr(logging, level, logging.WARNING), format=LOG_FORMAT)


def cli_main(main: Callable[P, int]) -> Callable[P, int]:
    """Decorate a ``main(argv) -> int`` entry point: logging is configured; an ``RslpfError``
    (bad input: a missing or malformed file, a wrong shape, an inconsistent config) prints
    ``error: <message>`` on stderr and returns 2, without a traceback; Ctrl-C prints
    ``interrupted`` and returns 130. Any other exception is a bug and propagates."""

    @functools.wraps(main)
    def wrapper(*args: P.args, **kwargs: P.kwargs) -> int:
        configure_logging()
        try:
            return main(*args, **kwargs)
        except RslpfError as exc:
            print(f"error: {exc}", file=sys.stderr)
            return 2
        except KeyboardInterrupt:
            print("interrupted", file=sys.stderr)
            return 130

    return wrapper


class ArgumentParser(argparse.ArgumentParser):
    """``argparse.ArgumentParser`` whose parse errors raise ``ConfigError`` (one line, for
    ``cli_main``) instead of printing the usage and exiting; ``--help`` is unchanged."""

    def error(self, message: str) -> NoReturn:
        raise ConfigError(f"{message} (see --help)")


# -- numbers ---------------------------------------------------------------------------------
def available_cores() -> int:
    """The CPU cores this process may run on (its affinity where the OS has one)."""
    try:
        return len(os.sched_getaffinity(0))
    except AttributeError:  # not Linux
        return os.cpu_count() or 1


def _number(text: str, kind: type) -> float | int:
    """``text`` as an int or a finite float; ArgumentTypeError naming it otherwise."""
    what = "an integer" if kind is int else "a number"
    try:
        value = kind(text)
    except (TypeError, ValueError):
        raise argparse.ArgumentTypeError(f"must be {what}, got {text!r}") from None
    if kind is float and not math.isfinite(value):
        raise argparse.ArgumentTypeError(f"must be a finite number, got {text!r}")
    return value


def int_at_least(low: int) -> Callable[[str], int]:
    """A validator of integers >= ``low``."""

    def check(text: str) -> int:
        value = int(_number(text, int))
        if value < low:
            raise argparse.ArgumentTypeError(f"must be an integer >= {low}, got {text!r}")
        return value

    check.__name__ = f"int_at_least_{low}"
    return check


positive_int = int_at_least(1)
positive_int.__doc__ = "An integer >= 1 (a count, a batch size, a period in steps)."
non_negative_int = int_at_least(0)
non_negative_int.__doc__ = "An integer >= 0 (a seed, a budget where 0 means none)."


def finite_float(text: str) -> float:
    """Any finite number (no NaN, no inf)."""
    return float(_number(text, float))


def float_in(
    low: float = -math.inf, high: float = math.inf, low_closed: bool = True, high_closed: bool = True
) -> Callable[[str], float]:
    """A validator of finite numbers in the interval from ``low`` to ``high`` (closed or open
    at each end)."""
    interval = f"{'[' if low_closed else '('}{low:g}, {high:g}{']' if high_closed else ')'}"

    def check(text: str) -> float:
        value = finite_float(text)
        above = value >= low if low_closed else value > low
        below = value <= high if high_closed else value < high
        if not (above and below):
            raise argparse.ArgumentTypeError(f"must be in {interval}, got {text!r}")
        return value

    check.__name__ = f"float_in_{interval}"
    return check


def name_value(
    fields: Mapping[str, type] | Callable[[], Mapping[str, type]],
) -> Callable[[str], tuple[str, float]]:
    """A validator of ``NAME=VALUE``: NAME one of ``fields`` (name -> ``int`` or ``float``, or a
    function giving them, called when a value is parsed), VALUE a finite number (whole for an
    ``int`` field). Returns ``(name, value)``."""

    def check(text: str) -> tuple[str, float]:
        allowed = fields() if callable(fields) else fields
        name, sep, value = text.partition("=")
        name = name.strip()
        if not sep or name not in allowed:
            raise argparse.ArgumentTypeError(f"{text!r}: expected NAME=VALUE with NAME one of {', '.join(allowed)}")
        try:
            number = float(value)
        except ValueError:
            raise argparse.ArgumentTypeError(f"{text!r}: {value!r} is not a number") from None
        if not math.isfinite(number):
            raise argparse.ArgumentTypeError(f"{text!r}: must be a finite number")
        if allowed[name] is int and number != int(number):
            raise argparse.ArgumentTypeError(f"{text!r}: {name} is an integer")
        return name, number

    return check


def command_line(prog: str, argv: Sequence[str] | None) -> str:
    """The command as typed: ``prog`` (e.g. ``python benchmarks/worlds.py``) and its arguments
    (``argv``, or the process's own when None)."""
    return " ".join([prog, *(sys.argv[1:] if argv is None else argv)])


def positive_float(text: str) -> float:
    """A finite number > 0 (a learning rate, a speed, a resolution)."""
    value = finite_float(text)
    if not value > 0:
        raise argparse.ArgumentTypeError(f"must be a number > 0, got {text!r}")
    return value


def non_negative_float(text: str) -> float:
    """A finite number >= 0 (minutes, a weight, a scale where 0 switches off)."""
    value = finite_float(text)
    if value < 0:
        raise argparse.ArgumentTypeError(f"must be a number >= 0, got {text!r}")
    return value


probability = float_in(0.0, 1.0)
probability.__doc__ = "A probability or share in [0, 1]."


# -- paths -----------------------------------------------------------------------------------
def existing_file(text: str) -> Path:
    """A path to a file that exists (not a folder)."""
    path = Path(text).expanduser()
    if path.is_dir():
        raise argparse.ArgumentTypeError(f"{text!r} is a folder, expected a file")
    if not path.is_file():
        raise argparse.ArgumentTypeError(f"{text!r}: no such file")
    return path


def existing_folder(text: str) -> Path:
    """A path to a folder that exists."""
    path = Path(text).expanduser()
    if not path.is_dir():
        raise argparse.ArgumentTypeError(f"{text!r}: no such folder")
    return path


def _can_write_in(folder: Path) -> bool:
    """Whether a file can be created in ``folder``: permissions, and a probe file (created and
    removed at once), since permissions say yes to root on read-only or virtual file systems."""
    if not os.access(folder, os.W_OK | os.X_OK):
        return False
    try:
        fd, probe = tempfile.mkstemp(prefix=".rslpf-probe-", dir=folder)
    except OSError:
        return False
    os.close(fd)
    os.unlink(probe)
    return True


def _writable_ancestor(path: Path, text: str) -> None:
    """ArgumentTypeError unless the nearest existing ancestor of ``path`` is a writable folder
    (so that the missing folders can be created in it)."""
    parent = path
    while not parent.exists() and parent.parent != parent:
        parent = parent.parent
    if not parent.is_dir():
        raise argparse.ArgumentTypeError(f"{text!r}: {str(parent)!r} is a file, not a folder")
    if not _can_write_in(parent):
        raise argparse.ArgumentTypeError(f"{text!r}: folder {str(parent)!r} is not writable")


def output_folder(text: str) -> Path:
    """A folder to write into: an existing writable folder, or one that can be created (its
    nearest existing ancestor is a writable folder). Not created here."""
    path = Path(text).expanduser()
    if path.exists() and not path.is_dir():
        raise argparse.ArgumentTypeError(f"{text!r} is an existing file, expected a folder")
    if path.is_dir():
        if not _can_write_in(path):
            raise argparse.ArgumentTypeError(f"{text!r}: folder is not writable")
        return path
    _writable_ancestor(path, text)
    return path


def output_file(text: str) -> Path:
    """A file to write: not a folder, writable if it exists, else in a folder that exists
    writable or can be created."""
    path = Path(text).expanduser()
    if path.is_dir() or text.endswith(("/", os.sep)):
        raise argparse.ArgumentTypeError(f"{text!r} is a folder, expected a file name")
    if path.exists():
        if not os.access(path, os.W_OK):
            raise argparse.ArgumentTypeError(f"{text!r}: file is not writable")
        return path
    _writable_ancestor(path.parent, text)
    return path


# -- devices ---------------------------------------------------------------------------------
def torch_device(text: str) -> str:
    """A torch device string this build and machine have: ``cpu``, ``cuda[:N]`` (with CUDA and
    N below the GPU count), ``mps``; anything else is refused with what is available."""
    import torch

    try:
        device = torch.device(text)
    except (RuntimeError, ValueError, TypeError):
        raise argparse.ArgumentTypeError(f"{text!r} is not a torch device (use cpu, cuda, cuda:N or mps)") from None
    if device.type == "cpu":
        return text
    if device.type == "cuda":
        count = torch.cuda.device_count() if torch.cuda.is_available() else 0
        if count == 0:
            why = "this torch build has no CUDA" if torch.version.cuda is None else "no CUDA GPU is visible"
            raise argparse.ArgumentTypeError(f"{text!r}: {why} (use cpu)")
        if device.index is not None and device.index >= count:
            raise argparse.ArgumentTypeError(f"{text!r}: only {count} CUDA GPU(s), cuda:0 to cuda:{count - 1}")
        return text
    if device.type == "mps" and torch.backends.mps.is_available():
        return text
    raise argparse.ArgumentTypeError(f"{text!r}: not available on this machine (use cpu)")


def weights_file(text: str) -> Path:
    """An ``output_file`` whose name ends in .pt (its provenance goes beside it as <stem>.json)."""
    path = output_file(text)
    if path.suffix.lower() != ".pt":
        raise argparse.ArgumentTypeError(f"{text!r}: weights are written as a .pt file; name it *.pt")
    return path
