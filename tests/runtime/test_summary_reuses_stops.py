"""The summary's true-safety pass takes the stop the monitor simulated from the same joint state instead of
planning it again: the same numbers, and the stop it is given is the one it uses."""
import numpy as np

from hrc_localizer.runtime.summary import true_safety
from robot_bridge.monitor import MonitorParams
from robot_bridge.panda_model import load_panda
from robot_bridge.ssm import SsmParams
from robot_bridge.stopping import StopPlanner, StopSim

PANDA = load_panda()
MS = 1_000_000


def _run(stops=None):
    t = np.arange(0, 50) * MS
    q = np.tile(PANDA.q_ready, (len(t), 1))
    dq = np.tile([0.6, 0.3, 0.0, -0.4, 0.0, 0.2, 0.0], (len(t), 1))  # moving toward and past the hand
    ddq = np.zeros_like(dq)
    hand = PANDA.ee_position_m(PANDA.q_ready) + [0.0, 0.0, 1.2]  # 0.81 m from the capsules
    truth_t, truth_p = np.array([0, 49 * MS]), np.array([hand, hand])
    return true_safety(PANDA, SsmParams(), MonitorParams(), t, q, dq, ddq, truth_t, truth_p, stops), q, dq, ddq


def test_the_monitors_stops_give_the_same_result():
    alone, q, dq, ddq = _run()
    planner = StopPlanner(PANDA)
    stops = [planner.simulate(q[i], dq[i], ddq[i]) for i in range(len(q))]
    stops[3] = None  # a tick the monitor simulated no stop for is simulated here
    assert _run(stops)[0] == alone


def test_the_stop_given_is_the_one_used():
    alone, q, _dq, _ddq = _run()
    long_stop = StopSim(True, 5.0, np.zeros(7))  # a 5 s stop: S_p grows by v_h * 5 s = 10 m
    given = _run([long_stop] * len(q))[0]
    assert alone["violations"] == 0 and given["violations"] == len(q)
    assert given["min_margin_m"] < alone["min_margin_m"] - 9.0
