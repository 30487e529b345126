"""Integrity monitoring of the hand estimate: checks that sit after any estimator and turn an estimate the
data cannot support into `degraded` or `lost`, with a reason and an inflated covariance.

One module per check: `volume` (position outside the cell), `stuck` (frozen sensor values), `innovation`
(ranges inconsistent with the estimate), `plausibility` (impossible values), `anchor_map` (a miswired
anchor map); `monitor` runs them all; `params` holds every threshold with its units and its physics.
"""
from hrc_localizer.integrity.monitor import IntegrityMonitor, worsened
from hrc_localizer.integrity.params import IntegrityParams
from hrc_localizer.integrity.report import CheckResult, IntegrityReport

__all__ = ["CheckResult", "IntegrityMonitor", "IntegrityParams", "IntegrityReport", "worsened"]
