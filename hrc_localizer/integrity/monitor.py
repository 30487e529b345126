"""The integrity monitor: sits after any estimator and worsens what the data cannot support.

`IntegrityMonitor.check(inputs, estimate)` runs every check and returns the estimate (the same object when
all pass) and the tick's `IntegrityReport`; `step` returns the estimate alone. `observe(record)` takes every
parsed sensor record before the front end sees it (the runtime and `pipeline.localize` call it): the raw
barometer pressures are only visible there. No clock, no randomness: a replay reproduces it exactly.
"""
from __future__ import annotations

import dataclasses

import numpy as np

from firmware_io.records import SensorRecord
from hrc_localizer.cell import Cell
from hrc_localizer.estimate import LOST_VARIANCE_M2, Estimate, Status
from hrc_localizer.frontend import FrontendParams, TickInputs
from hrc_localizer.integrity.anchor_map import AnchorMapCheck
from hrc_localizer.integrity.baro_motion import BaroMotion
from hrc_localizer.integrity.height_fit import HeightFit
from hrc_localizer.integrity.innovation import RangeInnovation
from hrc_localizer.integrity.params import IntegrityParams
from hrc_localizer.integrity.plausibility import BaroPlausibility, FiniteEstimate, ImuPlausibility, RangeRejects
from hrc_localizer.integrity.report import IntegrityReport, worst
from hrc_localizer.integrity.stuck import StuckBaro, StuckImu, StuckRanges
from hrc_localizer.integrity.volume import Box, CellVolume, VolumeCheck


def worsened(estimate: Estimate, report: IntegrityReport, params: IntegrityParams) -> Estimate:
    """The estimate with the report's status, reason and covariance inflation applied: `lost` adds the
    "anywhere in the cell" variance; `degraded` scales the covariance by the largest request and adds the
    largest requested variance, at least `degraded_sd_add_m`^2, on every axis. The vertical widening any
    check asks for is added to the z variance in every case."""
    failed = report.failed
    status = worst(estimate.status, report.status)

    def inflated(cov: np.ndarray) -> np.ndarray:
        cov = cov if np.all(np.isfinite(cov)) else np.zeros((3, 3))
        if status is Status.LOST:
            cov = cov + np.eye(3) * LOST_VARIANCE_M2
        else:
            scale = max(c.cov_scale for c in failed)
            add = max(max(c.var_add_m2 for c in failed), params.degraded_sd_add_m ** 2)
            cov = cov * scale + np.eye(3) * add
        return _widened_z(cov, report.z_var_add_m2)

    if status is Status.LOST:  # a lost hand is anywhere: no protection bound beyond that
        estimate = dataclasses.replace(estimate, protection_cov_m2=None)
    reason = "; ".join(r for r in (estimate.reason, "integrity: " + report.reason) if r)
    return _with_covariances(estimate, inflated, status=status, reason=reason)


def _with_covariances(estimate: Estimate, transform, **changes) -> Estimate:
    """`estimate` with `transform` applied alike to its covariance and, when it has one, its protection
    covariance (and any other field `changes` names)."""
    protection = estimate.protection_cov_m2
    return dataclasses.replace(estimate, cov_m2=transform(estimate.cov_m2),
                               protection_cov_m2=None if protection is None else transform(protection), **changes)


def _widened_z(cov_m2: np.ndarray, z_var_add_m2: float) -> np.ndarray:
    if z_var_add_m2 <= 0.0:
        return cov_m2
    cov = np.array(cov_m2, dtype=float)
    cov[2, 2] += z_var_add_m2
    return cov


class IntegrityMonitor:
    """`volume`: where the hand can be, (min_m, max_m) corners of a box; None: the cell's `[room]` box, or
    without one the anchors' hull plus a margin."""

    def __init__(self, cell: Cell, params: IntegrityParams = IntegrityParams(), volume: Box | None = None,
                 frontend_params: FrontendParams = FrontendParams()) -> None:
        self.params = params
        if volume is None and cell.room is not None:
            volume = (cell.room.min_m, cell.room.max_m)
        cell_volume = CellVolume(cell, params.volume, volume)
        self.checks = (
            FiniteEstimate(),
            VolumeCheck(cell_volume, params.volume),
            RangeRejects(params.range_reject),
            StuckRanges(cell, params.stuck, frontend_params.max_range_age_s),
            StuckImu(params.stuck),
            StuckBaro(params.stuck),
            ImuPlausibility(params.imu),
            BaroPlausibility(cell_volume.z_range_m, params.baro),
            RangeInnovation(cell, params.innovation),
            AnchorMapCheck(cell, params.anchor_map, params.innovation.unmodelled_sd_m),
        ) + ((BaroMotion(params.baro_motion),) if params.baro_motion.enabled else ()) + (
            (HeightFit(cell, params.height_fit, params.innovation.unmodelled_sd_m),) if params.height_fit.enabled else ())
        self._previous: Estimate | None = None

    def observe(self, record: SensorRecord) -> None:
        for c in self.checks:
            c.observe(record)

    def check(self, inputs: TickInputs, estimate: Estimate) -> tuple[Estimate, IntegrityReport]:
        report = IntegrityReport(inputs.t_ns, tuple(c.step(inputs, estimate, self._previous) for c in self.checks))
        self._previous = estimate
        if report.status is Status.OK:
            z_add = report.z_var_add_m2
            if z_add <= 0.0:
                return estimate, report
            return _with_covariances(estimate, lambda cov: _widened_z(cov, z_add)), report
        return worsened(estimate, report, self.params), report

    def step(self, inputs: TickInputs, estimate: Estimate) -> Estimate:
        return self.check(inputs, estimate)[0]
