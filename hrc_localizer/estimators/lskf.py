"""LS-KF: per-tick least-squares fixes filtered by a constant-velocity Kalman filter (the paper's KF
baseline [6]). The WLS fix and its covariance are the measurement; white-acceleration process noise."""
from __future__ import annotations

import numpy as np

from hrc_localizer.cell import Cell
from hrc_localizer.estimate import Estimate, Status
from hrc_localizer.estimators.wls import WlsEstimator
from hrc_localizer.frontend import TickInputs


class LsKfEstimator:
    method = "lskf"

    def __init__(self, cell: Cell, accel_sd_mps2: float = 1.0) -> None:
        self.ls = WlsEstimator(cell)
        self.q = accel_sd_mps2 ** 2
        self.x: np.ndarray | None = None  # [p (3), v (3)]
        self.P = np.eye(6)
        self.t_ns: int | None = None

    def step(self, inputs: TickInputs) -> Estimate:
        fix = self.ls.step(inputs)
        if self.x is not None:
            dt = (inputs.t_ns - self.t_ns) * 1e-9
            F = np.eye(6)
            F[:3, 3:] = np.eye(3) * dt
            G = np.vstack([np.eye(3) * 0.5 * dt * dt, np.eye(3) * dt])
            self.x = F @ self.x
            self.P = F @ self.P @ F.T + G @ G.T * self.q
        self.t_ns = inputs.t_ns
        if fix.status is Status.LOST:
            if self.x is None:
                return Estimate.lost(inputs.t_ns, self.method, fix.reason)
            return Estimate(inputs.t_ns, self.x[:3], self.P[:3, :3], Status.DEGRADED, self.method,
                            f"prediction only ({fix.reason})")
        if self.x is None:
            self.x = np.concatenate([fix.p_m, np.zeros(3)])
            self.P = np.diag(np.concatenate([np.diag(fix.cov_m2), np.ones(3)]))
        else:
            H = np.hstack([np.eye(3), np.zeros((3, 3))])
            S = H @ self.P @ H.T + fix.cov_m2
            K = self.P @ H.T @ np.linalg.inv(S)
            self.x = self.x + K @ (fix.p_m - H @ self.x)
            self.P = (np.eye(6) - K @ H) @ self.P
            self.P = 0.5 * (self.P + self.P.T)
        return Estimate(inputs.t_ns, self.x[:3], self.P[:3, :3], fix.status, self.method, fix.reason)
