"""What every rslpf command line shares: logging set up once, bad input ends in one line on
stderr and exit status 2, Ctrl-C in one line and exit status 130."""

from __future__ import annotations

import functools
import logging
import os
import sys
from collections.abc import Callable
from typing import ParamSpec

from .errors import RslpfError

__all__ = ["cli_main", "configure_logging"]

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
