"""Reading (or simulating) a drive's scans in a background thread, ahead of their use.

``rslpf.run`` measures frame i while frame i + 1's scan is simulated: the simulator's numpy and
OpenCV work and torch's kernels release the GIL, so on two cores the loop takes about the longer
of the two stages instead of their sum. Calls of ``drive.scan`` are serialised by one lock (a
simulated drive's radar keeps a lazily rasterised window, which is not thread-safe): the
prefetching thread makes the frames in order, the consumer only a frame asked for out of order.
"""

from __future__ import annotations

import queue
import threading
import time
from collections.abc import Iterable
from types import TracebackType

from ..radar.scan import RadarScan
from .drive import Drive

__all__ = ["ScanPrefetcher"]

_DONE = object()


class ScanPrefetcher:
    """Makes ``drive.scan(i)`` for ``frames`` (in that order) in a background thread, at most
    ``depth`` scans ahead of the consumer. Use once, as a context manager; ``scan(i)`` returns
    frame i's scan (an exception the drive raised for it is raised there). Frames asked for in
    order are served from the queue (frames passed over are dropped); any other frame is made
    directly, in the consumer's thread.

    ``seconds_making``: the background thread's time making scans; ``seconds_direct``: the
    consumer's time making the frames it asked for out of order; ``seconds_waiting``: the
    consumer's time blocked on the queue."""

    def __init__(self, drive: Drive, frames: Iterable[int], depth: int = 2) -> None:
        if depth < 1:
            raise ValueError(f"ScanPrefetcher: depth must be >= 1, got {depth}")
        self.drive = drive
        self._frames = [int(i) for i in frames]
        self._queue: queue.Queue = queue.Queue(maxsize=depth)
        self._lock = threading.Lock()
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None
        self._started = False
        self._last = -1  # index into _frames of the last item taken from the queue
        self._exhausted = False
        self.seconds_making = 0.0
        self.seconds_direct = 0.0
        self.seconds_waiting = 0.0

    def __enter__(self) -> ScanPrefetcher:
        if self._started:
            raise RuntimeError("ScanPrefetcher: a prefetcher runs once; make a new one")
        self._started = True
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
            self._drain(timeout=0.05)
        self._drain()  # a put that was under way when the thread stopped
        self._thread = None

    def _drain(self, timeout: float = 0.0) -> None:
        """Drop what is queued (waiting up to ``timeout`` s for each next item)."""
        try:
            while True:
                if timeout > 0:
                    self._queue.get(timeout=timeout)
                else:
                    self._queue.get_nowait()
        except queue.Empty:
            pass

    def _make(self, i: int, in_thread: bool) -> RadarScan:
        with self._lock:
            t0 = time.perf_counter()
            try:
                return self.drive.scan(i)
            finally:
                if in_thread:
                    self.seconds_making += time.perf_counter() - t0
                else:
                    self.seconds_direct += time.perf_counter() - t0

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
                item = (k, self._make(i, in_thread=True), None)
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

    def _next_item(self):
        """The queue's next item; _DONE once the thread has ended and the queue is empty."""
        while True:
            try:
                return self._queue.get(timeout=0.5)
            except queue.Empty:
                if self._thread.is_alive():
                    continue
                try:  # the thread may have queued its last items just before it ended
                    return self._queue.get_nowait()
                except queue.Empty:
                    return _DONE  # it ended without a word (it cannot, short of the interpreter's exit)

    def scan(self, i: int) -> RadarScan:
        """Frame i's scan: from the queue when it is the next (or a later) frame of the order,
        else made directly."""
        if self._thread is None:
            raise RuntimeError("ScanPrefetcher.scan outside its `with` block")
        target = None if self._exhausted else self._position(i)
        while target is not None:
            t0 = time.perf_counter()
            item = self._next_item()
            self.seconds_waiting += time.perf_counter() - t0
            if item is _DONE:
                self._exhausted = True
                break
            k, scan, exc = item
            self._last = k
            if k == target:
                if exc is not None:
                    raise exc
                return scan
        return self._make(i, in_thread=False)
