"""rslpf.data.prefetch.ScanPrefetcher: scans made ahead in a thread, served in order, errors
raised for their own frame, and the drive never called from two threads at once."""

from __future__ import annotations

import threading
import time

import pytest

from rslpf.data.prefetch import ScanPrefetcher


class CountingDrive:
    """A drive whose scan(i) is the tuple (i, thread name) and fails for the frames in ``bad``;
    it records whether two calls ever overlapped."""

    def __init__(self, bad: tuple[int, ...] = (), seconds: float = 0.0) -> None:
        self.bad, self.seconds = set(bad), seconds
        self.calls: list[int] = []
        self.busy = threading.Lock()
        self.overlapped = False

    def scan(self, i: int):
        if not self.busy.acquire(blocking=False):
            self.overlapped = True
            self.busy.acquire()
        try:
            time.sleep(self.seconds)
            self.calls.append(i)
            if i in self.bad:
                raise ValueError(f"frame {i} is broken")
            return (i, threading.current_thread().name)
        finally:
            self.busy.release()


class TestScanPrefetcher:
    def test_in_order_frames_come_from_the_thread(self) -> None:
        drive = CountingDrive()
        with ScanPrefetcher(drive, range(6), depth=2) as pre:
            got = [pre.scan(i) for i in range(6)]
        assert [g[0] for g in got] == list(range(6))
        assert {g[1] for g in got} == {"rslpf-scan-prefetch"}
        assert drive.calls == list(range(6)) and pre.seconds_making >= 0.0

    def test_passed_over_frames_are_dropped_and_out_of_order_ones_made_directly(self) -> None:
        drive = CountingDrive(seconds=0.002)
        with ScanPrefetcher(drive, range(10)) as pre:
            assert pre.scan(0)[0] == 0
            assert pre.scan(3)[0] == 3  # 1 and 2 were made and dropped
            assert pre.scan(1) == (1, threading.current_thread().name)  # behind the order: made here
            assert pre.scan(4)[0] == 4
            assert pre.scan(42) == (42, threading.current_thread().name)  # not in the order at all
        assert not drive.overlapped

    def test_an_error_is_raised_for_its_own_frame_only(self) -> None:
        drive = CountingDrive(bad=(2,))
        with ScanPrefetcher(drive, range(5)) as pre:
            assert pre.scan(0)[0] == 0 and pre.scan(1)[0] == 1
            with pytest.raises(ValueError, match="frame 2 is broken"):
                pre.scan(2)
            assert pre.scan(3)[0] == 3

    @pytest.mark.filterwarnings("ignore::pytest.PytestUnhandledThreadExceptionWarning")  # the death is the test
    def test_a_thread_that_dies_leaves_the_frames_to_the_consumer(self) -> None:
        class DiesInTheThread(CountingDrive):
            def scan(self, i: int):
                if threading.current_thread().name == "rslpf-scan-prefetch":
                    raise SystemExit  # not an Exception: the thread ends without handing anything over
                return super().scan(i)

        with ScanPrefetcher(DiesInTheThread(), range(3)) as pre:
            assert [pre.scan(i)[0] for i in range(3)] == [0, 1, 2]

    def test_closing_early_stops_the_thread(self) -> None:
        drive = CountingDrive(seconds=0.001)
        pre = ScanPrefetcher(drive, range(10_000), depth=1)
        with pre:
            pre.scan(0)
        assert pre._thread is None and len(drive.calls) < 100

    def test_time_is_counted_where_it_is_spent_and_a_prefetcher_runs_once(self) -> None:
        drive = CountingDrive(seconds=0.002)
        pre = ScanPrefetcher(drive, range(4))
        with pre:
            pre.scan(0)
            pre.scan(99)  # not in the order: made in this thread
        assert pre.seconds_making > 0 and pre.seconds_direct >= 0.002 and pre.seconds_waiting >= 0
        with pytest.raises(RuntimeError, match="once"):
            pre.__enter__()

    def test_depth_and_use_outside_the_block_are_checked(self) -> None:
        with pytest.raises(ValueError, match="depth"):
            ScanPrefetcher(CountingDrive(), range(3), depth=0)
        with pytest.raises(RuntimeError, match="with"):
            ScanPrefetcher(CountingDrive(), range(3)).scan(0)
