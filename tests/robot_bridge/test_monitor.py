import dataclasses

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from robot_bridge.monitor import MonitorParams, SafetyMonitor
from robot_bridge.panda_model import load_panda
from robot_bridge.port import SimulatedPanda
from robot_bridge.records import HandObservation, JointState
from robot_bridge.separation import PayloadCapsule, SeparationQuery
from robot_bridge.ssm import SsmParams
from robot_bridge.trajectory import PlayerParams, TrajectoryPlayer

PANDA = load_panda()
MS = 1_000_000
COV = np.eye(3) * 0.05**2
NO_HOLD = MonitorParams(resume_hold_ns=0, rise_band=0.0)
DQ = np.array([0.8, 0.4, -0.4, 0.4, 0.6, 0.3, 0.8])


def hand(t, p, cov=COV, age=0, status="ok"):
    return HandObservation(t, p, cov, age, status)


def still(t, q=PANDA.q_ready, dq=np.zeros(7)):
    return JointState(t, q, dq)


def test_sphere_distance_matches_a_brute_force_capsule_distance():
    q = SeparationQuery(PANDA, hand_radius_m=0.05)
    c = q.compute(PANDA.q_ready, np.array([0.7, 0.2, 0.4]))
    # witness points are on the hand sphere surface and the gap equals their distance
    assert np.linalg.norm(c.witness_hand_m - [0.7, 0.2, 0.4]) == pytest.approx(0.05, abs=1e-6)
    assert np.linalg.norm(c.witness_hand_m - c.witness_robot_m) == pytest.approx(c.distance_m, abs=1e-6)
    assert c.link in PANDA.capsule_links


def test_approach_row_gives_the_witness_point_velocity_by_finite_differences():
    sq = SeparationQuery(PANDA)
    hp = np.array([0.6, 0.3, 0.5])
    c0 = sq.compute(PANDA.q_ready, hp)
    h = 1e-6
    c1 = sq.compute(PANDA.q_ready + h * DQ, hp)
    # d(distance)/dt = -(approach speed): the closest-point distance shrinks at the approach speed
    assert (c0.distance_m - c1.distance_m) / h == pytest.approx(float(c0.approach_row @ DQ), rel=1e-3, abs=1e-6)


def test_distance_only_queries_agree_with_compute_in_any_order():
    # distance_m skips building the pair; interleaved with compute on one query (as the summary uses it),
    # every answer must be a fresh query's, whichever of q or the hand changed
    rng = np.random.default_rng(3)
    shared = SeparationQuery(PANDA)
    q, hp = PANDA.q_ready, np.array([0.6, 0.3, 0.5])
    for k in range(60):
        q = q + rng.normal(0.0, 0.05, 7) * (k % 3 != 0)  # every third step keeps q
        hp = hp + rng.normal(0.0, 0.05, 3) * (k % 4 != 1)  # every fourth keeps the hand
        fresh = SeparationQuery(PANDA).compute(q, hp)
        if k % 2:
            assert shared.distance_m(q, hp) == fresh.distance_m
        c = shared.compute(q, hp)
        assert (c.distance_m, c.link) == (fresh.distance_m, fresh.link)
        assert np.array_equal(c.approach_row, fresh.approach_row)
        assert np.array_equal(c.witness_robot_m, fresh.witness_robot_m)
        assert shared.distance_m(q, hp) == c.distance_m


def test_payload_capsule_reduces_the_distance_below_the_hand():
    hp = PANDA.ee_position_m(PANDA.q_ready) + [0.0, 0.0, -0.35]
    bare = SeparationQuery(PANDA).compute(PANDA.q_ready, hp)
    loaded = SeparationQuery(PANDA, payload=PayloadCapsule(0.04, 0.3, (0.0, 0.0, 0.15))).compute(PANDA.q_ready, hp)
    assert loaded.distance_m < bare.distance_m - 0.1 and loaded.link == "payload"


def test_far_hand_robot_at_rest_is_clear_and_close_hand_stops():
    m = SafetyMonitor(PANDA, params=NO_HOLD)
    d, sep = m.tick(0, hand(0, [2.0, 0.0, 0.5]), still(0))
    assert (d.scale, d.reason) == (1.0, "clear")
    assert sep.distance_m > sep.protective_distance_m
    d, sep = m.tick(MS, hand(MS, [0.55, 0.0, 0.5]), still(MS))
    assert d.scale == 0.0 and d.reason == "separation_violated"
    assert sep.closest_link.startswith("panda_")
    msg = sep.to_message()
    assert set(msg) >= {"t_ns", "distance_m", "protective_distance_m", "closest_link", "input_age_ms"}


