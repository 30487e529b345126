"""The whole 1 kHz loop against the simulated Panda: monitor -> player -> port."""

import numpy as np
import pytest

from robot_bridge.errors import RobotBridgeError
from robot_bridge.monitor import MonitorParams, SafetyMonitor
from robot_bridge.panda_model import load_panda
from robot_bridge.port import RobotPort, SimulatedPanda
from robot_bridge.records import HandObservation, JointCommand
from robot_bridge.trajectory import TrajectoryPlayer

PANDA = load_panda()
MS = 1_000_000
WAYPOINTS = [PANDA.q_ready, PANDA.q_ready + np.array([1.2, 0.3, -0.5, 0.5, 0.8, 0.4, 1.0]), PANDA.q_ready]


def loop(hand_at, n_ticks, params=MonitorParams(resume_hold_ns=50 * MS)):
    robot = SimulatedPanda(PANDA, WAYPOINTS[0])
    assert isinstance(robot, RobotPort)
    monitor, player = SafetyMonitor(PANDA, params=params), TrajectoryPlayer(PANDA, WAYPOINTS)
    log = []
    for _ in range(n_ticks):
        js = robot.read_state()
        decision, sep = monitor.tick(js.t_ns, hand_at(js.t_ns), js, player.nominal_velocity_radps())
        cmd = player.step(js.t_ns, decision)
        robot.command(cmd)
        log.append((js, decision, sep, cmd))
    return robot, log


def test_hand_that_stops_being_observed_stops_the_arm_within_the_budget():
    # The hand is seen far away until 1.0 s, then never again (the last observation is simply repeated).
    last_seen_ns = 1000 * MS
    obs = HandObservation(0, [2.5, 0.0, 0.5], np.eye(3) * 0.03**2)

    def hand_at(t):
        return HandObservation(min(t, last_seen_ns), obs.p_m, obs.cov_m2)

    robot, log = loop(hand_at, 1700)
    budget = MonitorParams().hand_age_budget_ns
    assert robot.faults == []  # the strict simulated Panda saw no limit violation
    moving = [js for js, d, *_ in log if js.t_ns < last_seen_ns and np.any(js.dq_radps != 0)]
    assert moving, "the arm should move while the hand is tracked"
    after = [(js, d) for js, d, *_ in log if js.t_ns > last_seen_ns + budget]
    assert all(d.scale == 0.0 and d.reason == "hand_stale" for _, d in after)
    # zero velocity within the budget plus FACTS' worst-case jerk-limited stop (0.292 s from full speed)
    at_rest = [js for js, _ in after if js.t_ns > last_seen_ns + budget + 300 * MS]
    assert at_rest and all(np.all(js.dq_radps == 0.0) for js in at_rest)


def test_an_approaching_hand_slows_then_stops_the_arm_without_violation_or_limit_fault():
    def hand_at(t):  # walks in at 0.5 m/s from 3 m toward the robot, then stays at 0.5 m
        x = max(3.0 - 0.5 * t * 1e-9, 0.5)
        return HandObservation(t, [x, 0.0, 0.5], np.eye(3) * 0.03**2)

    robot, log = loop(hand_at, 6000)
    assert robot.faults == []
    reasons = {d.reason for _, d, *_ in log}
    assert "ssm_speed_limit" in reasons or "separation_violated" in reasons
    assert all(0.0 <= d.scale <= 1.0 for _, d, *_ in log)
    final = log[-1][0]
    assert np.all(final.dq_radps == 0.0)  # hand at 0.5 m: the arm is at rest


def test_simulated_panda_refuses_a_jump():
    robot = SimulatedPanda(PANDA)
    q = PANDA.q_ready + np.r_[0.01, np.zeros(6)]
    with pytest.raises(RobotBridgeError, match="velocity|acceleration|jerk"):
        robot.command(JointCommand(0, q, np.zeros(7), np.zeros(7)))
