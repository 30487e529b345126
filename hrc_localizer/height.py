"""Tag height from barometers and the IMU (paper eq. 1-4 with errata 1-2, docs/errata.md).

- eq. (1), corrected: `h = T0/L * (1 - (P/P0)^(R L / (g M)))` (the printed P0/P gives negative heights).
- eq. (2): dynamic EMA on the tag barometer; the fast weight is used when |v_z| > `v_threshold_mps`
  (errata 2: a measured v_z is never exactly 0 and can be negative).
- eq. (3): fixed-weight EMA on the base barometer.
- eq. (4): `H_tag = h_tag - h_base + H_base` (the pressure drift common to both barometers cancels).
- single-barometer mode: `H_tag = h_tag - h_tag(first second) + start_height_m`.

The paper's weights are per sample at its 20 Hz barometer rate; for other rates they are converted to the
same time constant (`w' = 1 - (1 - w)^(dt / 50 ms)`), so a 50 Hz barometer is filtered as the paper's.

v_z (errata 2: the JY901 reports no velocity) is estimated by `VerticalSpeed`: the gravity-removed vertical
specific force (world frame through the IMU quaternion when the log has one; otherwise along the
low-pass-filtered gravity direction) is leaky-integrated and pulled toward the barometric height rate
by a complementary gain. Without an IMU the same filter runs on the barometric rate alone (the documented
fallback): it responds later, so the EMA switches to the fast weight about 0.5 s later than with an IMU.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from firmware_io.records import BaroSample, ImuSample

# International standard atmosphere (errata 1, docs/errata.md)
T0_K = 288.15
LAPSE_K_PER_M = 0.0065
R_J_PER_MOL_K = 8.3144598
G_MPS2 = 9.80665
M_KG_PER_MOL = 0.0289644
P0_PA = 101325.0
BARO_EXPONENT = R_J_PER_MOL_K * LAPSE_K_PER_M / (G_MPS2 * M_KG_PER_MOL)  # 0.1902664 (often quoted as 0.190263)

MS5611_TEMP_RANGE_C = (-40.0, 85.0)  # operating range: a temperature outside it is not air
NOISE_AVG_WEIGHT = 0.005             # weight of one sample in the online raw-noise variance average
NOISE_CLIP_FACTOR = 25.0             # one sample enters that average clipped to this multiple (a 5 sd jump)
NOISE_FLOOR_VAR_M2 = 1e-4            # the raw-noise variance never drops below (1 cm)^2
MAX_EMA_STEP_FACTOR = 10.0           # an EMA step longer than this many reference periods is clipped
MIN_EMA_STEP_S = 1e-4                # ... and one shorter than this
MAX_RATE_GAP_S = 0.5                 # IMU / barometer samples further apart do not update v_z
MIN_GRAVITY_NORM_MPS2 = 1e-6         # a low-passed gravity shorter than this gives no direction


def pressure_to_height_m(pressure_pa: float, p0_pa: float = P0_PA) -> float:
    """Height above the reference pressure level, metres (positive when pressure_pa < p0_pa)."""
    return T0_K / LAPSE_K_PER_M * (1.0 - (pressure_pa / p0_pa) ** BARO_EXPONENT)


def height_to_pressure_pa(height_m: float, p0_pa: float = P0_PA) -> float:
    """Inverse of `pressure_to_height_m`."""
    return p0_pa * (1.0 - height_m * LAPSE_K_PER_M / T0_K) ** (1.0 / BARO_EXPONENT)


@dataclass(frozen=True)
class HeightParams:
    """Height fusion parameters. Weights are per 20 Hz sample as in the paper (eq. 2-3)."""

    w_fast: float = 0.2
    w_slow: float = 0.05
    w_base: float = 0.05
    v_threshold_mps: float = 0.15      # |v_z| above this: the tag is moving vertically (fast weight)
    lag_window_s: float = 2.0          # averaging time of the EMA residuals that measure its lag
    lag_significance: float = 2.0      # a residual excess beyond this many sd of its estimate is lag
    reference_period_s: float = 0.05   # the paper's 20 Hz barometer period the weights are defined for
    start_window_s: float = 1.0        # single-barometer mode: averaging window for the height reference
    raw_noise_sd_m: float = 0.10       # prior for one raw barometric height sample; refined online
    single_baro_drift_mps: float = 0.002  # unmodelled indoor pressure drift (single-barometer mode), m/s
    dual_offset_sd_m: float = 0.05     # offset between the two barometers after zeroing them side by side
    dynamic: bool = True               # False: fixed w_slow EMA (the plain reference)
    # v_z estimator
    gravity_tau_s: float = 2.0         # low-pass of the gravity direction (no quaternion)
    vz_leak_tau_s: float = 2.0         # leaky integration of vertical acceleration
    vz_baro_tau_s: float = 1.0         # complementary pull toward the barometric height rate
    baro_rate_w: float = 0.3           # EMA weight of the height used for the barometric rate


@dataclass(frozen=True)
class HeightEstimate:
    """Fused tag height (world z, m) with its variance (m^2) and the vertical speed estimate (m/s)."""

    t_ns: int
    z_m: float
    var_m2: float
    vz_mps: float
    mode: str  # "dual" or "single"


@dataclass(frozen=True)
class RawHeight:
    """One tag barometer sample turned into a world height with the same reference as the fused height
    (base EMA subtracted, or the single-barometer start reference), unfiltered. For filters that model the
    barometer themselves."""

    t_ns: int
    z_m: float
    sd_m: float


def ema_weight(w_per_reference: float, dt_s: float, reference_period_s: float) -> float:
    """The per-sample EMA weight that gives the same time constant as `w_per_reference` at the paper's
    sample period, for a sample interval of `dt_s`."""
    dt_s = min(max(dt_s, MIN_EMA_STEP_S), MAX_EMA_STEP_FACTOR * reference_period_s)
    return 1.0 - (1.0 - w_per_reference) ** (dt_s / reference_period_s)


class Ema:
    """An exponential moving average with a variable weight; also tracks the variance of its output for
    white input noise of variance `noise_var` (recursion var' = (1-w)^2 var + w^2 noise_var)."""

    def __init__(self) -> None:
        self.value: float | None = None
        self.var = 0.0

    def update(self, x: float, w: float, noise_var: float) -> float:
        if self.value is None:
            self.value, self.var = x, noise_var
        else:
            self.value = w * x + (1.0 - w) * self.value
            self.var = (1.0 - w) ** 2 * self.var + w * w * noise_var
        return self.value


def specific_force_world(s: ImuSample) -> np.ndarray:
    """The sample's specific force (m/s^2) rotated into the world frame by its attitude quaternion (sensor
    to world; the sample must have one): about (0, 0, +g) at rest."""
    w, x, y, z = s.quat_wxyz
    rot = np.array([[1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
                    [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
                    [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)]])
    return rot @ np.asarray(s.acc_mps2, dtype=float)


class VerticalSpeed:
    """Vertical speed estimate v_z (m/s) from IMU vertical acceleration and barometric height rate."""

    def __init__(self, params: HeightParams) -> None:
        self.p = params
        self.vz_mps = 0.0
        self._gravity: np.ndarray | None = None
        self._last_imu_ns: int | None = None
        self._rate_ema = Ema()
        self._last_baro: tuple[int, float] | None = None

    def vertical_accel(self, s: ImuSample, dt_s: float) -> float:
        """Gravity-removed vertical acceleration (m/s^2, world up)."""
        return self.dynamic_accel(s, dt_s)[1]

    def dynamic_accel(self, s: ImuSample, dt_s: float) -> tuple[float, float]:
        """Gravity-removed acceleration as (horizontal magnitude, vertical), m/s^2: through the quaternion
        when the sample has one, else against the low-passed gravity direction (which absorbs slow
        accelerations and is disturbed by fast rotations)."""
        if s.quat_wxyz is not None:
            world = specific_force_world(s)
            return float(math.hypot(world[0], world[1])), float(world[2]) - G_MPS2
        acc = np.asarray(s.acc_mps2, dtype=float)
        if self._gravity is None:
            self._gravity = acc.copy()
        else:
            k = min(dt_s / self.p.gravity_tau_s, 1.0)
            self._gravity += k * (acc - self._gravity)
        g_norm = float(np.linalg.norm(self._gravity))
        if g_norm < MIN_GRAVITY_NORM_MPS2:
            return 0.0, 0.0
        along = float(acc @ self._gravity) / g_norm
        return float(math.sqrt(max(float(acc @ acc) - along * along, 0.0))), along - g_norm

    def on_imu(self, s: ImuSample) -> None:
        dt_s = 0.0 if self._last_imu_ns is None else (s.t_ns - self._last_imu_ns) * 1e-9
        self._last_imu_ns = s.t_ns
        a_z = self.vertical_accel(s, dt_s)
        if 0.0 < dt_s < MAX_RATE_GAP_S:
            self.vz_mps = (self.vz_mps + a_z * dt_s) * math.exp(-dt_s / self.p.vz_leak_tau_s)

    def on_baro_height(self, t_ns: int, h_m: float) -> None:
        h = self._rate_ema.update(h_m, self.p.baro_rate_w, 0.0)
        if self._last_baro is not None:
            dt_s = (t_ns - self._last_baro[0]) * 1e-9
            if 0.0 < dt_s < MAX_RATE_GAP_S:
                rate = (h - self._last_baro[1]) / dt_s
                self.vz_mps += min(dt_s / self.p.vz_baro_tau_s, 1.0) * (rate - self.vz_mps)
        self._last_baro = (t_ns, h)


class HeightFusion:
    """Stateful shell around eq. (1)-(4). Feed barometer and IMU samples in time order; `estimate()` gives
    the fused height. `mode` is "dual" (tag + base barometer), "single" (tag barometer referenced to
    `start_height_m`) or None when the configuration or data give no height."""

    def __init__(self, base_height_m: float | None, start_height_m: float | None,
                 params: HeightParams = HeightParams(), use_base: bool = True, tag_offset_m: float = 0.0) -> None:
        self.p = params
        self.base_height_m = base_height_m
        self.tag_offset_m = tag_offset_m  # dual mode: the tag barometer reads this much high (m)
        self.start_height_m = start_height_m
        self.mode = "dual" if (base_height_m is not None and use_base) else ("single" if start_height_m is not None else None)
        self.vz = VerticalSpeed(params)
        self._tag, self._base = Ema(), Ema()
        self._air_temp = Ema()
        self._temp_scale = 1.0  # T_air / T_std at the base; 1 without a base temperature
        self._last_tag_ns: int | None = None
        self._last_base_ns: int | None = None
        self._raw_var = params.raw_noise_sd_m ** 2
        self._resid2 = Ema()       # mean squared one-step residual of the tag EMA (m^2)
        self._resid_w = 1.0        # its per-sample weight
        self._last_raw: float | None = None
        self._ref_sum, self._ref_n, self._ref_t0, self._ref_m = 0.0, 0, None, None
        self._t_ns: int | None = None

    # -- inputs
    def on_imu(self, s: ImuSample) -> None:
        self.vz.on_imu(s)

    def on_baro(self, s: BaroSample) -> RawHeight | None:
        """Consume one barometer sample; returns the tag sample as a referenced raw height when one exists."""
        h = pressure_to_height_m(s.pressure_pa)
        if s.location == "base":
            dt = self.p.reference_period_s if self._last_base_ns is None else (s.t_ns - self._last_base_ns) * 1e-9
            self._last_base_ns = s.t_ns
            w = ema_weight(self.p.w_base, dt, self.p.reference_period_s)
            self._base.update(h, w, self._raw_var)
            if s.temp_c is not None and MS5611_TEMP_RANGE_C[0] < s.temp_c < MS5611_TEMP_RANGE_C[1]:
                self._air_temp.update(s.temp_c + 273.15, w, 0.0)
                self._temp_scale = self._air_temp.value / (T0_K - LAPSE_K_PER_M * self._base.value)
            return None
        self._t_ns = s.t_ns
        if self._last_raw is not None:
            # Half the squared difference of consecutive samples estimates the white-noise variance
            # (motion contributes little at 20-50 Hz); averaged slowly, bounded below by a 1 cm floor.
            d2 = 0.5 * (h - self._last_raw) ** 2
            self._raw_var = max((1.0 - NOISE_AVG_WEIGHT) * self._raw_var
                                + NOISE_AVG_WEIGHT * min(d2, NOISE_CLIP_FACTOR * self._raw_var), NOISE_FLOOR_VAR_M2)
        self._last_raw = h
        dt = self.p.reference_period_s if self._last_tag_ns is None else (s.t_ns - self._last_tag_ns) * 1e-9
        self._last_tag_ns = s.t_ns
        moving = self.p.dynamic and abs(self.vz.vz_mps) > self.p.v_threshold_mps
        w = ema_weight(self.p.w_fast if moving else self.p.w_slow, dt, self.p.reference_period_s)
        if self._tag.value is not None:
            # the EMA's one-step residual: raw noise + EMA noise + the EMA's lag behind a moving tag
            wl = ema_weight(self.p.reference_period_s / self.p.lag_window_s, dt, self.p.reference_period_s)
            self._resid2.update((h - self._tag.value) ** 2, wl, 0.0)
            self._resid_w = wl
        self._tag.update(h, w, self._raw_var)
        if self.mode == "single" and self._ref_m is None:
            if self._ref_t0 is None:
                self._ref_t0 = s.t_ns
            if (s.t_ns - self._ref_t0) * 1e-9 <= self.p.start_window_s:
                self._ref_sum += h
                self._ref_n += 1
            else:
                self._ref_m = self._ref_sum / self._ref_n
        world = self._to_world(h)
        if world is None:
            return None
        z_raw = world
        self.vz.on_baro_height(s.t_ns, z_raw)
        return RawHeight(s.t_ns, z_raw, math.sqrt(self._raw_var + self._base.var))

    def _to_world(self, h_tag_m: float) -> float | None:
        """World z of a tag barometric (standard-atmosphere) height; None until the reference is known.

        In dual mode the difference to the base is scaled by T_air / T_std: the standard atmosphere assumes
        15 C at sea level, a warmer room has a thinner pressure gradient (2.7 % more metres per pascal at
        23 C). The base barometer's own temperature is the air temperature (the tag's sensor sits on a warm
        hand, so its temperature is not used)."""
        if self.mode == "dual":
            if self._base.value is None:
                return None
            return self.base_height_m + self._temp_scale * (h_tag_m - self._base.value) - self.tag_offset_m
        offset = self._reference_offset()
        return None if offset is None else h_tag_m + offset

    def _reference_offset(self) -> float | None:
        """Single-barometer mode: world z minus tag barometric height (None until the reference is known)."""
        if self.mode == "single":
            ref = self._ref_m if self._ref_m is not None else (self._ref_sum / self._ref_n if self._ref_n else None)
            return None if ref is None else self.start_height_m - ref
        return None

    def _lag_var(self) -> float:
        """The EMA's lag behind a moving tag, squared (m^2), from its residuals: their mean square exceeds
        raw + EMA noise by the lag squared. Counted when the excess is significant (`lag_significance`
        times the sd of its own estimate), so that a still tag gets no lag: slow vertical motion, below the
        v_z threshold and under the slow weight's ~1 s time constant, lags the most, and a v_z estimate
        without an attitude quaternion reads it about half."""
        if self._resid2.value is None:
            return 0.0
        excess = self._resid2.value - self._raw_var - self._tag.var
        w = self._resid_w
        sd = math.sqrt(2.0 * w / (2.0 - w)) * (self._raw_var + self._tag.var)
        return excess if excess > self.p.lag_significance * sd else 0.0

    # -- output
    def estimate(self, t_ns: int) -> HeightEstimate | None:
        if self._tag.value is None:
            return None
        z = self._to_world(self._tag.value)
        if z is None:
            return None
        var = self._tag.var + self._base.var + self._lag_var()
        if self.mode == "dual":
            var += self.p.dual_offset_sd_m ** 2
        if self.mode == "single":
            elapsed = max(0.0, (t_ns - (self._ref_t0 or t_ns)) * 1e-9)
            var += self._raw_var / max(self._ref_n, 1) + (self.p.single_baro_drift_mps * elapsed) ** 2
        return HeightEstimate(t_ns, z, var, self.vz.vz_mps, self.mode)
