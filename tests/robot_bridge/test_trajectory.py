import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from robot_bridge.errors import RobotBridgeError
from robot_bridge.panda_model import load_panda
from robot_bridge.records import ScaleDecision
from robot_bridge.trajectory import PlayerParams, TrajectoryPlayer

PANDA = load_panda()
DT = 1e-3
WAYPOINTS = [PANDA.q_ready, PANDA.q_ready + np.array([1.0, 0.3, -0.5, 0.5, 0.8, 0.4, 1.0]), PANDA.q_ready]


def run(player, scales):
    return [player.step(k * 1_000_000, s) for k, s in enumerate(scales)]


def limit_ratios(cmds):
    """Max |v|/v_max, |a|/a_max, |j|/j_max from finite differences of the commanded positions (what a robot
    receiving position commands at 1 kHz sees), plus the commanded ddq's own jerk."""
    q = np.array([c.q_rad for c in cmds])
    v = np.diff(q, axis=0) / DT
    a = np.diff(v, axis=0) / DT
    ddq = np.array([c.ddq_radps2 for c in cmds])
    j = np.diff(ddq, axis=0) / DT
    dq = np.array([c.dq_radps for c in cmds])
    return (max(np.max(np.abs(v) / PANDA.v_max), np.max(np.abs(dq) / PANDA.v_max)),
            max(np.max(np.abs(a) / PANDA.a_max), np.max(np.abs(ddq) / PANDA.a_max)),
            np.max(np.abs(j) / PANDA.j_max))


# A scale programme: (value, hold in ms) pieces, including hard 0s and jumps.
pieces = st.lists(st.tuples(st.sampled_from([0.0, 0.05, 0.3, 0.7, 1.0]) | st.floats(0.0, 1.0),
                            st.integers(1, 400)), min_size=1, max_size=8)


@settings(max_examples=25, deadline=None)
@given(prog=pieces)
def test_limits_are_never_exceeded_whatever_the_scale_does(prog):
    scales = [1.0] * 300 + [v for v, n in prog for _ in range(n)]
    cmds = run(TrajectoryPlayer(PANDA, WAYPOINTS), scales)
    v, a, j = limit_ratios(cmds)
    assert v <= 1.0 + 1e-6 and a <= 1.0 + 1e-6 and j <= 1.0 + 1e-6


def test_zero_scale_stops_through_the_velocity_interface_and_resumes_smoothly():
    player = TrajectoryPlayer(PANDA, WAYPOINTS)
    cmds = run(player, [1.0] * 700 + [0.0] * 600 + [1.0] * 3500)
    modes = [c.mode for c in cmds]
    first_stop = modes.index("stopping")
    stopped = modes.index("stopped")
    # jerk-limited stop from this speed well under the 292 ms from full speed of docs/facts.md, Franka Panda limits
    assert 0 < (stopped - first_stop) * DT <= 0.32
    assert np.all(cmds[stopped].dq_radps == 0.0)
    assert "play" in modes[stopped:] and modes[-1] == "done"
    np.testing.assert_allclose(cmds[-1].q_rad, WAYPOINTS[-1])
    v, a, j = limit_ratios(cmds)
    assert max(v, a, j) <= 1.0 + 1e-6


def test_heartbeat_no_fresh_scale_stops_the_arm():
    player = TrajectoryPlayer(PANDA, WAYPOINTS, PlayerParams(heartbeat_budget_ns=10_000_000))
    for k in range(500):
        player.step(k * 1_000_000, ScaleDecision(k * 1_000_000, 1.0, "clear"))
    assert player.mode == "play"
    last = ScaleDecision(499 * 1_000_000, 1.0, "clear")
    modes = [player.step(k * 1_000_000, last if k < 505 else None).mode for k in range(500, 520)]
    # budget 10 ms after the last decision at k = 499: the stop starts at k = 510
    assert modes.index("stopping") == 510 - 500