def test_the_stop_simulated_from_the_state_is_kept_for_the_tick():
    from robot_bridge.stopping import StopPlanner
    m = SafetyMonitor(PANDA, params=NO_HOLD)
    js = JointState(0, PANDA.q_ready, DQ * 0.5, np.zeros(7))
    m.tick(0, hand(0, [1.5, 0.0, 0.5]), js)
    expected = StopPlanner(PANDA).simulate(js.q_rad, js.dq_radps, js.ddq_radps2)
    assert m.stop_sim.ok and m.stop_sim.duration_s == expected.duration_s
    assert np.array_equal(m.stop_sim.travel_rad, expected.travel_rad)
    m.tick(MS, None, JointState(MS, PANDA.q_ready, DQ * 0.5, np.zeros(7)))  # no hand: no SSM, no stop simulated
    assert m.stop_sim is None


BAD = [
    (hand(0, [np.nan, 0, 0]), "hand_position_invalid"),
    (hand(0, [np.inf, 0, 0]), "hand_position_invalid"),
    (hand(0, [2, 0, 0], cov=np.diag([0.01, -0.01, 0.01])), "hand_covariance_not_psd"),
    (hand(0, [2, 0, 0], cov=np.array([[0.01, 0.005, 0], [0, 0.01, 0], [0, 0, 0.01]])), "hand_covariance_invalid"),
    (hand(0, [2, 0, 0], cov=np.full((3, 3), np.nan)), "hand_covariance_invalid"),
    (hand(0, [2, 0, 0], status="lost"), "hand_lost"),
    (hand(0, [2, 0, 0], status="weird"), "hand_status_unknown"),
    (hand(0, [2, 0, 0], age=400 * MS), "hand_timeout"),
    (None, "hand_missing"),
]


@pytest.mark.parametrize("h, reason", BAD)
def test_bad_hand_input_gives_zero_with_a_reason(h, reason):
    d, _ = SafetyMonitor(PANDA, params=NO_HOLD).tick(0, h, still(0))
    assert (d.scale, d.reason) == (0.0, reason)


@pytest.mark.parametrize("js, reason", [
    (JointState(0, PANDA.q_max + 0.1, np.zeros(7)), "robot_state_out_of_limits"),
    (JointState(0, PANDA.q_ready, 3.0 * np.ones(7)), "robot_state_out_of_limits"),
    (JointState(0, [np.nan] * 7, np.zeros(7)), "robot_state_invalid"),
    (JointState(0, np.zeros(6), np.zeros(6)), "robot_state_invalid"),
    (JointState(-10 * MS, PANDA.q_ready, np.zeros(7)), "robot_state_stale"),
    (None, "robot_state_missing"),
])
def test_bad_joint_state_gives_zero_with_a_reason(js, reason):
    d, sep = SafetyMonitor(PANDA, params=NO_HOLD).tick(0, hand(0, [2, 0, 0.5]), js)
    assert (d.scale, d.reason) == (0.0, reason)
    assert np.isnan(sep.distance_m)


def test_degraded_status_caps_the_scale():
    d, _ = SafetyMonitor(PANDA, params=NO_HOLD).tick(0, hand(0, [2.5, 0, 0.5], status="degraded"), still(0))
    assert (d.scale, d.reason) == (0.5, "hand_degraded")


def test_stale_hand_grows_z_d_slows_past_the_budget_and_stops_past_the_budget_plus_t_r():
    p = MonitorParams(resume_hold_ns=0)
    m = SafetyMonitor(PANDA, params=p)
    assert m.hand_age_limit_ns == p.hand_age_budget_ns + round(m.ssm.t_r_s * 1e9)
    obs = hand(0, [2.5, 0.0, 0.5])
    zd, out = [], []
    for k in range(0, 400):
        d, sep = m.tick(k * MS, obs, still(k * MS))
        zd.append(sep.z_d_m)
        out.append(d)
    # v_h * age: 2 m/s * 100 ms = 0.2 m more uncertainty after 100 ticks
    assert zd[100] - zd[0] == pytest.approx(0.2, abs=1e-9)
    budget_ms, limit_ms = p.hand_age_budget_ns // MS, m.hand_age_limit_ns // MS
    assert all(d.scale == 1.0 for d in out[:budget_ms + 1])
    # stale: capped, still the SSM factor with the grown Z_d (here far enough to allow the cap)
    assert all((d.scale, d.reason) == (p.stale_scale_cap, "hand_stale") for d in out[budget_ms + 1:limit_ms + 1])
    assert all((d.scale, d.reason) == (0.0, "hand_timeout") for d in out[limit_ms + 1:])
    assert [e.reason for e in m.stops] == ["hand_timeout"] and m.stops[0].t_ns == (limit_ms + 1) * MS


