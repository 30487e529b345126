"""Stuck values: sensor readings frozen for longer than their noise makes possible.

A reading with white noise of sd sigma, quantised with step q << sigma, repeats bit-identically with
probability q f(x) per sample, at most q / (sqrt(2 pi) sigma) (the density's peak). The chance of k
identical readings in a row is then at most p1^(k-1) / sqrt(k) (the integral of f^k), for a tag at rest:
motion only makes repeats rarer. Streams that are independent (the ranges of different anchors, the axes of
an IMU) multiply. A run is called stuck when its probability falls below 10^`log10_p_max`:

- UWB range, q = 1 cm, sigma = 5 cm: p1 = 0.080 (1.1 decades a repeat): one anchor after 9 identical
  reports, four anchors repeating together after 3 identical frames (9.7 decades);
- JY901 acceleration, three axes (16 g in int16, MPU-9250 noise over 20 Hz): 2.5 decades a repeat, 5 identical samples;
- MS5611, q = 1 Pa, sigma = 1.2 Pa: 0.48 decades a repeat, 19 identical samples.

The measured repeat rates on real logs match: the RCV ranges (1 cm steps) repeat 5-6 % of the time, never
more than 3 times; the UTIL IMU never repeats all three acceleration axes.
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Hashable, Sequence

from firmware_io.records import BaroSample
from hrc_localizer.cell import Cell
from hrc_localizer.estimate import Estimate, Status
from hrc_localizer.frontend import TickInputs
from hrc_localizer.integrity.params import StuckParams
from hrc_localizer.integrity.report import CheckResult

SQRT_2PI = math.sqrt(2.0 * math.pi)
MIN_ANCHORS_FOR_A_FIX = 3


def log10_repeat_probability(resolution: float, noise_sd: float) -> float:
    """log10 of the largest chance that a quantised noisy reading equals the previous one (<= 0)."""
    return min(0.0, math.log10(resolution / (SQRT_2PI * noise_sd)))


def log10_run_probability(k: int, log10_p1: float) -> float:
    """log10 of the largest chance of k identical readings in a row."""
    return (k - 1) * log10_p1 - 0.5 * math.log10(k) if k > 1 else 0.0


@dataclass
class Run:
    """The current run of identical readings of one stream: value, length, first and last time."""

    value: Hashable
    length: int
    start_ns: int
    last_ns: int

    def feed(self, value: Hashable, t_ns: int) -> None:
        if value == self.value:
            self.length += 1
        else:
            self.value, self.length, self.start_ns = value, 1, t_ns
        self.last_ns = t_ns


class RunTracker:
    """Runs of identical readings per stream key."""

    def __init__(self) -> None:
        self.runs: dict[str, Run] = {}

    def feed(self, key: str, value: Hashable, t_ns: int) -> None:
        run = self.runs.get(key)
        if run is None:
            self.runs[key] = Run(value, 1, t_ns, t_ns)
        else:
            run.feed(value, t_ns)

    def repeating(self, keys: Sequence[str] | None = None) -> dict[str, Run]:
        keys = self.runs if keys is None else keys
        return {k: self.runs[k] for k in keys if k in self.runs and self.runs[k].length > 1}


def _frozen_var_m2(runs, t_ns: int, speed_mps: float) -> float:
    """A frozen input hides the hand's motion since the run began: the hand may have moved at full speed."""
    return (speed_mps * max(t_ns - min(r.start_ns for r in runs), 0) * 1e-9) ** 2


