"""What every rslpf command line shares: bad input ends in one line on stderr and exit status 2."""

from __future__ import annotations

import functools
import sys
from collections.abc import Callable
from typing import ParamSpec

from .errors import RslpfError

__all__ = ["cli_main"]

P = ParamSpec("P")


def cli_main(main: Callable[P, int]) -> Callable[P, int]:
    """Decorate a ``main(argv) -> int`` entry point: an ``RslpfError`` (bad input: a missing or
    malformed file, a wrong shape, an inconsistent config) prints ``error: <message>`` on
    stderr and returns 2, without a traceback. Any other exception is a bug and propagates."""

    @functools.wraps(main)
    def wrapper(*args: P.args, **kwargs: P.kwargs) -> int:
        try:
            return main(*args, **kwargs)
        except RslpfError as exc:
            print(f"error: {exc}", file=sys.stderr)
            return 2

    return wrapper
