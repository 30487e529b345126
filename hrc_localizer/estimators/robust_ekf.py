"""The recommended non-learned estimator: a robust extended Kalman filter.

State `[p (3), v (3), b, o_tag, o_1..o_N]`: position and velocity in the world frame (m, m/s), the
barometer bias b (m; raw barometric height = z + b), a range offset common to every range (the tag's
antenna delay) and a residual range offset per anchor (m; range = |p - a_i| + o_tag + o_i once the cell
file's calibrated offset is removed).

Measurements and process noise:
- every range is fused at its own timestamp (asynchronous, any subset of anchors);
- every tag barometer sample is fused as a raw height; the filter models the barometer bias itself instead
  of using the EMA output, whose lag and correlated error a Kalman filter cannot represent; the bias random
  walk is slow with two barometers (room drift cancels) and fast with one;
- the IMU sets the process noise: small while still (gyro rate and specific-force deviation), and while
  moving in proportion to the measured gravity-removed acceleration, per axis group (horizontal, vertical),
  between the still and the moving values.

The range offsets are *consider* states (Schmidt-Kalman): their estimate stays at zero and their gain is
zero, but their uncertainty (the calibration's plus `offset_sys_sd_m`, and `tag_offset_sd_m` in common) and
its correlation with the position are carried. With coplanar anchors a common range error of 3 cm moves a
tag 1 m off the anchor plane by about 15 cm in z, so UWB must not look more certain than that about z.
Estimating the offsets freely was tried on the real UTIL log: they absorbed NLOS and motion errors and
walked 10 sigma away.

Robustness, knowing that NLOS errors are positive and heavy-tailed (FACTS):
- asymmetric gating of the normalised innovation (nominal noise): a range far longer than predicted (the
  NLOS case) is rejected beyond `gate_long`, a range far shorter beyond `gate_short`;
- inside the gate, an adaptive per-anchor variance (innovation-based, `nlos_tau_s`) for anchors that stay
  biased, and an asymmetric Huber weight (k smaller for long ranges);
- a start from a least-squares fix once the barometric height is there, velocity damping (a hand does not
  coast), and a reset from a fresh fix when most ranges of the last `reset_window_s` were rejected (the
  runaway seen on real data: rejections -> prediction only -> more rejections).

Status: `lost` before the first fix and when no range was accepted for `lost_after_s`; `degraded` (with a
reason) after a reset, with more than `degraded_reject_fraction` of recent ranges rejected, with fewer than
3 anchors accepted recently, when a standard deviation exceeds `degraded_sd_m`, or with coplanar anchors and
no barometer (z variance then covers the mirror image in the anchor plane). The covariance is the
filter's, so it grows by itself when data stop.
"""
from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass

import numpy as np

from hrc_localizer.cell import Cell
from hrc_localizer.estimate import Estimate, Status
from hrc_localizer.estimators.wls import gauss_newton, mirror_inflated, start_point
from hrc_localizer.frontend import RangeObs, TickInputs
from hrc_localizer.height import G_MPS2, HeightParams, VerticalSpeed

IB = 6  # index of the barometer bias
IT = 7  # index of the common (tag) range offset
IO = 8  # index of the first anchor range offset


def _pattern(cells: list[tuple[int, int]]) -> np.ndarray:
    m = np.zeros((IT, IT))
    for i, j in cells:
        m[i, j] = 1.0
    return m


# where the process noise enters the estimated block [p, v, b]: horizontal axes, vertical axis, bias
_Q_PP_H, _Q_PP_Z = _pattern([(0, 0), (1, 1)]), _pattern([(2, 2)])
_Q_PV_H, _Q_PV_Z = _pattern([(0, 3), (3, 0), (1, 4), (4, 1)]), _pattern([(2, 5), (5, 2)])
_Q_VV_H, _Q_VV_Z = _pattern([(3, 3), (4, 4)]), _pattern([(5, 5)])
_Q_B = _pattern([(IB, IB)])