class StuckRanges:
    """Ranges of one or more anchors repeating bit-identically. Judged on the front end's accepted ranges;
    a stream of impossible frozen values is the range-rejection check's."""

    name = "stuck_ranges"

    def __init__(self, cell: Cell, params: StuckParams = StuckParams(), max_age_s: float = 0.5) -> None:
        self.p = params
        self.max_age_ns = int(max_age_s * 1e9)
        self.log10_p1 = {a.id: log10_repeat_probability(params.range_resolution_m,
                                                         min(a.range_sd_m, params.range_noise_sd_m))
                         for a in cell.anchors}
        self.runs = RunTracker()

    def observe(self, record) -> None:
        pass

    def step(self, inputs: TickInputs, estimate: Estimate, previous: Estimate | None) -> CheckResult:
        for o in inputs.new_ranges:
            self.runs.feed(o.anchor_id, o.range_m, o.t_ns)
        fresh = [a for a, r in self.runs.runs.items() if inputs.t_ns - r.last_ns <= self.max_age_ns]
        stuck = self.runs.repeating(fresh)
        log10_p = sum(log10_run_probability(r.length, self.log10_p1[a]) for a, r in stuck.items())
        limit = self.p.log10_p_max
        if log10_p > limit:
            return CheckResult.passed(self.name, log10_p, limit, "log10 p")
        live = len(fresh) - len(stuck)
        status = Status.LOST if live < MIN_ANCHORS_FOR_A_FIX else Status.DEGRADED
        names = ", ".join(f"{a} x{r.length}" for a, r in sorted(stuck.items()))
        return CheckResult(self.name, status, log10_p, limit, "log10 p",
                           f"ranges frozen ({names} identical reports, p = 1e{log10_p:.0f}); {live} live anchors",
                           var_add_m2=_frozen_var_m2(stuck.values(), inputs.t_ns, self.p.hand_speed_mps))


class StuckImu:
    """IMU samples whose three acceleration axes repeat bit-identically. The gyro is left out: a JY901's
    zero-rate auto-calibration can hold it at exactly zero while the hand rests."""

    name = "stuck_imu"

    def __init__(self, params: StuckParams = StuckParams()) -> None:
        self.p = params
        self.log10_p1 = 3 * log10_repeat_probability(params.acc_resolution_mps2, params.acc_noise_sd_mps2)
        self.runs = RunTracker()

    def observe(self, record) -> None:
        pass

    def step(self, inputs: TickInputs, estimate: Estimate, previous: Estimate | None) -> CheckResult:
        for s in inputs.new_imu:
            self.runs.feed("imu", s.acc_mps2, s.t_ns)
        run = self.runs.runs.get("imu")
        limit = self.p.log10_p_max
        if run is None:
            return CheckResult.idle(self.name, limit, "log10 p")
        log10_p = log10_run_probability(run.length, self.log10_p1)
        if log10_p > limit:
            return CheckResult.passed(self.name, log10_p, limit, "log10 p")
        return CheckResult(self.name, Status.DEGRADED, log10_p, limit, "log10 p",
                           f"IMU frozen ({run.length} identical samples, p = 1e{log10_p:.0f})",
                           var_add_m2=_frozen_var_m2([run], inputs.t_ns, self.p.hand_speed_mps))


class StuckBaro:
    """Barometer pressures repeating bit-identically, per barometer. Needs the raw records (`observe`): the
    front end hands on only referenced heights, which move with the base barometer's average."""

    name = "stuck_baro"

    def __init__(self, params: StuckParams = StuckParams()) -> None:
        self.p = params
        self.log10_p1 = log10_repeat_probability(params.pressure_resolution_pa, params.pressure_noise_sd_pa)
        self.runs = RunTracker()

    def observe(self, record) -> None:
        if isinstance(record, BaroSample):
            self.runs.feed(record.location, record.pressure_pa, record.t_ns)

    def step(self, inputs: TickInputs, estimate: Estimate, previous: Estimate | None) -> CheckResult:
        limit = self.p.log10_p_max
        if not self.runs.runs:
            return CheckResult.idle(self.name, limit, "log10 p")
        probs = {k: log10_run_probability(r.length, self.log10_p1) for k, r in self.runs.runs.items()}
        key = min(probs, key=probs.__getitem__)
        if probs[key] > limit:
            return CheckResult.passed(self.name, probs[key], limit, "log10 p")
        run = self.runs.runs[key]
        return CheckResult(self.name, Status.DEGRADED, probs[key], limit, "log10 p",
                           f"{key} barometer frozen ({run.length} identical pressures, p = 1e{probs[key]:.0f})",
                           var_add_m2=_frozen_var_m2([run], inputs.t_ns, self.p.hand_speed_mps))
