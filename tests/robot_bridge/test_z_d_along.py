"""Z_d along the separation normal (`MonitorParams.z_d_along` "normal"): the geometry it rests on, the pair it
judges and the size it gives, each against an independent computation."""
import math

import numpy as np
import pytest

from robot_bridge.monitor import MonitorParams, SafetyMonitor
from robot_bridge.panda_model import load_panda
from robot_bridge.records import HandObservation, JointState
from robot_bridge.separation import SeparationQuery
from robot_bridge.ssm import SsmParams

PANDA = load_panda()
K_ALONG, K_AXIS = SsmParams().z_d_k_along, SsmParams().z_d_k
NO_HOLD = MonitorParams(resume_hold_ns=0, rise_band=0.0, z_d_along="normal")


def random_covariance(rng) -> np.ndarray:
    """A covariance with sd 0.01-0.3 m on random axes (elongated, as the estimators' are in z)."""
    r, _ = np.linalg.qr(rng.normal(size=(3, 3)))
    return r @ np.diag(rng.uniform(0.01, 0.3, 3) ** 2) @ r.T


def all_pairs(query: SeparationQuery, q, p):
    """(distance, normal) of every robot object at (q, p), from the query's own per-object results."""
    closest = query.compute(q, p)
    _, d, n = query.candidates(math.inf)
    return [(closest.distance_m, np.asarray(closest.normal))] + list(zip(d, n))


def test_the_true_distance_is_at_least_the_estimated_one_minus_the_error_along_the_normal():
    # the convexity the directional Z_d rests on, checked on the Panda's capsules for every object: d(true) >=
    # d(est) - n . (est - true), however large the error (a wrong sign or a non-convex part would fail it)
    rng = np.random.default_rng(11)
    query, truth = SeparationQuery(PANDA), SeparationQuery(PANDA)
    worst = math.inf
    for _ in range(300):
        q = PANDA.q_ready + rng.normal(0.0, 0.4, 7)
        est = np.array([0.5, 0.0, 0.5]) + rng.normal(0.0, 0.35, 3)
        true = est + rng.normal(0.0, 0.2, 3)
        d_true, _ = truth.distances(q, true)
        closest = query.compute(q, est)
        pairs = [(query._closest_object, closest.distance_m, np.asarray(closest.normal))]
        pairs += list(zip(*query.candidates(math.inf)))
        for i, d_est, n in pairs:
            if d_est > 0.0 and d_true[i] > 0.0:  # (a penetration's depth is not the convex distance)
                worst = min(worst, d_true[i] - (d_est - float(n @ (est - true))))
    assert worst >= -1e-6


def test_the_judged_pair_has_the_smallest_distance_minus_its_own_z_d():
    rng = np.random.default_rng(5)
    ref = SeparationQuery(PANDA, hand_radius_m=NO_HOLD.hand_radius_m)
    judged_other = 0
    for k in range(200):
        q = PANDA.q_ready + rng.normal(0.0, 0.3, 7)
        p = np.array([0.5, 0.0, 0.5]) + rng.normal(0.0, 0.3, 3)
        cov = random_covariance(rng)
        _, sep = SafetyMonitor(PANDA, params=NO_HOLD).tick(0, HandObservation(0, p, cov, 0, "ok"),
                                                           JointState(0, q, np.zeros(7)))
        pairs = all_pairs(ref, q, p)
        if not math.isfinite(sep.distance_m) or len(pairs) < 2 or pairs[0][0] <= 0.0:
            continue
        bounds = [d - K_ALONG * math.sqrt(n @ cov @ n) for d, n in pairs]
        n = np.asarray(sep.normal)
        assert sep.distance_m - sep.z_d_m == pytest.approx(min(bounds), abs=1e-9)
        assert sep.z_d_m == pytest.approx(K_ALONG * math.sqrt(n @ cov @ n), abs=1e-12)
        assert sep.z_d_m <= K_AXIS * math.sqrt(np.linalg.eigvalsh(cov)[-1])
        judged_other += sep.distance_m > pairs[0][0] + 1e-9
    assert judged_other >= 5  # the case the rule exists for: a farther capsule judged


def test_an_elongated_covariance_across_the_normal_shrinks_z_d_and_lets_the_arm_faster():
    # the hand beside the arm (the normal horizontal), the covariance 0.2 m in z and 0.02 m across: Z_d along
    # the normal is 3.09 x 0.02 m, on the largest axis 4.03 x 0.2 m
    cov = np.diag([0.02, 0.02, 0.2]) ** 2
    obs = HandObservation(0, np.array([1.0, 0.0, 0.6]), cov, 0, "ok")
    js = JointState(0, PANDA.q_ready, np.zeros(7))
    seps = {}
    for along in ("normal", "largest_axis"):
        m = SafetyMonitor(PANDA, params=MonitorParams(resume_hold_ns=0, rise_band=0.0, z_d_along=along))
        m.tick(0, obs, js)
        seps[along] = m.tick(1_000_000, obs, js)[1]
    n = np.asarray(seps["normal"].normal)
    assert abs(n[2]) < 0.5  # mostly horizontal
    assert seps["normal"].z_d_m < 0.15 < 0.8 < seps["largest_axis"].z_d_m
    assert seps["normal"].protective_distance_m < seps["largest_axis"].protective_distance_m


def test_with_the_near_parts_every_pair_gets_its_own_z_d_and_the_scale_is_never_higher():
    # parts="near" holds more pairs to their own S_p than the judged one: never a higher scale, never an error
    rng = np.random.default_rng(8)
    dq = np.array([0.8, 0.4, -0.4, 0.4, 0.6, 0.3, 0.8]) * 0.3
    near_params = MonitorParams(resume_hold_ns=0, rise_band=0.0, parts="near", z_d_along="normal")
    limited = 0
    for _ in range(150):
        q = PANDA.q_ready + rng.normal(0.0, 0.15, 7)
        d = rng.normal(size=3)
        d[2] *= 0.3
        p = np.array([0.0, 0.0, 0.5]) + rng.uniform(1.0, 1.8) * d / np.linalg.norm(d)  # 1.0-1.8 m from the base
        obs = HandObservation(0, p, random_covariance(rng) * 0.1, 0, "ok")
        js = JointState(0, q, dq, np.zeros(7))
        closest, _ = SafetyMonitor(PANDA, params=NO_HOLD).tick(0, obs, js, dq)
        near, _ = SafetyMonitor(PANDA, params=near_params).tick(0, obs, js, dq)
        assert not near.reason.startswith("monitor_error") and not closest.reason.startswith("monitor_error")
        assert near.scale <= closest.scale
        limited += 0.0 < closest.scale < 1.0
    assert limited >= 10  # the comparison is made where the scale is between stop and go (14 when written)
