"""The simulated robot port keeps the arm on the loop's clock when deadlines are missed, without the
finite-difference limit violations a naive jump would cause (robot_bridge's SimulatedPanda checks them),
and a command the Panda does refuse ends the run with the robot's fault instead of a frozen arm."""
from __future__ import annotations

import numpy as np
import pytest

import hrc_localizer.runtime.timing as timing
from hrc_localizer.runtime.session import RunOptions, run


def _stalling_pacer(monkeypatch, stalls: dict[int, int]) -> None:
    """The simulated pacer wakes `stalls[deadline]` ns late at those deadlines (a realtime stall)."""
    orig = timing.SimulatedPacer.wait_until

    def stalling(self, deadline_ns):
        orig(self, deadline_ns)
        if deadline_ns in stalls:
            self.clock.advance_ns(stalls[deadline_ns])

    monkeypatch.setattr(timing.SimulatedPacer, "wait_until", stalling)
    monkeypatch.setattr(timing.SimulatedPacer, "lands_on_deadlines", False)


# the stalls must land on an arm that moves: wls's calibrated Z_d (~2.8 m) keeps it stopped with the task1
# worker present (docs/benchmark.md, near-field), so these runs use the estimator's own covariance
UNCALIBRATED = "none"


def test_missed_deadlines_neither_fault_the_robot_nor_burst(monkeypatch, tmp_path):
    _stalling_pacer(monkeypatch, {2_000_000_000: 2_500_000, 2_500_000_000: 1_200_000, 3_100_000_000: 5_500_000})
    summary, _ = run(RunOptions(scenario="task1", duration_s=4, out=str(tmp_path / "r.mcap"), plot=False,
                                method="wls", uncertainty=UNCALIBRATED), note=lambda *_: None)
    assert summary["deadline_misses_by_loop"]["monitor"] == 2 + 1 + 5
    assert summary["robot_faults"] == 0
    assert summary["moving_fraction"] > 0.3  # the arm really moved through the stalls


def test_long_stalls_while_the_arm_moves_or_stops_neither_fault_nor_freeze_it(monkeypatch, tmp_path):
    # 27 ms at 2.0 s is the stall that froze the Panda for the rest of the run (9995 refused commands:
    # the monitor read the pre-stall state as stale and stopped, and the quintic bridge onto that stop
    # overshot the acceleration limit); the others land mid-motion, inside a stop and across a whole stop
    stalls = {2_000_000_000: 27_000_000, 3_300_000_000: 27_000_000, 3_330_000_000: 9_000_000,
              5_000_000_000: 400_000_000, 6_500_000_000: 61_000_000}
    _stalling_pacer(monkeypatch, stalls)
    traces = []
    summary, _ = run(RunOptions(scenario="task1", duration_s=9, out=str(tmp_path / "r.mcap"), plot=False,
                                method="wls", uncertainty=UNCALIBRATED), note=lambda *_: None, trace_out=traces)
    tr = traces[0]
    assert summary["robot_faults"] == 0
    t = np.array(tr.t_ns)
    speed = np.array([np.abs(dq).max() for dq in tr.dq])
    for at, length in stalls.items():
        after = np.searchsorted(t, at + length)
        assert t[after] - t[after - 1] > 1_000_000  # the stall really skipped ticks
        # the first state after it is as old as the stall: never read as a clear, current arm
        if length > 5_000_000:
            assert tr.reason[after] == "robot_state_stale" and tr.scale[after] == 0.0
        # and the arm is not frozen: it moves again within 1.5 s
        later = (t > at + length) & (t < at + length + 1_500_000_000)
        assert speed[later].max() > 0.05, f"the arm did not move again after the stall at {at / 1e9} s"


def test_a_refused_command_stops_the_run_before_the_frozen_arm_is_monitored(tmp_path):
    from types import SimpleNamespace

    from firmware_io.clock import ManualClock
    from hrc_localizer.runtime.localizer_process import InlineLocalizer
    from hrc_localizer.runtime.loop import CellLoop
    from hrc_localizer.runtime.params import RuntimeParams
    from hrc_localizer.runtime.robot import SimRobotPort
    from hrc_localizer.runtime.timing import SimulatedPacer
    from robot_bridge.errors import RobotFault
    from robot_bridge.panda_model import load_panda
    from robot_bridge.records import JointCommand

    panda = load_panda()
    clock = ManualClock(0)
    robot = SimRobotPort(panda, panda.q_ready, clock)
    jump_at = 30_000_000
    ticked = []

    class JumpingMonitor:  # commands a 0.2 rad jump of joint 1 at jump_at
        decision = SimpleNamespace(scale=1.0, reason="clear")
        separation = SimpleNamespace(distance_m=1.0, protective_distance_m=0.5, z_d_m=0.1, normal=np.zeros(3))
        stop_sim = None
        monitor = SimpleNamespace(params=SimpleNamespace(z_d_along="normal"))

        def tick(self, t, js, hand):
            ticked.append((t, js))
            q = np.array(js.q_rad) + (np.r_[0.2, np.zeros(6)] if t == jump_at else 0.0)
            return JointCommand(t, q, np.zeros(7), np.zeros(7), "play")

    loc = SimpleNamespace(hand=SimpleNamespace(status="ok"),
                          estimate=SimpleNamespace(p_m=np.zeros(3), cov_m2=np.eye(3)), statuses=(),
                          source_status=lambda t, st: None, capture=lambda t, cap: None, tick=lambda t: None)
    devices = SimpleNamespace(poll=lambda now: ([], []), poll_truth=lambda now: [])
    nothing = SimpleNamespace(tick=lambda t: None, write=lambda *a: None)
    loop = CellLoop(clock=clock, pacer=SimulatedPacer(clock), localizer=InlineLocalizer(devices, lambda emit: loc),
                    monitor=JumpingMonitor(), robot=robot, recorder=nothing, params=RuntimeParams(),
                    duration_ns=200_000_000)
    with pytest.raises(RobotFault, match="refused a command and stopped.*joint 1 jerk") as err:
        loop.run()
    assert err.value.errors == ("joint_motion_generator_acceleration_discontinuity",)  # libfranka's name
    assert robot.faults and len(robot.faults) == 1
    # the tick that sent the jump was the last one the monitor ran: it never saw the frozen arm as clear
    assert ticked[-1][0] == jump_at and loop.trace.t_ns[-1] == jump_at
