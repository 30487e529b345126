"""The fixed-rate schedule: absolute deadlines, missed ticks skipped and counted (never burst), the
localizer on its own grid; with stub stages so only the loop is under test."""
from __future__ import annotations

from types import SimpleNamespace

import numpy as np

from firmware_io.clock import ManualClock
from hrc_localizer.runtime.localizer_process import InlineLocalizer
from hrc_localizer.runtime.loop import CellLoop
from hrc_localizer.runtime.params import RuntimeParams
from hrc_localizer.runtime.timing import SimulatedPacer


class StallingPacer(SimulatedPacer):
    """Simulated pacing, except that waking for deadline `stall_at_ns` takes `stall_ns` longer."""

    def __init__(self, clock, stall_at_ns: int, stall_ns: int) -> None:
        super().__init__(clock)
        self.stall_at_ns, self.stall_ns = stall_at_ns, stall_ns
        self.realtime = True  # records lateness like the realtime pacer

    def wait_until(self, deadline_ns: int) -> None:
        super().wait_until(deadline_ns)
        if deadline_ns == self.stall_at_ns:
            self.clock.advance_ns(self.stall_ns)


class Stubs:
    def __init__(self):
        self.monitor_t, self.localizer_t = [], []
        js = SimpleNamespace(t_ns=0, q_rad=np.zeros(7), dq_radps=np.zeros(7), ddq_radps2=np.zeros(7))
        stub = self
        self.robot = SimpleNamespace(read_state=lambda: js, command=lambda cmd: None)

        class Mon:
            decision = SimpleNamespace(scale=1.0, reason="clear")
            separation = SimpleNamespace(distance_m=1.0, protective_distance_m=0.5, z_d_m=0.1, normal=np.zeros(3))
            stop_sim = None
            monitor = SimpleNamespace(params=SimpleNamespace(z_d_along="normal"))

            def tick(self, t, js, hand):
                stub.monitor_t.append(t)
                return SimpleNamespace(t_ns=t)

        class Loc:
            hand = SimpleNamespace(status="ok")
            estimate = SimpleNamespace(p_m=np.zeros(3), cov_m2=np.eye(3))
            statuses = ()

            def source_status(self, t, st):
                pass

            def capture(self, t, cap):
                pass

            def tick(self, t):
                stub.localizer_t.append(t)

        self.mon, self.loc = Mon(), Loc()
        self.devices = SimpleNamespace(poll=lambda now: ([], []), poll_truth=lambda now: [])
        self.recorder = SimpleNamespace(tick=lambda t: None, write=lambda *a: None)


def _loop(pacer, clock, stubs, duration_ns):
    localizer = InlineLocalizer(stubs.devices, lambda emit: stubs.loc)
    return CellLoop(clock=clock, pacer=pacer, localizer=localizer, monitor=stubs.mon,
                    robot=stubs.robot, recorder=stubs.recorder, params=RuntimeParams(), duration_ns=duration_ns)


def test_on_time_schedule():
    clock, st = ManualClock(0), Stubs()
    tr = _loop(SimulatedPacer(clock), clock, st, 200_000_000).run()
    assert st.monitor_t == [k * 1_000_000 for k in range(200)]
    assert st.localizer_t == [5_000_000 + k * 50_000_000 for k in range(4)]  # 5 ms phase after the epoch
    assert tr.misses == {"monitor": 0, "localizer": 0}


def test_a_stall_skips_and_counts_ticks_without_bursting():
    clock, st = ManualClock(0), Stubs()
    pacer = StallingPacer(clock, stall_at_ns=10_000_000, stall_ns=3_500_000)  # wakes 3.5 ms late at 10 ms
    tr = _loop(pacer, clock, st, 100_000_000).run()
    assert tr.misses["monitor"] == 3
    # ticks 10, 11, 12 ms were skipped; tick 13 ms ran (0.5 ms late) and the grid continued
    assert 10_000_000 not in st.monitor_t and 13_000_000 in st.monitor_t
    assert len(st.monitor_t) == 100 - 3
    assert all(b - a == 1_000_000 for a, b in zip(st.monitor_t[11:], st.monitor_t[12:]))
    assert max(tr.lateness_ns) == 500_000


def test_a_long_stall_counts_missed_localizer_ticks():
    clock, st = ManualClock(0), Stubs()
    pacer = StallingPacer(clock, stall_at_ns=20_000_000, stall_ns=120_000_000)  # 120 ms stall
    tr = _loop(pacer, clock, st, 300_000_000).run()
    assert tr.misses["monitor"] == 120
    # localizer deadlines at 55 and 105 ms passed inside the stall: one of them ran late, one was missed
    assert tr.misses["localizer"] == 1
    assert st.localizer_t[:2] == [5_000_000, 140_000_000]
