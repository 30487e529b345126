"""The localizer -> monitor policy (`hand_observation`): every watchdog state, lost and NaN estimates, a
hand never seen."""
from __future__ import annotations

import numpy as np
import pytest

from hrc_localizer.estimate import Estimate, Status
from hrc_localizer.runtime.hand_observation import NEVER_SEEN_AGE_NS, hand_observation, hand_status

T = 5_000_000_000
CENTROID = np.array([0.0, 0.0, 1.9])
COV = np.eye(3) * 0.01


def _est(status=Status.OK, p=(1.0, 2.0, 1.0)):
    return Estimate(T, np.array(p, float), COV, status, "robust-ekf")


@pytest.mark.parametrize("uwb", ["stale", "disconnected"])
@pytest.mark.parametrize("estimate", ["ok", "degraded", "lost"])
def test_uwb_unavailable_makes_any_estimate_lost(uwb, estimate):
    assert hand_status(estimate, {"uwb": uwb, "imu": "ok"}) == "lost"


@pytest.mark.parametrize("stream", ["imu", "baro_tag", "baro_base"])
@pytest.mark.parametrize("state", ["stale", "disconnected"])
def test_a_secondary_stream_unavailable_degrades_an_ok_estimate(stream, state):
    assert hand_status("ok", {"uwb": "ok", stream: state}) == "degraded"
    assert hand_status("lost", {"uwb": "ok", stream: state}) == "lost"  # never made better


def test_uwb_below_its_rate_degrades_an_ok_estimate():
    assert hand_status("ok", {"uwb": "rate_low"}) == "degraded"
    assert hand_status("lost", {"uwb": "rate_low"}) == "lost"


# every state the watchdog reports (firmware_io.watchdog.Watchdog.check) -> the status of an `ok` estimate
OK_ESTIMATE_UNDER = {
    "uwb": {"ok": "ok", "gap": "ok", "rate_low": "degraded", "stale": "lost", "disconnected": "lost"},
    "imu": {"ok": "ok", "gap": "ok", "rate_low": "ok", "stale": "degraded", "disconnected": "degraded"},
}


@pytest.mark.parametrize("stream", ["uwb", "imu"])
@pytest.mark.parametrize("state", ["ok", "gap", "rate_low", "stale", "disconnected"])
def test_every_watchdog_state(stream, state):
    assert hand_status("ok", {stream: state}) == OK_ESTIMATE_UNDER[stream][state]


def test_unreported_streams_leave_the_status():
    assert hand_status("ok", {}) == "ok" and hand_status("degraded", {}) == "degraded"


def test_age_runs_from_the_newest_range():
    up = hand_observation(T, _est(), {"uwb": "ok"}, T - 30_000_000, None, CENTROID)
    assert up.hand.age_ns == 30_000_000 and up.hand.status == "ok"
    assert up.hand.p_m.tolist() == [1.0, 2.0, 1.0] and np.array_equal(up.hand.cov_m2, COV)
    assert up.last_finite_p_m.tolist() == [1.0, 2.0, 1.0]
    # a range stamped after the tick (receive jitter) is not a negative age
    assert hand_observation(T, _est(), {}, T + 1, None, CENTROID).hand.age_ns == 0


def test_a_hand_never_seen_is_too_old_to_trust_and_sits_at_the_centroid():
    up = hand_observation(T, Estimate.lost(T, "robust-ekf", "initialising"), {}, None, None, CENTROID)
    assert up.hand.age_ns == NEVER_SEEN_AGE_NS and up.hand.status == "lost"
    assert up.hand.p_m.tolist() == CENTROID.tolist() and up.last_finite_p_m is None


def test_a_lost_estimate_without_position_keeps_the_last_finite_one():
    last = np.array([0.5, 0.5, 1.2])
    up = hand_observation(T, Estimate.lost(T, "robust-ekf", "no range"), {"uwb": "ok"}, T - 10**9, last, CENTROID)
    assert up.hand.p_m.tolist() == last.tolist() and up.hand.status == "lost"
    assert up.last_finite_p_m is last


@pytest.mark.parametrize("bad", [(np.nan, 0.0, 1.0), (0.0, np.inf, 1.0)])
@pytest.mark.parametrize("status", [Status.OK, Status.DEGRADED])
def test_a_non_finite_position_not_called_lost_reaches_the_monitor_as_it_is(bad, status):
    """A filter saying ok/degraded about a NaN is broken: the monitor must see the NaN (and stop), not the
    last good position with a fresh age."""
    from robot_bridge.monitor import SafetyMonitor
    from robot_bridge.panda_model import load_panda
    from robot_bridge.records import JointState
    up = hand_observation(T, _est(status, bad), {"uwb": "ok"}, T, np.array([0.5, 0.5, 1.2]), CENTROID)
    assert not np.isfinite(up.hand.p_m).all() and up.hand.status == str(status)
    panda = load_panda()
    dec, _sep = SafetyMonitor(panda).tick(T, up.hand, JointState(T, panda.q_ready, np.zeros(7), np.zeros(7)))
    assert dec.scale == 0.0 and dec.reason == "hand_position_invalid"
