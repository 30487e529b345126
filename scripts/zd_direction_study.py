"""Study (not shipped): size Z_d along the separation normal instead of on the covariance's largest axis.

Today the monitor's Z_d is k sqrt(lambda_max(P)) + v_h age, k = 4.03 (the 3-D chi at 99.9 %): a bound on the
whole error vector. S_p needs only the error of the hand-robot distance. The distance to a convex capsule is
a convex function of the hand position, so d(true) >= d(est) - n . (est - true), n the unit normal from the
capsule's closest point to the estimated hand: the distance error is bounded by n . e, whose sd is
sqrt(n' P n) and whose one-sided 99.9 % point is 3.09 sd. This script patches the monitor to use
3.09 sqrt(n' P n) + the same age term for the pair it judges ("dir"), or leaves it ("iso"), runs the
near-field suite's runs (recommended estimator, shipped calibration) and prints per run the truth-judged
violations and contacts, the stopped and slowed fractions, the smallest true margin to S_p, the fraction of
monitor ticks whose true hand is closer along n than the directional Z_d allows ("dir-outside"), and the
mean Z_d the monitor used. docs/NOTES.md (robot_bridge) has the numbers of 24 Dec 2026.

    python scripts/zd_direction_study.py iso|dir [SEEDS, default 101,102]
"""
from __future__ import annotations

import math
import sys

import numpy as np

from hrc_localizer.benchmark.safety_runs import plan_runs, execute
from robot_bridge import monitor as M

K_ONE_SIDED = 3.090232  # the one-sided 99.9 % point of a normal
SCENARIOS = ("task1", "task2", "task3", "handover", "reach-in", "lunge", "occluded-approach", "dropout-near")


def patch(mode: str, log: list) -> None:
    """The monitor's `_pair_scale` given the directional Z_d (mode "dir"); both modes log, per monitor tick,
    (t_ns, normal, directional Z_d, judged hand position, Z_d used)."""
    hand_factor, pair_scale = M.SafetyMonitor._hand_factor, M.SafetyMonitor._pair_scale

    def hand(self, t_ns, obs):
        self._study_hand = obs
        return hand_factor(self, t_ns, obs)

    def pair(self, t_ns, c, z_d, *rest):
        obs = self._study_hand
        if math.isfinite(z_d) and obs is not None:
            age_term = z_d - self.ssm.z_d_k * self._check[1]
            n = np.asarray(c.normal, dtype=float)
            z_dir = K_ONE_SIDED * math.sqrt(max(float(n @ obs.cov_m2 @ n), 0.0)) + age_term
            if mode == "dir":
                z_d = z_dir
            if not log or log[-1][0] != t_ns:  # the first pair of a tick is the closest one
                log.append((t_ns, n.copy(), z_dir, np.array(obs.p_m, dtype=float), z_d))
        return pair_scale(self, t_ns, c, z_d, *rest)

    M.SafetyMonitor._hand_factor, M.SafetyMonitor._pair_scale = hand, pair


def main(mode: str, seeds: list[int]) -> None:
    log: list = []
    patch(mode, log)
    ticks = outside = 0
    for run in plan_runs(SCENARIOS, seeds, ["recommended"]):
        log.clear()
        traces: list = []
        s = execute(run, trace_out=traces)
        tr = traces[0]
        truth_t, truth_p = np.array(tr.truth_t_ns), np.array(tr.truth_p, dtype=float)
        t = np.array([x[0] for x in log])
        inside = (t >= truth_t[0]) & (t <= truth_t[-1])
        true = np.stack([np.interp(t[inside], truth_t, truth_p[:, k]) for k in range(3)], axis=1)
        normal = np.array([x[1] for x in log])[inside]
        judged = np.array([x[3] for x in log])[inside]
        err_along = np.einsum("ij,ij->i", normal, judged - true)  # > 0: the distance is over-estimated
        out = int(np.sum(err_along > np.array([x[2] for x in log])[inside]))
        ticks, outside = ticks + int(inside.sum()), outside + out
        margin = "-" if s["min_margin_m"] is None else f"{s['min_margin_m']:.3f}"
        print(f"{run.group:26s} {run.seed} violations {s['violations']} contacts {s['contacts']} "
              f"stopped {s['stopped_fraction']:.3f} scaled {s['scaled_fraction']:.3f} margin {margin} "
              f"dir-outside {out / max(int(inside.sum()), 1):.4%} mean Z_d used {np.mean([x[4] for x in log]):.3f}",
              flush=True)
    print(f"{mode}: {ticks} monitor ticks, directional Z_d outside {outside / max(ticks, 1):.4%}")


if __name__ == "__main__":
    if len(sys.argv) < 2 or sys.argv[1] not in ("iso", "dir"):
        sys.exit(__doc__)
    main(sys.argv[1], [int(s) for s in (sys.argv[2] if len(sys.argv) > 2 else "101,102").split(",")])
