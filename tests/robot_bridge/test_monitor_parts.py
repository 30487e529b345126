"""MonitorParams.parts = "near": every capsule within the band of the closest one is held to its own S_p,
and the smallest scale wins. Such a decision never allows more than the closest pair alone, and where a
farther part approaches faster it is lower and names that part."""
import numpy as np

from robot_bridge.monitor import MonitorParams, SafetyMonitor
from robot_bridge.panda_model import load_panda
from robot_bridge.records import HandObservation, JointState

PANDA = load_panda()
MS = 1_000_000
COV = np.eye(3) * 0.03 ** 2
Q = (PANDA.q_min + PANDA.q_max) / 2.0
DQ = np.array([0.9, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0])  # the base joint turns: the far parts move fastest
CLOSEST = MonitorParams(resume_hold_ns=0, rise_band=0.0)
NEAR = MonitorParams(resume_hold_ns=0, rise_band=0.0, parts="near")


def decide(params, hand_p, q=Q, dq=DQ):
    """The second tick's decision and separation at a steady state (the first lifts the start-up 0)."""
    m = SafetyMonitor(PANDA, params=params)
    for t in (0, MS):
        d, sep = m.tick(t, HandObservation(t, hand_p, COV), JointState(t, q, dq))
    return d, sep


def hands(n: int, seed: int) -> np.ndarray:
    around = PANDA.frame_position_m(Q, "panda_link4")
    return around + np.random.default_rng(seed).uniform(-1.2, 1.2, (n, 3))


def test_near_parts_never_allow_more_than_the_closest_pair_alone():
    for p in hands(60, 1):
        near, closest = decide(NEAR, p)[0], decide(CLOSEST, p)[0]
        assert near.scale <= closest.scale, (p, near, closest)


def test_a_farther_faster_part_lowers_the_scale_and_is_named():
    for p in hands(400, 2):
        (near, sep_near), (closest, sep_closest) = decide(NEAR, p), decide(CLOSEST, p)
        if near.scale < closest.scale - 0.05:
            break
    else:
        raise AssertionError("no hand position where a farther part binds")
    assert sep_near.closest_link != sep_closest.closest_link
    assert sep_near.distance_m > sep_closest.distance_m  # the binding part is farther away ...
    assert sep_near.approach_speed_mps > sep_closest.approach_speed_mps  # ... and approaches faster
