"""The process's memory: its resident size and handing free C-heap pages back (Linux, glibc).

Long per-frame loops (``rslpf.run``, ``rslpf.evaluation.perframe``) call a ``HeapTrimmer``
once a frame or batch so that a run's memory stays that of its live data however long the drive.
"""

from __future__ import annotations

import ctypes
import functools
import resource
import sys

__all__ = ["HeapTrimmer", "peak_resident_bytes", "release_free_heap", "resident_bytes"]


@functools.cache
def _malloc_trim():
    if not sys.platform.startswith("linux"):
        return None
    try:
        trim = ctypes.CDLL("libc.so.6").malloc_trim
    except (OSError, AttributeError):  # not glibc
        return None
    trim.argtypes, trim.restype = [ctypes.c_size_t], ctypes.c_int  # int malloc_trim(size_t pad)
    return trim


def release_free_heap() -> bool:
    """Hand the C heap's free pages back to the system (glibc's ``malloc_trim``); False where
    there is no glibc."""
    trim = _malloc_trim()
    if trim is None:
        return False
    trim(0)
    return True


def resident_bytes() -> int | None:
    """This process's resident memory in bytes (Linux; None elsewhere)."""
    try:
        with open("/proc/self/statm") as f:
            return int(f.read().split()[1]) * resource.getpagesize()
    except (OSError, ValueError, IndexError):
        return None


def peak_resident_bytes() -> int:
    """This process's peak resident memory in bytes since it started its program: Linux's
    ``VmHWM``, else ``getrusage``'s ``ru_maxrss``. Not ``ru_maxrss`` on Linux: a process keeps
    across ``exec`` the peak of the one that forked it, so a run started by a large parent (a
    benchmark holding other networks) would report the parent's memory as its own."""
    try:
        with open("/proc/self/status") as f:
            for line in f:
                if line.startswith("VmHWM:"):
                    return int(line.split()[1]) * 1024
    except (OSError, ValueError, IndexError):
        pass
    peak = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
    return int(peak) if sys.platform == "darwin" else int(peak) * 1024  # bytes on macOS, KiB elsewhere


class HeapTrimmer:
    """Call once a frame: hands the C heap's free pages back (``release_free_heap``) when the
    resident memory has grown by ``headroom_mb`` since the last hand-back. Over a long drive the
    network's and the simulator's multi-megabyte temporaries, allocated and freed by several
    threads, can leave free pages in glibc's arenas that it keeps: a robotcar_01 run grew by up to
    8 MB a frame (1.3 GB at frame 700, 479 MB once trimmed), none of it live. Only past the
    headroom, and at most once every ``min_calls`` calls: a frame whose working set alone exceeds
    the headroom would otherwise fault its pages in again and be trimmed almost every frame (467
    trims in the 739 frames of a worlds-suite drive, urban:421:1200)."""

    def __init__(self, headroom_mb: float = 256.0, min_calls: int = 50) -> None:
        self.headroom = headroom_mb * 1e6
        self.min_calls = int(min_calls)
        self.floor: int | None = None
        self.trims = 0
        self.calls = 0
        #: (``at`` of the call, else its count; resident MB before; after) of each hand-back
        self.history: list[tuple[int, float, float]] = []
        self._since = self.min_calls  # calls since the last hand-back

    def __call__(self, at: int | None = None) -> bool:
        """Hand the heap back if it is time; ``at`` (e.g. the frame) labels the hand-back in
        ``history``. True when it did."""
        self._since += 1
        self.calls += 1
        rss = resident_bytes()
        if rss is None:
            return False
        if self.floor is None or rss < self.floor:
            self.floor = rss
        if self._since < self.min_calls or rss - self.floor < self.headroom or not release_free_heap():
            return False
        self.trims += 1
        self._since = 0
        self.floor = resident_bytes() or rss
        self.history.append((self.calls if at is None else int(at), rss / 1e6, self.floor / 1e6))
        return True