def test_scaled_playback_takes_path_time_over_scale():
    fast_player = TrajectoryPlayer(PANDA, WAYPOINTS)
    fast = run(fast_player, [1.0] * 6000)
    slow = run(TrajectoryPlayer(PANDA, WAYPOINTS), [0.5] * 6000)
    t_fast = [c.mode for c in fast].index("done") * DT
    t_slow = [c.mode for c in slow].index("done") * DT
    # s ramps from 0 at about s'_max, costing S / (2 s'_max) of path time: T(S) = D / S + S / (2 s'_max)
    lag = 1.0 / (2.0 * fast_player.sd_max)
    path_s = t_fast - lag
    assert t_slow == pytest.approx(path_s / 0.5 + 0.5 * lag, rel=0.01)


def test_bad_waypoints_are_refused():
    with pytest.raises(RobotBridgeError):
        TrajectoryPlayer(PANDA, [PANDA.q_max + 0.1])
    with pytest.raises(RobotBridgeError):
        TrajectoryPlayer(PANDA, np.zeros((2, 6)))


def test_the_constant_speed_shortcut_is_ruckigs_own_step():
    # the player skips the 1-DoF Ruckig call when s is already at the target and s' = 0; that is only
    # allowed while Ruckig's step is exactly tau + dt * s (a Ruckig upgrade that changes it fails here)
    import ruckig
    inp = ruckig.InputParameter(1)
    inp.control_interface = ruckig.ControlInterface.Velocity
    inp.max_acceleration, inp.max_jerk, inp.target_acceleration = [3.0], [40.0], [0.0]
    otg, traj = ruckig.Ruckig(1), ruckig.Trajectory(1)
    rng = np.random.default_rng(7)
    for _ in range(2000):
        tau, s, dt = float(rng.uniform(0, 20)), float(rng.choice([1.0, rng.uniform(0, 1)])), 1e-3
        inp.current_position, inp.current_velocity, inp.current_acceleration = [tau], [s], [0.0]
        inp.target_velocity = [s]
        otg.calculate(inp, traj)
        t2, s2, sd2 = traj.at_time(dt)
        assert (t2[0], s2[0], sd2[0]) == (tau + dt * s, s, 0.0)


def random_programme(seed):
    rng = np.random.default_rng(seed)
    wp = [PANDA.q_ready]
    while len(wp) < 4:
        q = PANDA.q_ready + rng.uniform(-1.0, 1.0, 7) * np.array([1.5, 0.6, 1.0, 0.8, 1.5, 0.8, 1.5])
        if PANDA.within_limits(q):
            wp.append(q)
    return np.array(wp + [PANDA.q_ready])


@settings(max_examples=15, deadline=None)
@given(seed=st.integers(0, 2**16), prog=pieces)
def test_the_outlook_bounds_every_nominal_velocity_ahead_and_segments_are_straight(seed, prog):
    # For every tick and every later tick whose path time lies within the outlook's horizon (on the same
    # path: no stop in between), q'(tau') = c * row for some row and c in [0, 1]: so for any direction g,
    # g . q'(tau') <= max(0, max_k g . row_k), which is what the monitor relies on.
    wp = random_programme(seed)
    player = TrajectoryPlayer(PANDA, wp)
    scales = [1.0] * 200 + [v for v, n in prog for _ in range(n)]
    outlooks, states = [], []
    for k, s in enumerate(scales):
        outlooks.append(player.outlook())
        player.step(k * 1_000_000, s)
        states.append((player.mode, player.nominal_velocity_radps().copy()))
    g = np.random.default_rng(seed).normal(size=(16, 7))  # directions to test the bound with
    checked = 0
    for k, o in enumerate(outlooks):
        if o.mode != "play":
            continue
        bound = np.maximum((g @ o.path_rows.T).max(axis=1), 0.0)
        for j in range(k, min(k + 150, len(states))):
            mode, nominal = states[j]
            if mode != "play":
                break  # a stop leaves the path: the outlook said nothing about what follows
            assert np.all(g @ nominal <= bound + 1e-9), (k, j)
            checked += 1
    assert checked > 0
    # straight lines: played at scale 1, every commanded position lies on a chord between waypoints
    chords = [(a, b - a) for a, b in zip(wp[:-1], wp[1:])]
    for cmd in run(TrajectoryPlayer(PANDA, wp), [1.0] * 8000)[::20]:
        off = [np.linalg.norm(cmd.q_rad - a - np.clip(np.dot(cmd.q_rad - a, d) / np.dot(d, d), 0, 1) * d)
               for a, d in chords]
        assert min(off) < 1e-9
