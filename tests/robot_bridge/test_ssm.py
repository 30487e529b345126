import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from robot_bridge.errors import RobotBridgeError
from robot_bridge.ssm import (BrakingModel, SsmParams, fit_braking, max_scale, protective_distance_m,
                              ramp_feasible_scale, z_d_from_covariance)

EXAMPLE = SsmParams(  # the example of docs/facts.md, ISO/TS 15066 speed and separation monitoring
    v_h_mps=2.0, t_r_s=0.15, c_m=0.2, z_r_m=0.01)
A3 = BrakingModel(delay_s=0.0, decel_mps2=3.0)


@pytest.mark.parametrize("d, v", [(1.0, 0.30), (1.5, 0.80), (2.0, 1.23)])
def test_closed_form_matches_the_facts_example(d, v):
    assert max_scale(d, 0.23, A3, 1.0, EXAMPLE) == pytest.approx(v, abs=0.01)


def test_robot_at_rest_below_about_074_m():
    assert max_scale(0.73, 0.23, A3, 1.0, EXAMPLE) == 0.0
    assert max_scale(0.75, 0.23, A3, 1.0, EXAMPLE) > 0.0


def test_z_d_is_k_sqrt_lambda_max_with_k_403_at_999():
    assert SsmParams().z_d_k == pytest.approx(4.03, abs=0.005)
    cov = np.diag([0.01, 0.04, 0.0025])
    assert z_d_from_covariance(cov, SsmParams()) == pytest.approx(SsmParams().z_d_k * 0.2)


@pytest.mark.parametrize("confidence", [0.5, 0.9, 0.95, 0.99, 0.999, 0.9999, 0.999999])
def test_z_d_k_is_scipys_chi_square_quantile_to_the_last_bit(confidence):
    from scipy.stats import chi2  # (the reference; the runtime does not import scipy.stats)

    assert SsmParams(confidence=confidence).z_d_k == math.sqrt(chi2.ppf(confidence, 3))


def test_fitted_braking_reproduces_the_simulated_stop():
    b = fit_braking(0.8, 0.35, 0.16)
    assert b.stop_time_s(0.8) == pytest.approx(0.35)
    assert b.stop_distance_m(0.8) == pytest.approx(0.16)
    # and S_p at the allowed speed equals the distance (the root is exact)
    d = 1.4
    v = max_scale(d, 0.1, b, 1.0, EXAMPLE)
    assert protective_distance_m(v, b.stop_time_s(v), b.stop_distance_m(v), 0.1, EXAMPLE) == pytest.approx(d)


def test_braking_faster_than_constant_deceleration_is_fitted_conservatively():
    # S_s < v0 T_s / 2 cannot be a delay + constant deceleration: the fit over-estimates both.
    b = fit_braking(0.8, 0.35, 0.12)
    assert b.stop_distance_m(0.8) >= 0.12
    assert b.stop_time_s(0.8) >= 0.35


def test_bad_params_are_refused():
    with pytest.raises(RobotBridgeError):
        SsmParams(confidence=1.0)
    with pytest.raises(RobotBridgeError):
        SsmParams(v_h_mps=-1.0)


braking = st.builds(fit_braking, st.floats(0.01, 2.0), st.floats(0.0, 0.5), st.floats(0.0, 0.3))
dist = st.floats(-0.5, 5.0)


def slow_down_margin(v0, d, z_d, b, ramp_decel, delay, p=EXAMPLE, dt=1e-4, horizon=math.inf):
    """The smallest d(t) - S_p(v(t)) along a slow-down from v0 (to rest or for ``horizon`` s), stepped in time
    (the hand approaches at v_h)."""
    t = travelled = 0.0
    v, worst = v0, math.inf
    while True:
        s_p = protective_distance_m(v, b.stop_time_s(v), b.stop_distance_m(v), z_d, p)
        worst = min(worst, d - p.v_h_mps * t - travelled - s_p)
        if v <= 0.0 or t >= horizon:
            return worst
        if t >= delay:
            v = max(v - ramp_decel * dt, 0.0)
        travelled += v * dt
        t += dt


slow_braking = st.builds(BrakingModel, st.floats(0.0, 0.05), st.floats(1.0, 15.0) | st.just(math.inf))


@settings(max_examples=80, deadline=None)
@given(d=st.floats(0.5, 3.0), z_d=st.floats(0.0, 0.4), b=slow_braking, decel=st.floats(0.2, 8.0),
       delay=st.floats(0.0, 0.01), horizon=st.just(math.inf) | st.floats(0.02, 0.6))
