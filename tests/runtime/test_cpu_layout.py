"""Where a recorded run's processes run: the loop on a CPU of its own, the localizer and the writer on the
others (`timing.pin_loop_cpu`), the calling process given its CPUs back afterwards; a writer the loop
waits for (simulated runs) yields the CPU at nice 19, one that may drop (realtime) keeps nice 10."""
from __future__ import annotations

import os
import subprocess
import sys
import time
from pathlib import Path

import pytest

from hrc_localizer.runtime import mcap_writer as W
from hrc_localizer.runtime.recording import Recorder
from hrc_localizer.runtime.timing import pin_loop_cpu, unpin

linux = pytest.mark.skipif(not hasattr(os, "sched_getaffinity"), reason="CPU affinity is Linux-only")
two_cpus = pytest.mark.skipif(not hasattr(os, "sched_getaffinity") or len(os.sched_getaffinity(0)) < 2,
                              reason="needs two CPUs or more to pin the loop apart from its helpers")


@two_cpus
def test_the_loop_gets_a_cpu_of_its_own_and_its_cpus_back():
    before = os.sched_getaffinity(0)
    helper = subprocess.Popen([sys.executable, "-c", "import time; time.sleep(30)"])
    try:
        pinned = pin_loop_cpu((helper.pid,))
        try:
            assert pinned is not None
            assert os.sched_getaffinity(0) == {pinned["loop"]}
            assert os.sched_getaffinity(helper.pid) == set(pinned["helpers"])
            assert pinned["loop"] not in pinned["helpers"] and set(pinned["before"]) == before
        finally:
            unpin(pinned)
        assert os.sched_getaffinity(0) == before
    finally:
        helper.kill()
        helper.wait()


@linux
def test_one_cpu_is_left_alone():
    before = os.sched_getaffinity(0)
    os.sched_setaffinity(0, {min(before)})
    try:
        assert pin_loop_cpu(()) is None
        assert os.sched_getaffinity(0) == {min(before)}
    finally:
        os.sched_setaffinity(0, before)


@pytest.mark.skipif(not hasattr(os, "getpriority"), reason="process priorities are POSIX")
@pytest.mark.parametrize("drop_when_full, niceness", [(False, W.YIELDING_NICENESS), (True, W.NICENESS)])
def test_the_writer_yields_as_much_as_its_recording_allows(tmp_path: Path, drop_when_full, niceness):
    own = os.getpriority(os.PRIO_PROCESS, 0)
    with Recorder(tmp_path / "r.mcap", {"session": {"host": "a"}}, drop_when_full=drop_when_full) as rec:
        deadline = time.monotonic() + 10.0  # the writer sets its niceness first thing once it has started
        while (writer := os.getpriority(os.PRIO_PROCESS, rec.pid)) == own and time.monotonic() < deadline:
            time.sleep(0.01)
        assert writer == min(own + niceness, 19)
