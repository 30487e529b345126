"""S_p and the trajectory player agree (issue 11, finding 8): property tests of the closed loop at 1 kHz.

The real ``TrajectoryPlayer`` + ``SafetyMonitor`` + strict ``SimulatedPanda``, random programmes (waypoints),
hands approaching at up to v_h from 2.6-3.0 m and stopping anywhere on the way, observed at 1 kHz or 20 Hz
(so the age and Z_d grow between observations), random sensing latency and random "degraded" windows (the
scale capped at 0.5: a scale history the SSM factor does not choose). What is checked, at every tick t:

* the approach speed S_p assumed at t (``assumed_approach_speed_mps``) is at least the robot's actual
  approach speed at t, and at least g(t) . dq(t') for every later tick t' within the reaction time S_p
  assumes (T_r + sensing latency) while the arm follows its path, g(t) being tick t's approach row: the
  speed S_p's v_r T_r term is about. (First order: at t' the closest pair and its direction may have moved.
  A stop ordered later in that window is the stop of S_p's T_s and S_s terms: it leaves the path, and the
  stop's own tick bounds its velocities, which the check covers from that tick on.)
* a positive decision has d >= S_p, the S_p for that assumed speed;
* no stop has the reason "separation_violated", whatever ``slow_down_horizon_ns`` (0, the default 150 ms,
  to rest), except at a tick where the closest robot link switches: the arm starts at rest with the hand
  observed still at 2.6-3.0 m (S_p at rest is about 1 m), so the scale has room to slow, and the hand then
  approaches at <= v_h; the monitor slows, and stops only while S_p still holds ("ssm_stop"). (The monitor
  knows the closest pair only: when another link that approaches faster becomes the closest, S_p jumps,
  e.g. by 0.13 m from panda_link2 to a finger in one tick; a documented limit.);
* the strict simulated Panda accepts every command (velocity, acceleration, jerk within the limits).
"""

import math

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from robot_bridge.monitor import MonitorParams, SafetyMonitor
from robot_bridge.panda_model import load_panda
from robot_bridge.port import SimulatedPanda
from robot_bridge.records import HandObservation
from robot_bridge.separation import SeparationQuery
from robot_bridge.ssm import SsmParams
from robot_bridge.trajectory import PlayerParams, TrajectoryPlayer

PANDA = load_panda()
MS = 1_000_000
QUERY = SeparationQuery(PANDA)
REACH = np.array([1.5, 0.6, 1.0, 0.8, 1.5, 0.8, 1.5])  # how far from the ready pose waypoints are drawn, rad


def waypoints(rng: np.random.Generator, closed: bool) -> np.ndarray:
    wp = [PANDA.q_ready]
    while len(wp) < 3:
        q = PANDA.q_ready + rng.uniform(-1.0, 1.0, 7) * REACH
        if np.all(q > PANDA.q_min + 0.1) and np.all(q < PANDA.q_max - 0.1):
            wp.append(q)
    if closed:
        wp.append(PANDA.q_ready)
    return np.array(wp)


def closed_loop(seed, closed, latency_s, start_m, speed_mps, go_s, stop_fraction, period_ms, sigma_m,
                degraded, n_ticks, params=MonitorParams()):
    """Runs the loop; returns the per-tick log and the monitor."""
    rng = np.random.default_rng(seed)
    wp = waypoints(rng, closed)
    monitor = SafetyMonitor(PANDA, SsmParams(sensing_latency_s=latency_s), params)
    # the outlook covers the reaction time and the slow-down horizon (a slow-down to rest needs 0.45 s)
    outlook_s = max(0.2, params.slow_down_horizon_ns * 1e-9 + 0.01)
    player, robot = TrajectoryPlayer(PANDA, wp, PlayerParams(outlook_s=outlook_s)), SimulatedPanda(PANDA, wp[0])
    ang = rng.uniform(-math.pi, math.pi)
    start = np.array([start_m * math.cos(ang), start_m * math.sin(ang), rng.uniform(0.1, 1.2)])
    goal = np.array([0.3 * math.cos(ang), 0.3 * math.sin(ang), rng.uniform(0.2, 0.8)])
    direction = (goal - start) / np.linalg.norm(goal - start)
    path_m = np.linalg.norm(goal - start) * stop_fraction
    cov = np.eye(3) * sigma_m**2
    log, obs = [], None
    for k in range(n_ticks):
        t = k * MS
        js = robot.read_state()
        if obs is None or k % period_ms == 0:
            p = start + direction * min(max(t * 1e-9 - go_s, 0.0) * speed_mps, path_m)
            status = "degraded" if any(a <= k < b for a, b in degraded) else "ok"
            obs = HandObservation(t, p, cov, 0, status)
        decision, sep = monitor.tick(t, obs, js, player.outlook())
        on_path = player.mode != "stopping"  # the state that ``js`` is: the player's before this step
        cmd = player.step(t, decision)
        robot.command(cmd)  # strict: raises on any limit violation
        log.append((js, decision, sep, obs.p_m, on_path))
    return log, monitor


degraded_windows = st.lists(st.tuples(st.integers(0, 2400), st.integers(1, 300)).map(lambda p: (p[0], p[0] + p[1])),
                            max_size=3)


@settings(max_examples=30, deadline=None)
@given(seed=st.integers(0, 2**16), closed=st.booleans(), latency_s=st.floats(0.0, 0.03),
       start_m=st.floats(2.6, 3.0), speed_mps=st.floats(0.1, 2.0), go_s=st.floats(0.2, 1.0),
       stop_fraction=st.floats(0.2, 1.0), period_ms=st.sampled_from([1, 50]), sigma_m=st.floats(0.02, 0.08),
       degraded=degraded_windows, horizon_ms=st.sampled_from([0, 150, 450]))
def test_the_robot_is_never_faster_than_the_speed_s_p_assumed_and_slow_downs_do_not_violate_s_p(
        seed, closed, latency_s, start_m, speed_mps, go_s, stop_fraction, period_ms, sigma_m, degraded, horizon_ms):
    log, monitor = closed_loop(seed, closed, latency_s, start_m, speed_mps, go_s, stop_fraction, period_ms,
                               sigma_m, degraded, n_ticks=2500,
                               params=MonitorParams(slow_down_horizon_ns=horizon_ms * MS))
    window = round(monitor.ssm.t_react_s * 1e3)  # ticks in the reaction time S_p assumes
    dq = np.array([entry[0].dq_radps for entry in log])
    stop_starts = [k for k in range(1, len(log)) if log[k - 1][4] and not log[k][4]]
    moved = False
    for k, (js, decision, sep, hand_p, _) in enumerate(log):
        if not math.isfinite(sep.distance_m):
            continue
        g = QUERY.compute(js.q_rad, hand_p).approach_row
        v_assumed = sep.assumed_approach_speed_mps
        assert float(g @ js.dq_radps) <= v_assumed + 1e-9
        # the window up to a stop ordered by a later tick (tick s - 1 orders the stop that starts at s)
        end = min([k + 1 + window] + [s for s in stop_starts if s > k + 1])
        later = dq[k + 1:end]
        if len(later):
            assert float((later @ g).max()) <= v_assumed + 1e-9, f"tick {k}"
        if decision.scale > 0.0:
            assert sep.distance_m >= sep.protective_distance_m
            moved = True
    assert moved  # not vacuous: the arm did move
    links = [entry[2].closest_link for entry in log]
    for stop in monitor.stops:
        k = stop.t_ns // MS
        assert stop.reason != "separation_violated" or links[k] != links[k - 1], f"stop at tick {k}"
