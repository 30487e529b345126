"""The recommended estimator with a learned model: the robust EKF with the Geo-LSTM's output fused into its
state as a 3D position measurement, guarded.

The network sees the same ranges the filter already used, so its errors are correlated with the filter's:
its covariance is inflated by `learned_cov_inflation` (4) before fusion (chosen on simulator seeds 50-52,
used neither for training nor for the benchmark: of 3, 4 and 6, the factor whose 95 % coverage came
closest to 0.95 on both the drill tasks and the arm trajectories: 0.955 and 0.957). A network outside its training
distribution (a trajectory unlike the training tasks) must not drag the filter away from its ranges (with a
99.9 % gate it did: 1.7 m off on a synthetic circle, rejecting its own ranges and accepting more of the
biased output), so the output is fused only when it lies inside the 95 % gate of the filter's prediction
(chi-square 3 dof, 7.81) and the filter is healthy (at most `max_reject_fraction` of its ranges rejected in
the last second); otherwise the filter runs on its own and says so.
"""
from __future__ import annotations


from hrc_localizer.estimate import Estimate, Status
from hrc_localizer.estimators.robust_ekf import RobustEkf
from hrc_localizer.frontend import TickInputs


class EkfWithLearned:
    def __init__(self, ekf: RobustEkf, learned, learned_cov_inflation: float = 4.0, gate_chi2: float = 7.81,
                 max_reject_fraction: float = 0.15) -> None:
        self.ekf = ekf
        self.learned = learned
        self.inflation = learned_cov_inflation
        self.gate_chi2 = gate_chi2
        self.max_reject_fraction = max_reject_fraction
        self.method = f"{ekf.method}+{learned.method}"

    def step(self, inputs: TickInputs) -> Estimate:
        g = self.learned.step(inputs)
        e = self.ekf.step(inputs)
        note = ""
        if e.status is not Status.LOST and g.status is not Status.LOST:
            if self.ekf.recent_reject_fraction(inputs.t_ns) > self.max_reject_fraction:
                note = f"{self.learned.method} not used: the filter is rejecting ranges"
            elif self.ekf.fuse_position(g.p_m, g.cov_m2 * self.inflation, self.gate_chi2):
                e = self.ekf.estimate_now(inputs.t_ns)
            else:
                note = f"{self.learned.method} output outside the filter's 95 % gate: not used"
        reason = "; ".join(x for x in (e.reason, note) if x)
        return Estimate(e.t_ns, e.p_m, e.cov_m2, e.status, self.method, reason)
