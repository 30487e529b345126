"""Physically impossible values: a non-finite estimate, a window of impossible ranges, IMU readings beyond
the sensor's range or a hand's strength, barometer pressures no room has and heights no cell allows."""
from __future__ import annotations

import math
from collections import deque

import numpy as np

from firmware_io.records import BaroSample
from hrc_localizer.estimate import Estimate, Status
from hrc_localizer.frontend import TickInputs
from hrc_localizer.height import pressure_to_height_m
from hrc_localizer.integrity.params import BaroParams, ImuParams, RangeRejectParams
from hrc_localizer.integrity.report import CheckResult

# A covariance eigenvalue below -this x its largest one is not rounding: the matrix is not a covariance.
PSD_TOLERANCE = 1e-9


class FiniteEstimate:
    """An estimate that calls itself ok or degraded must have a finite position and a covariance."""

    name = "finite_estimate"

    def observe(self, record) -> None:
        pass

    def step(self, inputs: TickInputs, estimate: Estimate, previous: Estimate | None) -> CheckResult:
        if estimate.status is Status.LOST:
            return CheckResult.idle(self.name, 0.0, "bad values")
        p, cov = estimate.p_m, estimate.cov_m2
        bad = int(np.count_nonzero(~np.isfinite(p)) + np.count_nonzero(~np.isfinite(cov)))
        if bad:
            return CheckResult(self.name, Status.LOST, float(bad), 0.0, "bad values",
                               f"estimate not finite (position {p.tolist()})")
        eig = np.linalg.eigvalsh(0.5 * (cov + cov.T))
        if eig[0] < -PSD_TOLERANCE * max(abs(float(eig[-1])), 1.0):
            return CheckResult(self.name, Status.LOST, 1.0, 0.0, "bad values",
                               f"covariance not positive semi-definite (eigenvalue {eig[0]:.3g} m^2)")
        return CheckResult.passed(self.name, 0.0, 0.0, "bad values")


class RangeRejects:
    """Impossible ranges (dropped by the front end: negative, zero, beyond the cell, NaN) that cannot be the
    0.1-1 % of gross outliers real UWB has: `min_count` in a row with none accepted in between, or most of
    a window. Either way the ranging is broken: `lost`."""

    name = "impossible_ranges"

    def __init__(self, params: RangeRejectParams = RangeRejectParams()) -> None:
        self.p = params
        self._window: deque[tuple[int, int, int]] = deque()  # (tick t_ns, rejected, accepted)
        self._in_a_row = 0  # impossible ranges since the last tick with an accepted one

    def observe(self, record) -> None:
        pass

    def step(self, inputs: TickInputs, estimate: Estimate, previous: Estimate | None) -> CheckResult:
        p = self.p
        accepted = len(inputs.new_ranges)
        self._in_a_row = inputs.rejected_ranges if accepted else self._in_a_row + inputs.rejected_ranges
        self._window.append((inputs.t_ns, inputs.rejected_ranges, accepted))
        horizon = inputs.t_ns - int(p.window_s * 1e9)
        while self._window[0][0] <= horizon:
            self._window.popleft()
        rejected = sum(r for _, r, _ in self._window)
        total = rejected + sum(a for _, _, a in self._window)
        fraction = rejected / total if total else 0.0
        if self._in_a_row >= p.min_count and not accepted:
            why = f"the last {self._in_a_row} ranges impossible"
        elif rejected >= p.min_count and fraction >= p.lost_fraction:
            why = f"{rejected} of {total} ranges in the last {p.window_s:g} s impossible"
        else:
            return CheckResult.passed(self.name, fraction, p.lost_fraction, "fraction")
        return CheckResult(self.name, Status.LOST, fraction, p.lost_fraction, "fraction",
                           f"{why} (negative, zero, beyond the cell or not a number)")


def _norm(v) -> float:
    return math.sqrt(sum(x * x for x in v))


def _summary(what: str, problems: list[str]) -> str:
    """The first problem in words, and how many more there were."""
    more = f" (+{len(problems) - 1} more)" if len(problems) > 1 else ""
    return f"{what} impossible: {problems[0]}{more}"