@dataclass(frozen=True)
class RobustEkfParams:
    accel_sd_moving_mps2: float = 2.0     # white-noise acceleration while moving (per axis)
    accel_sd_still_mps2: float = 0.3      # ... while the IMU says the tag is still
    accel_sd_no_imu_mps2: float = 1.5     # ... when there is no IMU
    still_gyro_radps: float = 0.15        # IMU stillness thresholds (rms over the tick)
    still_acc_mps2: float = 0.4
    vertical_accel_gain: float = 2.0      # vertical process noise sd = gain x rms vertical acceleration (IMU)
    horizontal_from_imu: bool = True      # the same for the horizontal axes while moving
    velocity_tau_s: float = 1.5           # velocity damping time constant
    baro_bias_rw_dual: float = 0.005      # barometer bias random walk, m/sqrt(s), dual barometers
    baro_bias_rw_single: float = 0.10     # ... single barometer: indoor drift and flow effects are not cancelled
                                          # (UTIL log: 0.2-0.3 m excursions within 10 s)
    baro_bias_sd0_m: float = 0.05         # initial bias sd, dual barometers (zeroed side by side; FACTS: +-0.05 m)
    baro_noise_floor_m: float = 0.05      # floor on a raw barometer height sd
    offset_sys_sd_m: float = 0.03         # unmodelled systematic range error per anchor (antenna, delay)
    tag_offset_sd_m: float = 0.02         # common range offset of the tag (antenna delay drift)
    huber_k_long: float = 1.5             # M-estimation threshold for ranges longer than predicted
    huber_k_short: float = 2.5            # ... shorter than predicted
    gate_long: float = 5.0                # rejection gates on the normalised innovation
    gate_short: float = 4.0
    gate_baro: float = 4.0
    nlos_tau_s: float = 2.0               # adaptive per-anchor range variance (0 disables)
    nlos_inflate_ratio: float = 2.0       # ... used once it exceeds this multiple of the nominal variance
    reset_window_s: float = 1.0
    reset_reject_fraction: float = 0.6
    degraded_reject_fraction: float = 0.15  # recent rejections above this: status degraded
    reset_min_ranges: int = 8
    lost_after_s: float = 1.5
    height_wait_s: float = 2.0            # at start, wait this long for the barometric height
    degraded_sd_m: float = 0.35
    min_recent_anchors: int = 3
    recent_window_s: float = 1.0


