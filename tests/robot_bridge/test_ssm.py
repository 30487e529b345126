import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from robot_bridge.errors import RobotBridgeError
from robot_bridge.ssm import (BrakingModel, SsmParams, allowed_scale, fit_braking, max_approach_speed_mps,
                              protective_distance_m, z_d_from_covariance)

FACTS = SsmParams(v_h_mps=2.0, t_r_s=0.15, c_m=0.2, z_r_m=0.01)
A3 = BrakingModel(delay_s=0.0, decel_mps2=3.0)


@pytest.mark.parametrize("d, v", [(1.0, 0.30), (1.5, 0.80), (2.0, 1.23)])
def test_closed_form_matches_the_facts_example(d, v):
    assert max_approach_speed_mps(d, 0.23, A3, FACTS) == pytest.approx(v, abs=0.01)


def test_robot_at_rest_below_about_074_m():
    assert max_approach_speed_mps(0.73, 0.23, A3, FACTS) == 0.0
    assert max_approach_speed_mps(0.75, 0.23, A3, FACTS) > 0.0


def test_z_d_is_k_sqrt_lambda_max_with_k_403_at_999():
    assert SsmParams().z_d_k == pytest.approx(4.03, abs=0.005)
    cov = np.diag([0.01, 0.04, 0.0025])
    assert z_d_from_covariance(cov, SsmParams()) == pytest.approx(SsmParams().z_d_k * 0.2)


def test_fitted_braking_reproduces_the_simulated_stop():
    b = fit_braking(0.8, 0.35, 0.16)
    assert b.stop_time_s(0.8) == pytest.approx(0.35)
    assert b.stop_distance_m(0.8) == pytest.approx(0.16)
    # and S_p at the allowed speed equals the distance (the root is exact)
    d = 1.4
    v = max_approach_speed_mps(d, 0.1, b, FACTS)
    assert protective_distance_m(v, b.stop_time_s(v), b.stop_distance_m(v), 0.1, FACTS) == pytest.approx(d)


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


@settings(max_examples=200, deadline=None)
@given(d1=dist, d2=dist, v_nom=st.floats(-2.0, 3.0), z_d=st.floats(0.0, 1.0), b=braking)
def test_scale_is_monotone_in_distance_and_in_unit_interval(d1, d2, v_nom, z_d, b):
    lo, hi = sorted((d1, d2))
    s_lo = allowed_scale(lo, v_nom, z_d, b, FACTS)
    s_hi = allowed_scale(hi, v_nom, z_d, b, FACTS)
    assert 0.0 <= s_lo <= s_hi <= 1.0


@settings(max_examples=200, deadline=None)
@given(d=dist, v_nom=st.floats(0.01, 3.0), z_d=st.floats(0.0, 1.0), b=braking)
def test_scale_keeps_s_p_at_the_scaled_speed(d, v_nom, z_d, b):
    s = allowed_scale(d, v_nom, z_d, b, FACTS)
    v = s * v_nom
    s_p = protective_distance_m(v, b.stop_time_s(v), b.stop_distance_m(v), z_d, FACTS)
    if s > 0.0:
        assert s_p <= d + 1e-9
    else:  # zero whenever S_p is violated even at rest
        s_p0 = protective_distance_m(0.0, b.stop_time_s(0.0), 0.0, z_d, FACTS)
        assert s_p0 >= d - 1e-9


def test_non_finite_distance_gives_zero_speed():
    assert max_approach_speed_mps(math.nan, 0.1, A3, FACTS) == 0.0
