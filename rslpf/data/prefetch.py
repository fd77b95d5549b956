"""Reading (or simulating) a drive's scans in a background thread, ahead of their use.

``rslpf.run`` measures frame i while frame i + 1's scan is simulated: the simulator's numpy and
OpenCV work and torch's kernels release the GIL, so on two cores the loop takes about the longer
of the two stages instead of their sum. Only the prefetcher's thread calls ``drive.scan`` while it
runs (a simulated drive's radar keeps a lazily rasterised window, which is not thread-safe); a
frame asked for out of order is made under the same lock.
"""

from __future__ import annotations

import queue
import threading
import time
from collections.abc import Iterable
from types import TracebackType

from .drive import Drive

__all__ = ["ScanPrefetcher"]

_DONE = object()


class ScanPrefetcher:
    """Makes ``drive.scan(i)`` for ``frames`` (in that order) in a background thread, at most
    ``depth`` scans ahead of the consumer. Use as a context manager; ``scan(i)`` returns frame i's
    scan (an exception the drive raised for it is raised there). Frames asked for in order are
    served from the queue (frames passed over are dropped); any other frame is made directly.

    ``seconds_making``: the thread's time spent making scans; ``seconds_waiting``: the consumer's
    time blocked in ``scan``."""

    def __init__(self, drive: Drive, frames: Iterable[int], depth: int = 2) -> None:
        if depth < 1:
            raise ValueError(f"ScanPrefetcher: depth must be >= 1, got {depth}")
        self.drive = drive
        self._frames = [int(i) for i in frames]
        self._queue: queue.Queue = queue.Queue(maxsize=depth)
        self._lock = threading.Lock()
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None
        self._last = -1  # index into _frames of the last item taken from the queue
        self._exhausted = False
        self.seconds_making = 0.0
        self.seconds_waiting = 0.0

    def __enter__(self) -> ScanPrefetcher:
        self._thread = threading.Thread(target=self._work, name="rslpf-scan-prefetch", daemon=True)
        self._thread.start()
        return self

    def __exit__(
        self, exc_type: type[BaseException] | None, exc: BaseException | None, tb: TracebackType | None
    ) -> None:
        self.close()

    def close(self) -> None:
        """Stop the thread (after the scan it is making) and drop what it made."""
        self._stop.set()
        while self._thread is not None and self._thread.is_alive():
            try:
                self._queue.get(timeout=0.05)
            except queue.Empty:
                pass
        self._thread = None

    def _make(self, i: int):
        t0 = time.perf_counter()
        try:
            with self._lock:
                return self.drive.scan(i)
        finally:
            self.seconds_making += time.perf_counter() - t0

    def _put(self, item) -> bool:
        while not self._stop.is_set():
            try:
                self._queue.put(item, timeout=0.1)
                return True
            except queue.Full:
                continue
        return False

    def _work(self) -> None:
        for k, i in enumerate(self._frames):
            if self._stop.is_set():
                return
            try:
                item = (k, self._make(i), None)
            except Exception as exc:  # handed to the consumer, raised there for this frame
                item = (k, None, exc)
            if not self._put(item):
                return
        self._put(_DONE)

    def _position(self, i: int) -> int | None:
        """Index of frame i among the frames still to come from the queue, or None."""
        for k in range(self._last + 1, len(self._frames)):
            if self._frames[k] == i:
                return k
        return None

    def scan(self, i: int):
        """Frame i's scan: from the queue when it is the next (or a later) frame of the order,
        else made directly."""
        if self._thread is None:
            raise RuntimeError("ScanPrefetcher.scan outside its `with` block")
        target = None if self._exhausted else self._position(i)
        if target is None:
            return self._make(i)
        t0 = time.perf_counter()
        try:
            while True:
                try:
                    item = self._queue.get(timeout=0.5)
                except queue.Empty:
                    if self._thread.is_alive():
                        continue
                    item = _DONE  # the thread ended without a word (it cannot, short of the interpreter's exit)
                if item is _DONE:
                    self._exhausted = True
                    return self._make(i)
                k, scan, exc = item
                self._last = k
                if k == target:
                    if exc is not None:
                        raise exc
                    return scan
        finally:
            self.seconds_waiting += time.perf_counter() - t0
