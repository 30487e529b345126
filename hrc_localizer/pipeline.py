"""Offline localisation: a time-ordered record stream -> fixed-rate ticks -> estimates.

Ticks fall on `t0 + k * period` (t0 = first record time); before each tick every record with
`t_ns <= tick` is fed to the front end, so estimates depend only on data up to their own time. With an
integrity monitor (`hrc_localizer.integrity`) every record is also shown to it before the front end, and every
estimate passes through it.
"""
from __future__ import annotations

from typing import TYPE_CHECKING, Callable, Iterable, Iterator

from firmware_io.records import SensorRecord, TruthSample
from hrc_localizer.cell import Cell
from hrc_localizer.estimate import Estimate
from hrc_localizer.estimators import Estimator
from hrc_localizer.frontend import Frontend, FrontendParams, TickInputs

if TYPE_CHECKING:
    from hrc_localizer.integrity import IntegrityMonitor


def ticks(records: Iterable[SensorRecord], frontend: Frontend, rate_hz: float = 20.0,
          observe: Callable[[SensorRecord], None] | None = None) -> Iterator[TickInputs]:
    """One `TickInputs` per tick; `observe`, when given, sees every sensor record just before the front end."""
    period_ns = int(round(1e9 / rate_hz))
    next_tick: int | None = None
    for r in records:
        if isinstance(r, TruthSample):
            continue
        if next_tick is None:
            next_tick = r.t_ns
        while r.t_ns > next_tick:
            yield frontend.tick(next_tick)
            next_tick += period_ns
        if observe is not None:
            observe(r)
        frontend.feed(r)
    if next_tick is not None:
        yield frontend.tick(next_tick)


def localize(records: Iterable[SensorRecord], cell: Cell, estimator: Estimator, rate_hz: float = 20.0,
             frontend_params: FrontendParams = FrontendParams(), monitor: "IntegrityMonitor | None" = None) -> list[Estimate]:
    frontend = Frontend(cell, frontend_params)
    if monitor is None:
        return [estimator.step(inputs) for inputs in ticks(records, frontend, rate_hz)]
    return [monitor.step(inputs, estimator.step(inputs)) for inputs in ticks(records, frontend, rate_hz, monitor.observe)]
