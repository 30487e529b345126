"""What one check says about one tick, and the per-tick report of all checks."""
from __future__ import annotations

import math
from dataclasses import dataclass

from hrc_localizer.estimate import Status

_SEVERITY = {Status.OK: 0, Status.DEGRADED: 1, Status.LOST: 2}


def worst(*statuses: Status) -> Status:
    return max(statuses, key=_SEVERITY.__getitem__, default=Status.OK)


@dataclass(frozen=True)
class CheckResult:
    """One check's verdict at one tick.

    `value` is the check's statistic in `unit` (NaN when there was nothing to judge) and `limit` the value at
    which it fails. A failing check asks for the covariance to be multiplied by `cov_scale` and/or to get
    `var_add_m2` added on every axis; the monitor applies the largest request of all failing checks.
    `z_var_add_m2` is a request to widen the vertical variance alone that a check may make while it passes
    (evidence that z is less certain than the estimator says, short of a fault); the largest one is applied
    at every tick, whatever the status.
    """

    name: str
    status: Status
    value: float
    limit: float
    unit: str
    reason: str = ""
    cov_scale: float = 1.0
    var_add_m2: float = 0.0
    z_var_add_m2: float = 0.0

    @classmethod
    def passed(cls, name: str, value: float, limit: float, unit: str) -> "CheckResult":
        return cls(name, Status.OK, value, limit, unit)

    @classmethod
    def idle(cls, name: str, limit: float, unit: str) -> "CheckResult":
        """Nothing to judge at this tick (no data of that kind)."""
        return cls(name, Status.OK, math.nan, limit, unit)

    @property
    def failed(self) -> bool:
        return self.status is not Status.OK


@dataclass(frozen=True)
class IntegrityReport:
    """Every check's result at tick `t_ns`; `status` is the worst of them (ok when all passed)."""

    t_ns: int
    checks: tuple[CheckResult, ...]

    @property
    def status(self) -> Status:
        return worst(*(c.status for c in self.checks))

    @property
    def failed(self) -> tuple[CheckResult, ...]:
        return tuple(c for c in self.checks if c.failed)

    @property
    def reason(self) -> str:
        return "; ".join(c.reason for c in self.failed)

    @property
    def z_var_add_m2(self) -> float:
        """The largest vertical widening any check asks for (m^2; 0 when none does)."""
        return max((c.z_var_add_m2 for c in self.checks), default=0.0)

    def check(self, name: str) -> CheckResult:
        for c in self.checks:
            if c.name == name:
                return c
        raise KeyError(name)
