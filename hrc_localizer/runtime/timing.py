"""Pacing of the fixed-rate loop: how the loop waits for its next absolute deadline.

The loop never sleeps directly; it calls `pacer.wait_until(deadline_ns)` on the injected clock:

* `SimulatedPacer(ManualClock)`: moves the manual clock to the deadline (no waiting): simulated runs go
  as fast as the CPU allows and every tick happens exactly on its deadline;
* `RealtimePacer(clock)`: sleeps until `spin_ns` before the deadline, then spins on the clock (docs/facts.md, Fixed-rate loops in CPython:
  with timer slack 1 ns and `gc.freeze()` this gave 0.04 % missed 1 kHz deadlines on this machine kind).

`LoopClock` shifts a clock so that loop time starts at 0 at the start of the run (recordings and
simulated devices share this origin). `realtime_setup()` applies the process tweaks of realtime mode.
`Stopwatch` times work (campaigns, benchmarks) where no run reads it.
"""
from __future__ import annotations

import ctypes
import gc
import os
import time

PR_SET_TIMERSLACK = 29


class Stopwatch:
    """Wall and CPU seconds since it was made (`time.perf_counter`, `time.process_time`): how long work took,
    for throughput figures only (never an input of a run)."""

    def __init__(self) -> None:
        self._wall0, self._cpu0 = time.perf_counter(), time.process_time()

    @property
    def wall_s(self) -> float:
        return time.perf_counter() - self._wall0

    @property
    def cpu_s(self) -> float:
        """CPU time of this process (its other users' load does not count)."""
        return time.process_time() - self._cpu0


class LoopClock:
    """`base.now_ns() - origin`: loop time in ns from the start of the run."""

    def __init__(self, base, origin_ns: int | None = None) -> None:
        self.base = base
        self.origin_ns = base.now_ns() if origin_ns is None else int(origin_ns)

    def now_ns(self) -> int:
        return self.base.now_ns() - self.origin_ns


class SimulatedPacer:
    """Simulated time: the manual clock jumps to each deadline. `lands_on_deadlines`: every tick runs at
    exactly its deadline (the loop's schedule is known in advance; a test that makes it stall says False)."""

    realtime = False
    lands_on_deadlines = True
    paced_by_robot = False

    def __init__(self, clock) -> None:
        self.clock = clock

    def wait_until(self, deadline_ns: int) -> None:
        if deadline_ns > self.clock.now_ns():
            self.clock.set_ns(deadline_ns)


class RealtimePacer:
    """Sleep-then-spin to an absolute deadline on `clock` (ns)."""

    realtime = True
    lands_on_deadlines = False
    paced_by_robot = False

    def __init__(self, clock, spin_ns: int = 250_000) -> None:
        self.clock = clock
        self.spin_ns = int(spin_ns)

    def wait_until(self, deadline_ns: int) -> None:
        now = self.clock.now_ns
        rest = deadline_ns - now() - self.spin_ns
        if rest > 0:
            time.sleep(rest * 1e-9)
        while now() < deadline_ns:
            pass


class RobotPacer:
    """A real robot's own 1 kHz cycle paces the loop: `wait_until` blocks until the robot's next state
    (`port.read_state()`, e.g. `robot_bridge.franka_port.FrankaPort`), which the loop's robot port then hands
    out (`runtime.robot.PacedRobot`). Each state is one tick of the robot's grid: the loop's deadline is the
    robot's time, and the cycles the robot reports missed (`port.missed_packets`) advance it and count as
    missed deadlines. `now_ns()` is the robot time of the current packet: the port stamps states with it."""

    realtime = True
    lands_on_deadlines = False
    paced_by_robot = True

    def __init__(self, port) -> None:
        self.port = port
        self.state = None
        self.robot_time_ns = 0
        self.missed = 0  # cycles the robot reported missed before the last packet

    def now_ns(self) -> int:
        return self.robot_time_ns

    def wait_until(self, deadline_ns: int) -> None:
        self.robot_time_ns = deadline_ns
        before = self.port.missed_packets
        self.state = self.port.read_state()
        self.missed = self.port.missed_packets - before


LOOP_RT_PRIORITY = 50  # SCHED_FIFO priority of the loop thread in --realtime runs (1..99)


def pin_loop_cpu(helper_pids: tuple[int, ...] = ()) -> dict | None:
    """With two CPUs or more, the calling process (the loop) on a CPU of its own (the last one) and the
    helper processes (localizer, writer) on the others, so that they never preempt one another: what was
    applied ({"loop", "helpers", "before"}), None when nothing was (one CPU, not Linux, not allowed).
    `unpin` undoes it for the calling process.

    Measured (60 s task2 demo, 2 vCPUs): unpinned, the 20 Hz tick's p99 was 3.3-4.3 ms at a 1.2 ms median
    (3 runs), almost all of it waiting for the CPU (the tick's CPU time: p99 1.5 ms); pinned, with the
    simulated run's writer at `mcap_writer.YIELDING_NICENESS`, 1.5-2.9 ms (9 runs)."""
    try:
        cpus = sorted(os.sched_getaffinity(0))
        if len(cpus) < 2:
            return None
        loop_cpu, others = cpus[-1], set(cpus[:-1])
        for pid in helper_pids:
            os.sched_setaffinity(pid, others)
        os.sched_setaffinity(0, {loop_cpu})
        return {"loop": loop_cpu, "helpers": sorted(others), "before": cpus}
    except (AttributeError, OSError):  # not Linux, or not allowed: run unpinned
        return None


def unpin(pinned: dict | None) -> None:
    """The calling process back on the CPUs it had before `pin_loop_cpu`."""
    if pinned:
        os.sched_setaffinity(0, set(pinned["before"]))


def realtime_setup(helper_pids: tuple[int, ...] = ()) -> dict[str, object]:
    """Timer slack 1 ns (prctl through ctypes, Linux), `gc.freeze()` of everything allocated during
    start-up, SCHED_FIFO for the loop thread where allowed and, with two CPUs or more, the loop on a CPU of
    its own (the last one; the helper processes, localizer and writer, on the others, so they never
    preempt it). Returns what was applied (the run summary's `realtime_setup`)."""
    out: dict[str, object] = {"timerslack_ns": None, "gc_frozen": 0, "cpu_affinity": None}
    try:
        libc = ctypes.CDLL(None, use_errno=True)
        if libc.prctl(PR_SET_TIMERSLACK, ctypes.c_ulong(1), 0, 0, 0) == 0:
            out["timerslack_ns"] = 1
    except (OSError, AttributeError):
        pass
    out["cpu_affinity"] = pin_loop_cpu(helper_pids)
    try:  # a real-time priority where the machine allows it (Linux, root or CAP_SYS_NICE): nothing preempts
        # the loop but the kernel; it sleeps most of each millisecond, and RT throttling guards the rest
        os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(LOOP_RT_PRIORITY))
        out["sched_fifo_priority"] = LOOP_RT_PRIORITY
    except (AttributeError, OSError):
        out["sched_fifo_priority"] = None
    gc.collect()
    gc.freeze()
    out["gc_frozen"] = gc.get_freeze_count()
    return out


def realtime_teardown(setup: dict[str, object]) -> None:
    """Undo what `realtime_setup` changed for the calling process (CPU affinity, scheduling, gc freeze)."""
    unpin(setup.get("cpu_affinity"))
    if setup.get("sched_fifo_priority"):
        os.sched_setscheduler(0, os.SCHED_OTHER, os.sched_param(0))
    gc.unfreeze()