class RobustEkf:
    method = "robust-ekf"

    def __init__(self, cell: Cell, params: RobustEkfParams = RobustEkfParams()) -> None:
        self.cell = cell
        self.p = params
        self.anchor_pos = {a.id: np.array(a.position_m, dtype=float) for a in cell.anchors}
        self.anchor_index = {a.id: IO + i for i, a in enumerate(cell.anchors)}
        self.offset_sd0 = np.array([math.hypot(a.range_offset_sd_m if a.range_offset_sd_m is not None else 0.1,
                                               params.offset_sys_sd_m) for a in cell.anchors])
        self.n = IO + len(cell.anchors)
        self.consider_sd0 = np.concatenate([[params.tag_offset_sd_m], self.offset_sd0])
        self.coplanar = cell.is_coplanar()
        self.plane_z_m = float(cell.positions_m()[:, 2].mean())
        b = cell.barometer
        self.expects_height = b.base_height_m is not None or b.start_height_m is not None
        self._first_tick_ns: int | None = None
        self.x = np.zeros(self.n)
        self.P = np.eye(self.n)
        self.t_ns: int | None = None
        self.initialised = False
        self._accel_var_h = self._accel_var_z = params.accel_sd_no_imu_mps2 ** 2
        self._vertical = VerticalSpeed(HeightParams())  # only for its gravity-removed acceleration
        self._last_imu_ns: int | None = None
        self._history: deque[tuple[int, str, bool]] = deque()  # (t_ns, anchor, accepted)
        self._last_accept_ns: int | None = None
        self._reset_ns: int | None = None
        self._mode: str | None = None
        self._anchor_excess: dict[str, tuple[int, float]] = {}  # anchor -> (t_ns, error variance estimate)

    # --- model ------------------------------------------------------------------------------------------
    def _predict(self, t_ns: int) -> None:
        dt = (t_ns - self.t_ns) * 1e-9
        if dt <= 0.0:
            return
        self.t_ns = t_ns
        damp = math.exp(-dt / self.p.velocity_tau_s)
        x, P = self.x, self.P
        # F = I except p += c v and v *= damp; P <- F P F^T applied to the rows, then the columns (O(n^2))
        c = self.p.velocity_tau_s * (1.0 - damp)
        x[:3] += c * x[3:6]
        x[3:6] *= damp
        P[:3, :] += c * P[3:6, :]
        P[3:6, :] *= damp
        P[:, :3] += c * P[:, 3:6]
        P[:, 3:6] *= damp
        # white-noise acceleration on [p, v] and the barometer bias random walk, one matrix add
        qh, qz = self._accel_var_h, self._accel_var_z
        rw = self.p.baro_bias_rw_single if self._mode == "single" else self.p.baro_bias_rw_dual
        d3, d2 = dt ** 3 / 3.0, dt ** 2 / 2.0
        P[:IT, :IT] += (qh * d3 * _Q_PP_H + qz * d3 * _Q_PP_Z + qh * d2 * _Q_PV_H + qz * d2 * _Q_PV_Z
                        + qh * dt * _Q_VV_H + qz * dt * _Q_VV_Z + (rw * rw * dt) * _Q_B)

    def _scalar_update(self, h: np.ndarray, innovation: float, r_var: float) -> None:
        Ph = self.P @ h
        s = float(h @ Ph) + r_var
        k = Ph / s
        k[IT:] = 0.0  # Schmidt-Kalman: the range offsets are considered, not estimated
        self.x += k * innovation
        # Joseph form (I - k h) P (I - k h)^T + r k k^T expanded for a scalar measurement: valid for the
        # suboptimal (Schmidt) gain, symmetric by construction, O(n^2)
        kp = np.outer(k, Ph)
        self.P += s * np.outer(k, k) - kp - kp.T

    def _range_update(self, obs: RangeObs) -> bool:
        a = self.anchor_pos[obs.anchor_id]
        d = self.x[:3] - a
        dist = math.sqrt(float(d @ d))
        if dist < 1e-6:
            return False
        io = self.anchor_index[obs.anchor_id]
        h = np.zeros(self.n)
        h[:3] = d / dist
        h[io] = 1.0
        h[IT] = 1.0
        nu = obs.range_m - dist  # the considered offsets stay at zero
        hph = float(h @ self.P @ h)
        # the gate uses the nominal noise: an adapted (inflated) variance must not wave a jump through
        e = nu / math.sqrt(hph + obs.sd_m ** 2)
        if e > self.p.gate_long or e < -self.p.gate_short:
            return False
        r_var = self._adapted_range_var(obs, nu, hph)
        e = nu / math.sqrt(hph + r_var)
        k = self.p.huber_k_long if e > 0 else self.p.huber_k_short
        if abs(e) > k:
            r_var *= abs(e) / k
        self._scalar_update(h, nu, r_var)
        return True

    def _adapted_range_var(self, obs: RangeObs, nu: float, hph: float) -> float:
        """Innovation-based adaptive range variance per anchor: an exponential average (time constant
        `nlos_tau_s`) of nu^2 - h P h^T estimates the anchor's actual error variance; it replaces the nominal
        variance once it exceeds `nlos_inflate_ratio` times that. An anchor behind a body or furniture (NLOS for seconds,
        positive bias of decimetres) then weighs less for as long as it stays biased."""
        nominal = obs.sd_m ** 2
        if self.p.nlos_tau_s <= 0:
            return nominal
        last_t, excess = self._anchor_excess.get(obs.anchor_id, (obs.t_ns, 0.0))
        w = 1.0 - math.exp(-max(obs.t_ns - last_t, 0) * 1e-9 / self.p.nlos_tau_s) if obs.t_ns > last_t else 0.05
        sample = min(nu * nu - hph, 100.0 * nominal)  # one gross outlier must not dominate the average
        excess += w * (sample - excess)
        self._anchor_excess[obs.anchor_id] = (obs.t_ns, excess)
        # inflate only on clear evidence: the average of an unbiased anchor scatters around the nominal
        # variance, and taking max() of the two would inflate every anchor a little
        return excess if excess > self.p.nlos_inflate_ratio * nominal else nominal

    def _baro_update(self, z_raw_m: float, sd_m: float) -> None:
        h = np.zeros(self.n)
        h[2] = 1.0
        h[IB] = 1.0
        nu = z_raw_m - (self.x[2] + self.x[IB])
        r_var = max(sd_m, self.p.baro_noise_floor_m) ** 2
        s = float(h @ self.P @ h) + r_var
        if abs(nu) / math.sqrt(s) > self.p.gate_baro:
            r_var *= (abs(nu) / math.sqrt(s) / self.p.gate_baro) ** 2  # inflate rather than drop: no runaway
        self._scalar_update(h, nu, r_var)

    def _set_process_noise(self, inputs: TickInputs) -> None:
        if not inputs.new_imu:
            return  # keep the last IMU-based value (or the no-IMU default)
        acc = np.array([s.acc_mps2 for s in inputs.new_imu])
        dev = np.abs(np.linalg.norm(acc, axis=1) - G_MPS2)
        gyro = [s.gyro_radps for s in inputs.new_imu if s.gyro_radps is not None]
        gyro_rms = float(np.sqrt(np.mean(np.sum(np.square(gyro), axis=1)))) if gyro else 0.0
        still = float(np.sqrt(np.mean(dev ** 2))) < self.p.still_acc_mps2 and gyro_rms < self.p.still_gyro_radps
        sd = self.p.accel_sd_still_mps2 if still else self.p.accel_sd_moving_mps2
        self._accel_var_h = sd * sd
        # vertical: from the measured gravity-removed vertical acceleration (a hand moving sideways keeps
        # its height, and the barometer alone is too noisy to follow z with a large process noise)
        dyn = []
        for s in inputs.new_imu:
            dt = 0.05 if self._last_imu_ns is None else (s.t_ns - self._last_imu_ns) * 1e-9
            self._last_imu_ns = s.t_ns
            dyn.append(self._vertical.dynamic_accel(s, dt))
        a_h_rms, a_z_rms = np.sqrt(np.mean(np.square(dyn), axis=0))
        lo, hi, gain = self.p.accel_sd_still_mps2, self.p.accel_sd_moving_mps2, self.p.vertical_accel_gain
        sd_z = min(max(gain * float(a_z_rms), lo), hi)
        self._accel_var_z = sd_z * sd_z
        if self.p.horizontal_from_imu and not still:
            sd_h = min(max(gain * float(a_h_rms), lo), hi)
            self._accel_var_h = sd_h * sd_h

    # --- initialisation and reset -------------------------------------------------------------------------
    def _ls_fix(self, inputs: TickInputs) -> tuple[np.ndarray, np.ndarray] | None:
        obs = list(inputs.latest.values())
        if len(obs) < 3:
            return None
        anchors = np.array([self.anchor_pos[o.anchor_id] for o in obs])
        ranges = np.array([o.range_m for o in obs])
        sd = np.array([o.sd_m for o in obs])
        z = inputs.height.z_m if inputs.height is not None else None
        fit = gauss_newton(anchors, ranges, sd, start_point(anchors, ranges, z), z_fixed_m=z)
        if not np.all(np.isfinite(fit.p_m)) or fit.condition > 1e4:
            return None
        cov = fit.cov_m2.copy()
        cov[2, 2] = inputs.height.var_m2 if inputs.height is not None else max(cov[2, 2], 1.0)
        return fit.p_m, cov

    def _initialise(self, inputs: TickInputs) -> bool:
        if inputs.height is None and self.expects_height:
            # wait for the barometric height: started from UWB alone, the barometer bias would be set
            # from a (coplanar, NLOS-biased) UWB z and keep that error for the whole run
            if self._first_tick_ns is None:
                self._first_tick_ns = inputs.t_ns
            if (inputs.t_ns - self._first_tick_ns) * 1e-9 < self.p.height_wait_s:
                return False
        fix = self._ls_fix(inputs)
        if fix is None:
            return False
        p, cov = fix
        self.x[:] = 0.0
        self.x[:3] = p
        self.P[:] = 0.0
        self.P[:3, :3] = cov + np.eye(3) * 0.05 ** 2
        self.P[3:6, 3:6] = np.eye(3) * 0.5 ** 2
        bias_sd = self.p.baro_bias_sd0_m if self._mode == "dual" else math.sqrt(max(cov[2, 2], 0.01))
        self.P[IB, IB] = bias_sd ** 2
        self.P[IT:, IT:] = np.diag(self.consider_sd0 ** 2)
        self.t_ns = inputs.t_ns
        self.initialised = True
        self._history.clear()
        return True

    def _should_reset(self, t_ns: int) -> bool:
        horizon = t_ns - int(self.p.reset_window_s * 1e9)
        while self._history and self._history[0][0] < horizon:
            self._history.popleft()
        n = len(self._history)
        if n < self.p.reset_min_ranges:
            return False
        rejected = sum(1 for _, _, ok in self._history if not ok)
        return rejected / n >= self.p.reset_reject_fraction

    # --- tick -------------------------------------------------------------------------------------------------
    def step(self, inputs: TickInputs) -> Estimate:
        t = inputs.t_ns
        if inputs.height is not None:
            self._mode = inputs.height.mode
        self._set_process_noise(inputs)
        if not self.initialised:
            if not self._initialise(inputs):
                why = "waiting for the barometric height" if inputs.height is None and self.expects_height else "no least-squares fix yet"
                return Estimate.lost(t, self.method, f"initialising: {why}")
            self._last_accept_ns = t
            return self._output(t, "initialised from a least-squares fix", Status.DEGRADED)

        events = sorted([(o.t_ns, 0, o) for o in inputs.new_ranges] + [(hh.t_ns, 1, hh) for hh in inputs.new_heights],
                        key=lambda e: (e[0], e[1]))
        for t_ev, kind, ev in events:
            if t_ev > self.t_ns:
                self._predict(t_ev)
            if kind == 0:
                ok = self._range_update(ev)
                self._history.append((t_ev, ev.anchor_id, ok))
                if ok:
                    self._last_accept_ns = t_ev
            elif self._mode is not None:
                self._baro_update(ev.z_m, ev.sd_m)
        self._predict(t)

        if self._should_reset(t) and self._initialise(inputs):
            self._reset_ns = t
            self._last_accept_ns = t
            return self._output(t, "reset: most ranges rejected, re-initialised from a least-squares fix", Status.DEGRADED)
        return self._output(t)

    def _output(self, t_ns: int, reason: str = "", status: Status = Status.OK) -> Estimate:
        P = self.P[:3, :3]
        reasons = [reason] if reason else []
        since_accept = (t_ns - (self._last_accept_ns or t_ns)) * 1e-9
        if since_accept > self.p.lost_after_s:
            return Estimate(t_ns, self.x[:3].copy(), P.copy(), Status.LOST, self.method,
                            f"no range accepted for {since_accept:.1f} s")
        horizon = t_ns - int(self.p.recent_window_s * 1e9)
        window = [(a, ok) for (tt, a, ok) in self._history if tt >= horizon]
        recent = {a for a, ok in window if ok}
        rejected = sum(1 for _, ok in window if not ok)
        if len(window) >= 4 and rejected / len(window) > self.p.degraded_reject_fraction:
            status = Status.DEGRADED
            reasons.append(f"{rejected} of {len(window)} recent ranges rejected")
        if len(recent) < self.p.min_recent_anchors and not reason:
            status = Status.DEGRADED
            reasons.append(f"{len(recent)} anchors accepted in the last {self.p.recent_window_s:.0f} s")
        if self._reset_ns is not None and (t_ns - self._reset_ns) * 1e-9 < 1.0 and not reason:
            status = Status.DEGRADED
            reasons.append("re-converging after a reset")
        sd_h = math.sqrt(max(P[0, 0], P[1, 1]))
        sd_z = math.sqrt(P[2, 2])
        if max(sd_h, sd_z) > self.p.degraded_sd_m:
            status = Status.DEGRADED
            reasons.append(f"uncertain (sd xy {sd_h:.2f} m, z {sd_z:.2f} m)")
        cov = P.copy()
        if self._mode is None and self.coplanar:
            status = Status.DEGRADED
            reasons.append("coplanar anchors without barometer: z weakly observable")
            cov = mirror_inflated(cov, self.x[:3], self.plane_z_m)
        return Estimate(t_ns, self.x[:3].copy(), cov, status, self.method, "; ".join(reasons))
