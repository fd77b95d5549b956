"""rslpf.memory: the resident size and handing free heap pages back."""

from __future__ import annotations

import resource
import sys

import pytest

from rslpf.memory import peak_resident_bytes, resident_bytes


def test_resident_bytes_is_this_process() -> None:
    rss = resident_bytes()
    assert rss is None or 10e6 < rss < 64e9


def test_release_free_heap_uses_glibc_where_there_is_one() -> None:
    import platform
    import sys

    from rslpf.memory import release_free_heap

    glibc = sys.platform.startswith("linux") and platform.libc_ver()[0] == "glibc"
    assert release_free_heap() is glibc


def test_heap_trimmer_trims_only_after_the_headroom(monkeypatch: pytest.MonkeyPatch) -> None:
    import rslpf.memory as memory

    rss = iter([500e6, 600e6, 760e6, 480e6, 700e6])
    monkeypatch.setattr(memory, "resident_bytes", lambda: int(next(rss)))
    calls = []
    monkeypatch.setattr(memory, "release_free_heap", lambda: calls.append(1) or True)
    trim = memory.HeapTrimmer(headroom_mb=256.0)
    # 500 MB: the floor; 600: under 756; 760: trims, and 480 MB after becomes the floor; 700: under 736
    assert [trim(), trim(), trim(), trim()] == [False, False, True, False]
    assert trim.trims == 1 and len(calls) == 1 and trim.floor == 480e6
    assert trim.history == [(3, 760.0, 480.0)] and trim.calls == 4


def test_heap_trimmer_waits_between_hand_backs(monkeypatch: pytest.MonkeyPatch) -> None:
    """A working set larger than the headroom, faulted in again after each hand-back: trimmed
    once every ``min_calls`` calls, not every call."""
    import rslpf.memory as memory

    state = {"rss": 1000e6}

    def release() -> bool:
        state["rss"] = 500e6  # handed back; the next frame faults 500 MB in again
        return True

    def resident() -> int:
        rss = state["rss"]
        state["rss"] = 1000e6
        return int(rss)

    monkeypatch.setattr(memory, "resident_bytes", resident)
    monkeypatch.setattr(memory, "release_free_heap", release)
    trim = memory.HeapTrimmer(headroom_mb=256.0, min_calls=10)
    trim.floor = int(500e6)
    done = [trim() for _ in range(40)]
    assert trim.trims == 4 and [i for i, d in enumerate(done) if d] == [0, 10, 20, 30]


def test_the_evaluation_loop_trims_once_a_batch(monkeypatch: pytest.MonkeyPatch) -> None:
    from types import SimpleNamespace

    import numpy as np

    import rslpf.evaluation.perframe as perframe

    calls = []

    class Counting:
        def __call__(self) -> bool:
            calls.append(1)
            return False

    monkeypatch.setattr(perframe, "HeapTrimmer", Counting)
    monkeypatch.setattr(perframe, "frame_velocity", lambda drive, i: None)
    drive = SimpleNamespace(name="fake", satellite=None, scan=lambda i: i)

    def measure_batch(scans, satellite, priors, vels):
        return [
            SimpleNamespace(pose=p, offset_expectation=np.zeros(2), prior_pose=p, heading=p[2], quality=lambda: 1.0)
            for p in priors
        ]

    sensor = SimpleNamespace(measure_batch=measure_batch)
    frames, priors = np.arange(10), np.zeros((10, 3))
    out = perframe.predict(drive, sensor, frames, priors, batch_size=4, progress=False)
    assert len(calls) == 3 and np.all(out["quality"] == 1.0)  # batches of 4, 4 and 2


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="exec keeps the parent's peak on Linux")
def test_a_child_reports_its_own_peak_not_its_parents() -> None:
    import subprocess

    parent = bytearray(400 * 2**20)  # 400 MB resident in this process when it starts the child
    parent[:: resource.getpagesize()] = b"\1" * len(parent[:: resource.getpagesize()])
    code = "from rslpf.memory import peak_resident_bytes as p; import resource as r; "
    code += "print(p(), r.getrusage(r.RUSAGE_SELF).ru_maxrss * 1024)"
    done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    own, inherited = map(int, done.stdout.split())
    assert inherited > 400 * 2**20 > 4 * own  # ru_maxrss: the parent's; VmHWM: the child's own
    assert peak_resident_bytes() >= resident_bytes() > 400 * 2**20
    del parent