class ImuPlausibility:
    """IMU samples the sensor cannot produce (beyond full scale, not finite, a non-unit quaternion) or a hand
    cannot (more than ~5 g sustained)."""

    name = "imu_values"

    def __init__(self, params: ImuParams = ImuParams()) -> None:
        self.p = params
        self._acc: deque[tuple[int, float]] = deque()  # (t_ns, |specific force|)
        self._newest_problem = ""  # the newest sample's problem: it stands until the next sample

    def observe(self, record) -> None:
        pass

    def _sample_problem(self, s) -> str:
        p = self.p
        values = list(s.acc_mps2) + list(s.gyro_radps or ()) + list(s.quat_wxyz or ())
        if not all(math.isfinite(v) for v in values):
            return "IMU sample not finite"
        acc_max = p.acc_full_scale_mps2 * (1 + p.full_scale_tolerance)
        if max(abs(a) for a in s.acc_mps2) > acc_max:
            return f"acceleration {max(abs(a) for a in s.acc_mps2):.4g} m/s^2 beyond the sensor's {p.acc_full_scale_mps2:.0f}"
        if s.gyro_radps is not None and max(abs(g) for g in s.gyro_radps) > p.gyro_full_scale_radps * (1 + p.full_scale_tolerance):
            return f"angular rate {max(abs(g) for g in s.gyro_radps):.4g} rad/s beyond the sensor's {p.gyro_full_scale_radps:.1f}"
        if s.quat_wxyz is not None and abs(_norm(s.quat_wxyz) - 1.0) > p.quat_norm_tol:
            return f"attitude quaternion of norm {_norm(s.quat_wxyz):.4g}"
        return ""

    def step(self, inputs: TickInputs, estimate: Estimate, previous: Estimate | None) -> CheckResult:
        p = self.p
        problems = [x for x in (self._sample_problem(s) for s in inputs.new_imu) if x]
        if inputs.new_imu:
            self._newest_problem = self._sample_problem(inputs.new_imu[-1])
        elif self._newest_problem:
            problems.append(self._newest_problem)
        for s in inputs.new_imu:
            if all(math.isfinite(a) for a in s.acc_mps2):
                self._acc.append((s.t_ns, _norm(s.acc_mps2)))
        horizon = inputs.t_ns - int(p.hand_acc_window_s * 1e9)
        while self._acc and self._acc[0][0] <= horizon:
            self._acc.popleft()
        mean_acc = sum(a for _, a in self._acc) / len(self._acc) if self._acc else math.nan
        if mean_acc > p.hand_acc_max_mps2:
            problems.append(f"mean specific force {mean_acc:.4g} m/s^2 over {p.hand_acc_window_s:g} s: no hand sustains that")
        if not problems:
            return CheckResult.passed(self.name, mean_acc, p.hand_acc_max_mps2, "m/s^2")
        return CheckResult(self.name, Status.DEGRADED, mean_acc, p.hand_acc_max_mps2, "m/s^2", _summary("IMU", problems))


class BaroPlausibility:
    """Barometer values no room produces: a pressure outside the plausible indoor range or a jump between two
    samples faster than the barometer can move (raw records, `observe`), and a referenced tag height outside
    the cell's height range (the front end's raw heights: the tag/base difference is impossible)."""

    name = "baro_values"

    def __init__(self, z_range_m: tuple[float, float], params: BaroParams = BaroParams()) -> None:
        self.p = params
        self.z_lo_m = z_range_m[0] - params.height_allowance_m
        self.z_hi_m = z_range_m[1] + params.height_allowance_m
        self._last: dict[str, tuple[int, float]] = {}  # location -> (t_ns, barometric height m)
        self._jump: tuple[int, str] | None = None      # the newest jump (t_ns, what): held `jump_hold_s`
        self._out_of_range: dict[str, str] = {}        # location -> the newest pressure's problem
        self._newest_z_m: float | None = None          # the newest raw tag height

    def observe(self, record) -> None:
        if not isinstance(record, BaroSample):
            return
        p, loc, pa = self.p, record.location, record.pressure_pa
        if not (p.pressure_min_pa <= pa <= p.pressure_max_pa):  # NaN fails too
            self._out_of_range[loc] = f"{loc} pressure {pa:.6g} Pa outside {p.pressure_min_pa:.0f}-{p.pressure_max_pa:.0f}"
            return
        self._out_of_range.pop(loc, None)
        h = pressure_to_height_m(pa)
        last = self._last.get(loc)
        self._last[loc] = (record.t_ns, h)
        if last is None:
            return
        dt_s = max(record.t_ns - last[0], 0) * 1e-9
        speed = p.tag_speed_mps if loc == "tag" else 0.0
        step, allowed = abs(h - last[1]), speed * dt_s + p.step_allowance_m
        if step > allowed:
            self._jump = (record.t_ns, f"{loc} barometer jumped {h - last[1]:+.2f} m in {dt_s * 1e3:.0f} ms")

    def step(self, inputs: TickInputs, estimate: Estimate, previous: Estimate | None) -> CheckResult:
        problems = list(self._out_of_range.values())
        if self._jump is not None and (inputs.t_ns - self._jump[0]) * 1e-9 < self.p.jump_hold_s:
            problems.append(self._jump[1])
        if inputs.new_heights:
            self._newest_z_m = inputs.new_heights[-1].z_m
        excess = 0.0
        z = self._newest_z_m
        if z is not None:
            excess = max(self.z_lo_m - z, z - self.z_hi_m, 0.0) if math.isfinite(z) else math.inf
            if excess > 0.0:
                problems.append(f"tag height {z:.2f} m outside the cell's {self.z_lo_m:.2f}-{self.z_hi_m:.2f} m")
        if not problems:
            return CheckResult.passed(self.name, excess, 0.0, "m")
        return CheckResult(self.name, Status.DEGRADED, excess, 0.0, "m", _summary("barometer", problems))
