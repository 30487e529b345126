"""The recommended estimator with a learned model: the robust EKF and the Geo-LSTM, combined per tick by
covariance intersection.

The two outputs are fused, not the network's output fed back into the filter state. The network sees the
same ranges the filter used, so their errors are correlated by an unknown amount; and a network outside its
training distribution (a trajectory unlike the training tasks) is confidently wrong. Fed back, it drags the
filter with it, after which every check against that filter finds agreement: on a synthetic circle through
the cell (filter alone 0.04 m RMSE, network 0.37 m, stuck near one point) guarded feedback variants ended at
0.08-0.34 m; a feedback design gained more on the simulated drill tasks (21 % over the Geo-LSTM instead of
13 %), but a safety component cannot let a network it cannot vouch for steer the filter. Fused at the
output, the filter stays exactly what it is alone, and the gate bounds what the network can do to one
tick's output. Covariance intersection is consistent for any correlation:

    P^-1 = w P_ekf^-1 + (1 - w) P_net^-1,   p = P (w P_ekf^-1 p_ekf + (1 - w) P_net^-1 p_net)

with the fast trace-based weight w = tr(P_net) / (tr(P_ekf) + tr(P_net)) (Niehsen 2002). The network's
output is used only when it agrees with the filter (squared Mahalanobis distance of the difference under
P_ekf + P_net at most `gate_chi2`, 16.27 = chi-square 3 dof at 99.9 %) and neither is lost.
"""
from __future__ import annotations

import numpy as np

from hrc_localizer.estimate import Estimate, Status
from hrc_localizer.estimators.robust_ekf import RobustEkf
from hrc_localizer.frontend import TickInputs


def covariance_intersection(p1: np.ndarray, c1: np.ndarray, p2: np.ndarray, c2: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    t1, t2 = float(np.trace(c1)), float(np.trace(c2))
    w = t2 / (t1 + t2)
    i1, i2 = np.linalg.inv(c1), np.linalg.inv(c2)
    cov = np.linalg.inv(w * i1 + (1.0 - w) * i2)
    return cov @ (w * i1 @ p1 + (1.0 - w) * i2 @ p2), cov


class EkfWithLearned:
    def __init__(self, ekf: RobustEkf, learned, gate_chi2: float = 16.27) -> None:
        self.ekf = ekf
        self.learned = learned
        self.gate_chi2 = gate_chi2
        self.method = f"{ekf.method}+{learned.method}"

    def step(self, inputs: TickInputs) -> Estimate:
        g = self.learned.step(inputs)
        e = self.ekf.step(inputs)
        reason = e.reason
        if e.status is Status.LOST or g.status is Status.LOST or not np.all(np.isfinite(g.p_m)):
            return Estimate(e.t_ns, e.p_m, e.cov_m2, e.status, self.method, reason)
        diff = g.p_m - e.p_m
        try:
            d2 = float(diff @ np.linalg.solve(e.cov_m2 + g.cov_m2, diff))
            if d2 > self.gate_chi2:
                raise np.linalg.LinAlgError
            p, cov = covariance_intersection(e.p_m, e.cov_m2, g.p_m, g.cov_m2)
        except np.linalg.LinAlgError:
            note = f"{self.learned.method} output disagrees with the filter: not used"
            return Estimate(e.t_ns, e.p_m, e.cov_m2, e.status, self.method, "; ".join(x for x in (reason, note) if x))
        return Estimate(e.t_ns, p, cov, e.status, self.method, reason)
