"""The 1 kHz topics' direct JSON encoders, and the packed form the writer process formats, write exactly
the bytes of the generic dict encoder."""
import json

import numpy as np
from hypothesis import given, settings, strategies as st

from robot_bridge.records import JointState, ScaleDecision, SeparationResult
from hrc_localizer.runtime import topics as T

floats = st.floats(allow_nan=True, allow_infinity=True, width=64)
vec7 = st.lists(floats, min_size=7, max_size=7).map(np.array)
t_ns = st.integers(min_value=-2**63, max_value=2**63 - 1)


@settings(max_examples=400, deadline=None)
@given(t_ns, vec7, vec7, st.one_of(st.none(), vec7))
def test_joint_state_json_matches_dict_encoding(t, q, dq, ddq):
    js = JointState(t, q, dq, ddq)
    expected = T.encode({"t_ns": t, "q_rad": T.nums(q), "dq_radps": T.nums(dq),
                         "ddq_radps2": None if ddq is None else T.nums(ddq)})
    assert T.joint_state_json(js) == expected
    assert T.packed_json(T.JOINT_STATE, T.pack_record(T.JOINT_STATE, js)) == expected


@settings(max_examples=400, deadline=None)
@given(t_ns, st.lists(floats, min_size=7, max_size=7), st.text(max_size=20))
def test_separation_json_matches_to_message(t, v, link):
    sep = SeparationResult(t, v[0], v[1], link, approach_speed_mps=v[2], stop_time_s=v[3], stop_distance_m=v[4],
                           z_d_m=v[5], input_age_ms=v[6])
    assert T.separation_json(sep) == T.encode(sep.to_message())
    assert T.packed_json(T.SEPARATION, T.pack_record(T.SEPARATION, sep)) == T.encode(sep.to_message())


@settings(max_examples=200, deadline=None)
@given(t_ns, st.floats(min_value=0.0, max_value=1.0), st.text(max_size=30))
def test_scale_json_matches_to_message(t, scale, reason):
    dec = ScaleDecision(t, scale, reason)
    data = T.scale_json(dec)
    assert data == T.encode(dec.to_message())
    assert T.packed_json(T.SCALE, T.pack_record(T.SCALE, dec)) == data
    assert json.loads(data)["reason"] == reason


def test_records_without_a_packed_form_are_encoded_by_the_loop():
    odd = JointState(0, np.zeros(6), np.zeros(7))  # a wrong shape is recorded as it is (the monitor says why)
    assert T.pack_record(T.JOINT_STATE, odd) is None
    assert json.loads(T.message_bytes(T.JOINT_STATE, odd))["q_rad"] == [0.0] * 6
    assert T.pack_record(T.ESTIMATE, {"t_ns": 0}) is None


def test_the_integrity_message_carries_a_passing_checks_z_widening_and_only_then():
    from hrc_localizer.estimate import Status
    from hrc_localizer.integrity.report import CheckResult, IntegrityReport
    plain = CheckResult.passed("volume", 0.1, 3.0, "sd")
    widened = CheckResult("height_fit", Status.OK, -0.44, 0.75, "m", "z variance widened", z_var_add_m2=0.1036)
    msg = T.integrity_msg(IntegrityReport(5, (plain, widened)))
    assert msg["status"] == "ok" and msg["reason"] == ""
    assert msg["checks"]["volume"] == {"status": "ok", "value": 0.1, "limit": 3.0, "unit": "sd"}
    assert msg["checks"]["height_fit"]["z_var_add_m2"] == 0.1036
    assert msg["checks"]["height_fit"]["reason"] == "z variance widened"
