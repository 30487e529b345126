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
        decision, sep = monitor.tick(js.t_ns, hand_at(js.t_ns), js, player.outlook())
        cmd = player.step(js.t_ns, decision)
        robot.command(cmd)
        log.append((js, decision, sep, cmd))
    return robot, log, monitor


def test_hand_that_stops_being_observed_stops_the_arm_within_the_budget():
    # The hand is seen far away until 1.0 s, then never again (the last observation is simply repeated).
    last_seen_ns = 1000 * MS
    obs = HandObservation(0, [2.5, 0.0, 0.5], np.eye(3) * 0.03**2)

    def hand_at(t):
        return HandObservation(min(t, last_seen_ns), obs.p_m, obs.cov_m2)

    robot, log, _ = loop(hand_at, 1900)
    limit = SafetyMonitor(PANDA).hand_age_limit_ns  # the age budget plus the reaction time S_p assumes
    assert robot.faults == []  # the strict simulated Panda saw no limit violation
    moving = [js for js, d, *_ in log if js.t_ns < last_seen_ns and np.any(js.dq_radps != 0)]
    assert moving, "the arm should move while the hand is tracked"
    # detected at the age budget: the scale is reduced (stale) at once, and 0 (gone) a reaction time later
    budget = MonitorParams().hand_age_budget_ns
    stale = [d for js, d, *_ in log if last_seen_ns + budget < js.t_ns <= last_seen_ns + limit]
    assert stale and all(0.0 < d.scale <= MonitorParams().stale_scale_cap for d in stale)
    after = [(js, d) for js, d, *_ in log if js.t_ns > last_seen_ns + limit]
    assert all(d.scale == 0.0 and d.reason == "hand_timeout" for _, d in after)
    # zero velocity within the limit plus the worst-case jerk-limited stop (0.292 s from full speed)
    at_rest = [js for js, _ in after if js.t_ns > last_seen_ns + limit + 300 * MS]
    assert at_rest and all(np.all(js.dq_radps == 0.0) for js in at_rest)


def test_an_approaching_hand_slows_then_stops_the_arm_without_violation_or_limit_fault():
    def hand_at(t):  # walks in at 0.5 m/s from 3 m toward the robot, then stays at 0.5 m
        x = max(3.0 - 0.5 * t * 1e-9, 0.5)
        return HandObservation(t, [x, 0.0, 0.5], np.eye(3) * 0.03**2)

    robot, log, _ = loop(hand_at, 6000)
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


def twenty_hz(x_m, lost_epochs_ms):
    """A hand still at (x_m, 0, 0.5), observed as the runtime does: a localiser tick 5 ms after each 20 Hz
    epoch, its age counted from the newest UWB range; the frames of ``lost_epochs_ms`` never arrive."""
    state = {"obs": None, "last_ms": 0}

    def hand_at(t):
        k = t // MS
        if k % 50 == 5 or state["obs"] is None:
            epoch = k - k % 50
            if epoch not in lost_epochs_ms:
                state["last_ms"] = epoch
            state["obs"] = HandObservation(t, [x_m, 0.0, 0.5], np.eye(3) * 0.05**2, t - state["last_ms"] * MS)
        return state["obs"]

    return hand_at


LOST = {1500, 1550}  # two frames in a row: the age reaches 154 ms, past the 150 ms budget


@pytest.mark.parametrize("x_m", [1.7, 2.0])
def test_two_lost_uwb_frames_slow_the_arm_and_do_not_stop_it(x_m):
    # S_p with Z_d grown by v_h * age (0.3 m at 150 ms) still permits motion at both distances
    robot, log, monitor = loop(twenty_hz(x_m, LOST), 3000, MonitorParams())
    assert robot.faults == [] and monitor.stops == []
    gap = [(d, sep) for js, d, sep, _ in log if 1500 * MS <= js.t_ns < 1700 * MS]
    assert max(sep.input_age_ms for _, sep in gap) > MonitorParams().hand_age_budget_ns / MS  # it was stale
    assert all(d.scale > 0.0 for d, _ in gap)
    before = log[1490][1].scale
    assert min(d.scale for d, _ in gap) < before  # slowed: by the stale cap or by the grown Z_d
    if x_m == 2.0:
        assert "hand_stale" in {d.reason for d, _ in gap}


@pytest.mark.parametrize("x_m, horizon_ms, stops", [(1.7, 0, ["ssm_stop"]), (1.7, 75, []),
                                                   (1.6, 75, ["ssm_stop"]), (1.6, 150, [])])
def test_the_slow_down_horizon_is_what_lets_the_arm_ride_through_them(x_m, horizon_ms, stops):
    # the grown Z_d asks for a lower scale than the arm has: without reserve (horizon 0) the ramp cannot get
    # there in time and the arm stops (planned, while S_p holds); the default 75 ms rides it out at 1.7 m
    # but not at 1.6 m, where the arm already runs at 0.59 of its speed and the growth lasts 100 ms; 150 ms
    # rides it out there too
    robot, log, monitor = loop(twenty_hz(x_m, LOST), 3000, MonitorParams(slow_down_horizon_ns=horizon_ms * MS))
    assert robot.faults == []
    assert [e.reason for e in monitor.stops if e.t_ns < 1700 * MS] == stops


@pytest.mark.parametrize("outlook", [True, False])
def test_a_cycle_that_ends_and_starts_again_does_not_stop_the_arm(outlook):
    # A cyclic program replaces its player at the end of every cycle; the arm arrives at rest up to
    # rounding (velocities of 1e-15 rad/s): with the player's outlook or with a bare nominal velocity, that
    # is no reason to stop (a rounding residue once made a stop model of hours out of it)
    cycle = [PANDA.q_ready, PANDA.q_ready + np.array([0.6, 0.3, -0.3, 0.4, 0.5, 0.3, 0.6]), PANDA.q_ready]
    robot, monitor = SimulatedPanda(PANDA, PANDA.q_ready), SafetyMonitor(PANDA)
    player, cycles = TrajectoryPlayer(PANDA, cycle), 0
    far = HandObservation(0, [2.0, -1.0, 0.9], np.eye(3) * 0.05**2)
    for k in range(6000):
        js = robot.read_state()
        hand = HandObservation(js.t_ns, far.p_m, far.cov_m2)
        decision, _ = monitor.tick(js.t_ns, hand, js, player.outlook() if outlook else player.nominal_velocity_radps())
        cmd = player.step(js.t_ns, decision)
        if cmd.mode == "done":
            cycles += 1
            player = TrajectoryPlayer(PANDA, cycle)
            player.step(js.t_ns, decision)
        robot.command(cmd)
    assert cycles >= 2 and monitor.stops == [] and robot.faults == []