def test_hysteresis_waits_before_resuming_and_does_not_chatter():
    p = MonitorParams(resume_hold_ns=200 * MS, rise_band=0.05)
    m = SafetyMonitor(PANDA, params=p)
    out = [m.tick(k * MS, hand(k * MS, [2.0, 0.0, 0.5]), still(k * MS))[0] for k in range(300)]
    assert all(d.scale == 0.0 and d.reason == "resume_hold" for d in out[:200])
    assert out[200].scale == 1.0


@settings(max_examples=40, deadline=None)
@given(x=st.floats(-3.0, 3.0), y=st.floats(-3.0, 3.0), z=st.floats(-0.5, 2.5), sigma=st.floats(0.0, 0.3),
       s=st.floats(0.0, 1.0), seed=st.integers(0, 2**16))
def test_scale_never_above_one_and_zero_when_s_p_violated(x, y, z, sigma, s, seed):
    rng = np.random.default_rng(seed)
    q = rng.uniform(PANDA.q_min, PANDA.q_max)
    dq_nom = rng.uniform(-0.8, 0.8, 7) * PANDA.v_max
    m = SafetyMonitor(PANDA, params=NO_HOLD)
    d, sep = m.tick(0, hand(0, [x, y, z], cov=np.eye(3) * sigma**2), JointState(0, q, s * dq_nom), dq_nom)
    assert 0.0 <= d.scale <= 1.0 and d.reason
    if sep.distance_m < sep.protective_distance_m:
        assert d.scale == 0.0


def test_monitor_never_raises_on_garbage():
    m = SafetyMonitor(PANDA)
    d, _ = m.tick(0, HandObservation(0, [1, 2], [[1]], 0, "ok"), still(0))
    assert d.scale == 0.0
    d, _ = m.tick(0, hand(0, [2, 0, 0]), still(0), motion=[np.nan] * 7)
    assert d.scale == 0.0


