"""The recommended estimator with a learned model: the robust EKF, with the Geo-LSTM's output fused as a
3D position measurement once per tick.

The network sees the same ranges the filter already used, so its errors are correlated with the filter's;
fusing it at its validation covariance would count that information twice. Its covariance is therefore
inflated by `learned_cov_inflation` (2: the conservative weight that covariance intersection gives two
equally informative, fully correlated sources) before fusion, and gated (chi-square, 3 dof, 99.9 %).
"""
from __future__ import annotations

from hrc_localizer.estimate import Estimate, Status
from hrc_localizer.estimators.robust_ekf import RobustEkf
from hrc_localizer.frontend import TickInputs


class EkfWithLearned:
    def __init__(self, ekf: RobustEkf, learned, learned_cov_inflation: float = 2.0) -> None:
        self.ekf = ekf
        self.learned = learned
        self.inflation = learned_cov_inflation
        self.method = f"{ekf.method}+{learned.method}"

    def step(self, inputs: TickInputs) -> Estimate:
        g = self.learned.step(inputs)
        e = self.ekf.step(inputs)
        if e.status is Status.LOST or g.status is Status.LOST:
            return Estimate(e.t_ns, e.p_m, e.cov_m2, e.status, self.method, e.reason)
        accepted = self.ekf.fuse_position(g.p_m, g.cov_m2 * self.inflation)
        out = self.ekf.output(inputs.t_ns)
        reason = out.reason if accepted else "; ".join(x for x in (out.reason, f"{self.learned.method} output gated out") if x)
        return Estimate(out.t_ns, out.p_m, out.cov_m2, out.status, self.method, reason)
