"""The true safety summary holds every robot part to its own S_p: a part farther from the hand than the
closest one can approach faster (it is farther from the moving joint). Checked against finite differences
of the per-part distances, computed here independently of the approach rows."""
import numpy as np

from hrc_localizer.runtime.summary import true_safety
from robot_bridge.monitor import MonitorParams
from robot_bridge.panda_model import load_panda
from robot_bridge.separation import SeparationQuery
from robot_bridge.ssm import SsmParams, protective_distance_m
from robot_bridge.stopping import StopPlanner

PANDA = load_panda()
SSM, PARAMS = SsmParams(), MonitorParams()
Q = (PANDA.q_min + PANDA.q_max) / 2.0
DQ = np.array([1.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0])  # the base joint turns: distal parts move fastest
EPS_RAD = 1e-6


def part_margins(q, dq, hand) -> tuple[np.ndarray, int]:
    """Each part's distance minus its S_p (Z_d = 0), approach speed and stop travel from finite differences
    of that part's distance; and the index of the closest part."""
    query = SeparationQuery(PANDA, PARAMS.hand_radius_m)
    d0, nearest = query.distances(q, hand)
    d0 = d0.copy()
    stop = StopPlanner(PANDA).simulate(q, dq, np.zeros(7))
    d_moved = query.distances(q + EPS_RAD * dq, hand)[0].copy()
    d_stop = query.distances(q + EPS_RAD * stop.travel_rad, hand)[0].copy()
    v = -(d_moved - d0) / EPS_RAD                 # m/s toward the hand
    s_s = -(d_stop - d0) / EPS_RAD                # first-order stop travel toward the hand
    s_p = np.array([protective_distance_m(vk, stop.duration_s, sk, 0.0, SSM) for vk, sk in zip(v, s_s)])
    return d0 - s_p, int(nearest)


def hand_where_only_a_farther_part_is_inside_its_s_p() -> np.ndarray:
    """A hand position (found by search around the arm) outside the closest part's S_p but inside the S_p
    of a part farther away."""
    rng = np.random.default_rng(3)
    around = PANDA.frame_position_m(Q, "panda_link3")
    for _ in range(2000):
        hand = around + rng.uniform(-1.0, 1.0, 3)
        margins, nearest = part_margins(Q, DQ, hand)
        if margins[nearest] > 0.02 and margins.min() < -0.02:
            return hand
    raise AssertionError("no such hand position around the arm")


def test_a_farther_faster_part_sets_the_true_margin_and_its_violation_counts():
    hand = hand_where_only_a_farther_part_is_inside_its_s_p()
    margins, nearest = part_margins(Q, DQ, hand)
    t = np.array([0, 1_000_000], dtype=np.int64)
    q, dq, ddq = np.array([Q, Q]), np.array([DQ, DQ]), np.zeros((2, 7))
    out = true_safety(PANDA, SSM, PARAMS, t, q, dq, ddq, t, np.array([hand, hand]))
    # the binding part's margin (to the finite differences' accuracy), not the closest part's, which is
    # outside its S_p: judged by the closest part alone these ticks would pass
    assert abs(out["min_margin_m"] - margins.min()) < 1e-4, (out["min_margin_m"], margins.min(), margins[nearest])
    assert out["violations"] == 2 and out["min_margin_m"] < 0.0 < margins[nearest]
