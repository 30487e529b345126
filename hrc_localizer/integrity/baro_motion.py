"""Barometric height against the IMU: does the height the estimator uses move with the hand?

Two MS5611 barometers with their `location` swapped in the device table (or their ports swapped) give
`H = 2 H_base - H_true`: the hand mirrored through the base barometer's height, with plausible pressures
and a confident covariance. Where the anchors are coplanar at the base barometer's height (the paper's
cell) the ranges fit the mirror image exactly, so no range check can see it (a task2 run: 1.8 m RMSE,
67 % of the monitor's ticks with the true hand outside Z_d, `ok` two thirds of the time).

The IMU on the tag sees the hand's vertical motion; the barometric height must move the same way. Both
are brought to the same band before they are compared: the IMU's gravity-free vertical acceleration
through two leaky integrators (time constant `band_tau_s`) is the height through two first-order
high-passes of that time constant, exactly (s^2 / (s + 1/tau)^2); a third high-pass on both removes the
constant an accelerometer bias leaves, and a low-pass (`smooth_tau_s`) on both takes out barometer noise.
Over an exponential window (`window_s`) the regression gain of the band-passed height on the IMU's and
their correlation are about +1 and +0.5..0.9 while the hand moves vertically (simulated tasks and the real
UTIL flight) and negative when the height moves against it. Judged only while the IMU's band-passed
motion exceeds `min_motion_m` (rms). A failure stands until a window shows the height clearly with the
hand (gain and correlation above the limits' mirror images): a miswiring does not heal while the hand
keeps still or moves too little to tell.
"""
from __future__ import annotations

import math

from hrc_localizer.estimate import Estimate, Status
from hrc_localizer.frontend import TickInputs
from hrc_localizer.height import MAX_RATE_GAP_S, HeightParams, VerticalSpeed
from hrc_localizer.integrity.params import BaroMotionParams
from hrc_localizer.integrity.report import CheckResult


class _Band:
    """Three first-order high-passes and a low-pass of one signal, per sample (EMA coefficients a_high,
    a_low). `first_stage` 2 runs only the last high-pass: for the IMU, whose two leaky integrators are the
    first two."""

    def __init__(self, first: float = 0.0) -> None:
        self.slow = [first, 0.0, 0.0]
        self.out = 0.0

    def step(self, x: float, a_high: float, a_low: float, first_stage: int = 0) -> float:
        for k in range(first_stage, 3):
            self.slow[k] += a_high * (x - self.slow[k])
            x -= self.slow[k]
        self.out += a_low * (x - self.out)
        return self.out


class BaroMotion:
    """The check (see module doc). Idle without an IMU or a barometric height."""

    name = "baro_motion"

    def __init__(self, params: BaroMotionParams = BaroMotionParams()) -> None:
        self.p = params
        self._vertical = VerticalSpeed(HeightParams())  # (its gravity direction when a log has no quaternion)
        self._restart()
        self._verdict: tuple[float, float] | None = None  # (gain, correlation) that failed, held

    def _restart(self, t_ns: int | None = None) -> None:
        """Filters from rest (at the start and after a gap in either stream); the statistics start again."""
        self._imu_ns: int | None = None
        self._height: tuple[int, _Band] | None = None
        self._v = self._x = 0.0
        self._x_band = _Band()
        self._started_ns = t_ns
        self._sii = self._shi = self._shh = self._n = 0.0

    def observe(self, record) -> None:
        pass

    def _imu(self, s) -> None:
        dt = 0.0 if self._imu_ns is None else (s.t_ns - self._imu_ns) * 1e-9
        a_z = self._vertical.vertical_accel(s, dt)
        if self._imu_ns is not None and not 0.0 < dt < MAX_RATE_GAP_S:
            self._restart(s.t_ns)
        self._imu_ns = s.t_ns
        if dt <= 0.0 or dt >= MAX_RATE_GAP_S:
            return
        leak = math.exp(-dt / self.p.band_tau_s)
        self._v = (self._v + a_z * dt) * leak
        self._x = (self._x + self._v * dt) * leak
        # the two leaky integrators are the band's first two high-passes (of the height): the rest follows
        self._x_band.step(self._x, 1.0 - leak, 1.0 - math.exp(-dt / self.p.smooth_tau_s), first_stage=2)

    def _baro(self, t_ns: int, z_m: float) -> None:
        if self._imu_ns is None:
            return
        if self._height is None:
            self._height = (t_ns, _Band(z_m))
            self._started_ns = t_ns if self._started_ns is None else self._started_ns
            return
        last_ns, band = self._height
        dt = (t_ns - last_ns) * 1e-9
        if not 0.0 < dt < MAX_RATE_GAP_S:
            self._restart(t_ns)
            return
        self._height = (t_ns, band)
        h = band.step(z_m, 1.0 - math.exp(-dt / self.p.band_tau_s), 1.0 - math.exp(-dt / self.p.smooth_tau_s))
        if (t_ns - self._started_ns) * 1e-9 < self.p.settle_s:
            return  # the filters' start transient
        x = self._x_band.out
        f = math.exp(-dt / self.p.window_s)
        self._sii, self._shi = f * self._sii + x * x, f * self._shi + h * x
        self._shh, self._n = f * self._shh + h * h, f * self._n + 1.0

    def step(self, inputs: TickInputs, estimate: Estimate, previous: Estimate | None) -> CheckResult:
        p = self.p
        events = sorted([(s.t_ns, 0, s) for s in inputs.new_imu] + [(h.t_ns, 1, h) for h in inputs.new_heights],
                        key=lambda e: (e[0], e[1]))
        for t_ns, kind, item in events:
            if kind == 0:
                self._imu(item)
            else:
                self._baro(t_ns, item.z_m)
        judged = (self._started_ns is not None and (inputs.t_ns - self._started_ns) * 1e-9 >= p.settle_s + p.window_s
                  and self._sii > 0.0 and self._shh > 0.0 and math.sqrt(self._sii / self._n) >= p.min_motion_m)
        if judged:
            gain, corr = self._shi / self._sii, self._shi / math.sqrt(self._sii * self._shh)
            if gain < p.max_gain and corr < p.max_correlation:
                self._verdict = (gain, corr)
            elif gain > -p.max_gain and corr > -p.max_correlation:  # clearly with the hand: wired right
                self._verdict = None
        if self._verdict is None:  # the statistic: the regression gain so far (judged or not yet)
            return CheckResult.passed(self.name, self._shi / self._sii if self._sii > 0.0 else math.nan, p.max_gain, "")
        gain, corr = self._verdict
        return CheckResult(self.name, Status.LOST, gain, p.max_gain, "",
                           f"the barometric height moves against the IMU (gain {gain:+.2f}, correlation "
                           f"{corr:+.2f} over {p.window_s:g} s of vertical motion): tag and base barometers "
                           "swapped (their `location` in the device table, or their ports)?")