def test_stops_are_the_transitions_to_zero_with_their_reason():
    m = SafetyMonitor(PANDA, params=NO_HOLD)
    far, near = [2.5, 0.0, 0.5], [0.55, 0.0, 0.5]
    seq = [far, near, near, far, far, None, far, near]  # None: no hand at all
    for k, p in enumerate(seq):
        m.tick(k * MS, None if p is None else hand(k * MS, p), still(k * MS))
    assert [(e.t_ns // MS, e.reason) for e in m.stops] == [(1, "separation_violated"), (5, "hand_missing"),
                                                           (7, "separation_violated")]
    assert m.stop_counts() == {"separation_violated": 2, "hand_missing": 1}
    # starting at 0 (before the first good tick) is not a stop
    assert SafetyMonitor(PANDA).stops == []


def test_sensing_latency_adds_to_the_age_z_d_and_the_reaction_time():
    lat = 0.02
    late = SafetyMonitor(PANDA, ssm=SsmParams(sensing_latency_s=lat), params=NO_HOLD)
    plain = SafetyMonitor(PANDA, params=NO_HOLD)
    obs, js = hand(0, [1.5, 0.3, 0.5], age=10 * MS), JointState(0, PANDA.q_ready, DQ * 0.3)
    (_, s_late), (_, s_plain) = late.tick(0, obs, js, DQ), plain.tick(0, obs, js, DQ)
    assert s_late.input_age_ms == pytest.approx(s_plain.input_age_ms + lat * 1e3)
    assert s_late.z_d_m == pytest.approx(s_plain.z_d_m + late.ssm.v_h_mps * lat)
    # and S_p grows by more than the Z_d growth: T_r grows too (v_h and v_r times the latency)
    assert s_late.protective_distance_m > s_plain.protective_distance_m + late.ssm.v_h_mps * lat * 1.9
    assert late.hand_age_limit_ns == plain.hand_age_limit_ns + round(lat * 1e9)


def test_a_rise_waits_for_the_s_p_that_assumed_less():
    # Without the slow-down reserve the scale is the largest S_p allows; when the hand then moves away the
    # allowed scale jumps up, but for a reaction time the decisions stay below what the S_p of those ticks
    # assumed the arm could reach ("rise_limited"), then rise.
    params = MonitorParams(resume_hold_ns=0, rise_band=0.0, slow_down_horizon_ns=0)
    m = SafetyMonitor(PANDA, params=params)
    player = TrajectoryPlayer(PANDA, [PANDA.q_ready, PANDA.q_ready + np.array([1.2, 0.3, -0.5, 0.5, 0.8, 0.4, 1.0])])
    robot = SimulatedPanda(PANDA, PANDA.q_ready)
    out = []
    for k in range(900):
        p = [1.16, 0.0, 0.5] if k < 600 else [3.0, 0.0, 0.5]
        js = robot.read_state()
        d, _ = m.tick(k * MS, hand(k * MS, p), js, player.outlook())
        robot.command(player.step(k * MS, d))
        out.append(d)
    held = [d for d in out[600:] if d.reason == "rise_limited"]
    assert held and out[599].scale < 1.0
    react_ms = round(m.ssm.t_react_s * 1e3)
    assert all(d.t_ns < (600 + react_ms) * MS for d in held)
    assert out[600 + react_ms + 5].scale > max(d.scale for d in held)
    assert out[-1].scale == 1.0 and out[-1].reason == "clear"


def test_an_outlook_shorter_than_the_reaction_time_stops_the_arm():
    player = TrajectoryPlayer(PANDA, [PANDA.q_ready, PANDA.q_ready + 0.5], PlayerParams(outlook_s=0.1))
    d, _ = SafetyMonitor(PANDA, params=NO_HOLD).tick(0, hand(0, [2.0, 0.0, 0.5]), still(0), player.outlook())
    assert (d.scale, d.reason) == (0.0, "outlook_too_short")


def test_a_players_path_rows_written_in_place_are_read_again():
    # the monitor keeps what it worked out from read-only rows; a robot hook may reuse a writable buffer
    player = TrajectoryPlayer(PANDA, [PANDA.q_ready, PANDA.q_ready + 0.5])
    m = SafetyMonitor(PANDA, params=NO_HOLD)
    o = player.outlook()
    buffer = np.array(o.path_rows)  # writable, the same numbers
    d, _ = m.tick(0, hand(0, [2.0, 0.0, 0.5]), still(0), o._replace(path_rows=buffer))
    assert d.reason != "nominal_velocity_invalid"
    buffer[0, 0] = np.nan
    d, _ = m.tick(MS, hand(MS, [2.0, 0.0, 0.5]), still(MS), o._replace(path_rows=buffer))
    assert (d.scale, d.reason) == (0.0, "nominal_velocity_invalid")


@pytest.mark.parametrize("along", ["normal", "largest_axis"])
@pytest.mark.parametrize("age_ms, scale, reason", [(149, 1.0, "clear"), (151, 0.5, "hand_stale"),
                                                  (300, 0.5, "hand_stale"), (301, 0.0, "hand_timeout")])
def test_the_hand_age_budget_caps_and_the_budget_plus_t_r_stops(age_ms, scale, reason, along):
    params = dataclasses.replace(NO_HOLD, z_d_along=along)
    d, sep = SafetyMonitor(PANDA, params=params).tick(0, hand(0, [2.5, 0.0, 0.5], age=age_ms * MS), still(0))
    assert (d.scale, d.reason) == (scale, reason)
    k = SsmParams().z_d_k_along if along == "normal" else SsmParams().z_d_k  # (a round covariance, sd 0.05 m)
    assert sep.z_d_m == pytest.approx(k * 0.05 + 2.0 * age_ms * 1e-3)


@pytest.mark.parametrize("rows", [
    [[0.1] * 7, [0.3] * 7, [0.2] * 7],
    [[0.3] * 7, [np.nan] + [0.0] * 6],  # a NaN in a slower row
    [[np.nan] * 7, [np.nan] * 7, [0.1] * 7],
    [[0.1] * 7, [np.inf] + [0.0] * 6],
    [[0.1] * 7, [-np.inf] + [0.0] * 6],
    [[1e200] * 7, [0.1] * 7],  # finite rows whose norm overflows
    [[0.0] * 7, [0.0] * 7],
    [],
])
def test_path_facts_are_the_rows_finiteness_fastest_speed_and_its_row(rows):
    # the fastest row's norm stands in for the finiteness check where it can: the facts stay the definitions
    rows = np.array(rows, dtype=float).reshape(-1, 7)
    with np.errstate(over="ignore", invalid="ignore"):
        norms = np.sqrt((rows * rows).sum(axis=1))
        finite, n, fastest = SafetyMonitor(PANDA)._path_facts(rows)
    assert finite == bool(np.isfinite(rows).all())
    assert np.array_equal(n, float(norms.max()) if len(rows) else 0.0, equal_nan=True)
    assert fastest == (int(np.argmax(norms)) if len(rows) else 0)
