"""The estimator output record and the status words every estimator reports."""
from __future__ import annotations

from dataclasses import dataclass
from enum import Enum

import numpy as np


class Status(str, Enum):
    """Estimator status, written to the estimate CSV and to MCAP as the lower-case word.

    ok        a 3D fix the estimator stands behind (covariance consistent)
    degraded  a fix with reduced support: stale or missing anchors, weak geometry, a filter reset, height
              without UWB support; the covariance is inflated accordingly
    lost      no fix: the position is the last known one (or NaN) and the covariance is huge;
              downstream must treat the hand as anywhere within its reach
    """

    OK = "ok"
    DEGRADED = "degraded"
    LOST = "lost"

    def __str__(self) -> str:
        return self.value


LOST_VARIANCE_M2 = 100.0  # (10 m)^2: "anywhere in the cell"


def _readonly(a: np.ndarray) -> np.ndarray:
    a = np.array(a, dtype=float)
    a.setflags(write=False)
    return a


@dataclass(frozen=True, eq=False)
class Estimate:
    """One localisation result at tick time `t_ns`: position `p_m` (3,), covariance `cov_m2` (3, 3) in m^2,
    world frame. `reason` says in words why the status is not ok (empty when ok).

    `protection_cov_m2` (3, 3, m^2, or None: `cov_m2`): the covariance the safety monitor sizes Z_d from,
    where an estimator knows that the tail of its error is heavier than `cov_m2` describes (the fused
    estimate: `fused.FusionParams.protection_covariance`). `cov_m2` stays the honest spread (its ellipse
    coverage is what the benchmarks score); the protection covariance is the integrity bound, in the
    sense of GNSS protection levels. The runtime's uncertainty calibration turns it into the monitor's
    covariance (`uncertainty.UncertaintyCalibration.apply`); the estimate CSV does not carry it."""

    t_ns: int
    p_m: np.ndarray
    cov_m2: np.ndarray
    status: Status
    method: str
    reason: str = ""
    protection_cov_m2: np.ndarray | None = None

    def __post_init__(self) -> None:
        object.__setattr__(self, "p_m", _readonly(self.p_m))
        object.__setattr__(self, "cov_m2", _readonly(self.cov_m2))
        if self.protection_cov_m2 is not None:
            object.__setattr__(self, "protection_cov_m2", _readonly(self.protection_cov_m2))

    @property
    def bound_cov_m2(self) -> np.ndarray:
        """The covariance Z_d is sized from: `protection_cov_m2` when the estimator gave one, else `cov_m2`."""
        return self.cov_m2 if self.protection_cov_m2 is None else self.protection_cov_m2

    @classmethod
    def lost(cls, t_ns: int, method: str, reason: str, last_p_m: np.ndarray | None = None) -> "Estimate":
        p = np.full(3, np.nan) if last_p_m is None else last_p_m
        return cls(t_ns, p, np.eye(3) * LOST_VARIANCE_M2, Status.LOST, method, reason)