def test_a_slow_down_from_the_feasible_speed_keeps_s_p_all_the_way_and_no_faster_one_does(d, z_d, b, decel, delay,
                                                                                           horizon):
    v = ramp_feasible_scale(d, z_d, b, 1.0, decel, delay, EXAMPLE, horizon_s=horizon)
    if v > 0.0:
        # checked against a time-stepped slow-down (1e-4 s steps: the tolerance is its discretisation)
        assert slow_down_margin(v, d, z_d, b, decel, delay, horizon=horizon) >= -2e-3
        assert slow_down_margin(v * 1.05 + 0.01, d, z_d, b, decel, delay, horizon=horizon) < 0.0
        # a shorter horizon asks less, never more
        assert v >= ramp_feasible_scale(d, z_d, b, 1.0, decel, delay, EXAMPLE) - 1e-9
    else:  # zero only when even a robot at rest, for the delay, leaves no margin
        assert slow_down_margin(0.0, d, z_d, b, decel, delay) - EXAMPLE.v_h_mps * delay <= 1e-9
    # the slow-down asks at least what S_p itself asks at the start
    assert v <= max_scale(d, z_d, b, 1.0, EXAMPLE) * (1.0 + 1e-9)


@settings(max_examples=200, deadline=None)
@given(d1=dist, d2=dist, z_d=st.floats(0.0, 1.0), b=braking, decel=st.floats(0.01, 10.0), delay=st.floats(0.0, 0.02))
def test_feasible_speed_is_monotone_in_distance_and_zero_when_rest_violates_s_p(d1, d2, z_d, b, decel, delay):
    lo, hi = sorted((d1, d2))
    v_lo = ramp_feasible_scale(lo, z_d, b, 1.0, decel, delay, EXAMPLE)
    v_hi = ramp_feasible_scale(hi, z_d, b, 1.0, decel, delay, EXAMPLE)
    assert 0.0 <= v_lo <= v_hi
    if protective_distance_m(0.0, b.stop_time_s(0.0), 0.0, z_d, EXAMPLE) > lo:
        assert v_lo == 0.0


def test_a_scale_that_cannot_fall_is_never_feasible_and_a_receding_arm_still_slows_for_its_stop_time():
    assert ramp_feasible_scale(1.5, 0.1, A3, 1.0, 0.0, 0.005, EXAMPLE) == 0.0
    # no approach (w = 0), but the stop takes longer the faster the arm: S_p(s) = v_h (T_r + s / alpha) + ...
    b = BrakingModel(delay_s=0.0, decel_mps2=4.0)  # per unit of scale: a stop from scale 1 takes 0.25 s
    s = max_scale(1.5, 0.1, b, 0.0, EXAMPLE)
    assert protective_distance_m(0.0, b.stop_time_s(s), 0.0, 0.1, EXAMPLE) == pytest.approx(1.5)
    # a slow-down at 2 /s^2 lets the hand approach v_h s0 / r on the way: the gap at rest bounds s0
    gap = 1.5 - 0.2 - 0.1 - 0.01 - 2.0 * 0.15 - 2.0 * 0.005
    assert ramp_feasible_scale(1.5, 0.1, b, 0.0, 2.0, 0.005, EXAMPLE) == pytest.approx(gap * 2.0 / 2.0)


def test_sensing_latency_adds_to_the_reaction_time():
    late = SsmParams(v_h_mps=2.0, t_r_s=0.15, c_m=0.2, z_r_m=0.01, sensing_latency_s=0.02)
    assert late.t_react_s == pytest.approx(0.17)
    same = SsmParams(v_h_mps=2.0, t_r_s=0.17, c_m=0.2, z_r_m=0.01)
    assert protective_distance_m(0.5, 0.2, 0.05, 0.1, late) == pytest.approx(protective_distance_m(0.5, 0.2, 0.05, 0.1, same))
    assert max_scale(1.5, 0.1, A3, 1.0, late) == pytest.approx(max_scale(1.5, 0.1, A3, 1.0, same))
    with pytest.raises(RobotBridgeError):
        SsmParams(sensing_latency_s=-0.01)


def test_non_finite_distance_gives_zero_speed():
    assert max_scale(math.nan, 0.1, A3, 1.0, EXAMPLE) == 0.0
