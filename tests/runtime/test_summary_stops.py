"""The summary's stop counts: every transition to scale 0 by reason, and the nuisance stops judged by truth."""
import numpy as np

from hrc_localizer.runtime.summary import stop_counts
from robot_bridge.monitor import MonitorParams
from robot_bridge.panda_model import load_panda
from robot_bridge.records import StopEvent
from robot_bridge.ssm import SsmParams

PANDA = load_panda()
MS = 1_000_000


def counts(events, hand_m):
    t = np.arange(0, 100) * MS
    q = np.tile(PANDA.q_ready, (len(t), 1))
    dq = np.tile([0.5, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0], (len(t), 1))  # moving: S_p has a stop to make
    truth_t, truth_p = np.array([0, 99 * MS]), np.array([hand_m, hand_m])
    return stop_counts(events, panda=PANDA, ssm=SsmParams(), monitor_params=MonitorParams(), t_ns=t, q=q, dq=dq,
                       ddq=np.zeros_like(dq), truth_t=truth_t, truth_p=truth_p)


EVENTS = [StopEvent(10 * MS, "hand_stale"), StopEvent(40 * MS, "ssm_stop"), StopEvent(70 * MS, "hand_lost")]


def test_input_stops_with_the_true_hand_far_are_nuisance_and_separation_stops_never():
    far = counts(EVENTS, [2.5, 2.0, 0.8])  # about 2.5 m from the robot: outside any S_p
    assert far["stops"] == 3
    assert far["stops_by_reason"] == {"hand_lost": 1, "hand_stale": 1, "ssm_stop": 1}
    assert far["nuisance_stops"] == 2  # the two input stops; the ssm_stop is the separation's own


def test_input_stops_with_the_true_hand_inside_s_p_are_not_nuisance():
    ee = PANDA.ee_position_m(PANDA.q_ready)
    assert counts(EVENTS, ee + [0.0, 0.0, 0.35])["nuisance_stops"] == 0


def test_without_truth_there_is_no_nuisance_count():
    out = stop_counts(EVENTS)
    assert out == {"stops": 3, "stops_by_reason": {"hand_lost": 1, "hand_stale": 1, "ssm_stop": 1},
                   "nuisance_stops": None}


def test_a_run_without_truth_still_reports_its_hand_statuses():
    """A live run has no truth: no error to score, but the fractions of ok / degraded / lost hand estimates
    are known and reported (they used to be left out with the error)."""
    from hrc_localizer.runtime.summary import accuracy
    t = np.arange(4, dtype=np.int64) * 50_000_000
    out = accuracy(t, np.zeros((4, 3)), ["ok", "ok", "degraded", "lost"], np.array([], dtype=np.int64), np.zeros((0, 3)))
    assert out == {"hand_status_fractions": {"degraded": 0.25, "lost": 0.25, "ok": 0.5}}
