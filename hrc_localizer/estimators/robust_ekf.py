"""The non-learned core of the recommended estimator: a robust extended Kalman filter.

State `[p (3), v (3), b, o_tag, o_1..o_N]`: position and velocity in the world frame (m, m/s), the
barometer bias b (m; raw barometric height = z + b), a range offset common to every range (the tag's
antenna delay) and a residual range error per anchor (m; range = |p - a_i| + o_tag + o_i once the cell
file's calibrated offset is removed).

Height: where z comes from depends on the barometers (`vertical_source`, "auto" by default):
- *barometric z* with two barometers: z and v_z are the paper's height fusion (eq. 1-4: the dual-barometer
  EMA, `HeightFusion`) with its variance, and ranges do not move z. Coplanar anchors at the tag's height
  carry no vertical information, anchors below or above it map every common range error into z, and even
  between anchors at several heights UWB z with slow range errors is worse than two barometers (a
  synthetic circle between four anchors at 0.3-2.6 m, with slow errors of the size both real logs show:
  z RMSE 0.057-0.080 m with UWB, 0.023-0.026 m from the fusion);
- *UWB z* with a single barometer (its drift must be bounded by the ranges; UTIL: 0.2-0.3 m excursions
  within 10 s) or none: every raw tag barometer sample is fused as a height with a bias state (fast random
  walk), together with the ranges.

The per-anchor offsets are *consider* states (Schmidt-Kalman: their estimate stays zero, their gain is
zero, their uncertainty and its correlation with the position are carried), with sd `hypot(calibration
sd, offset_sys_sd_m)`. Range errors on real recordings are mostly *slow* (the 1-5 s block medians of the
residuals spread by 0.55-0.85 of the calibrated range sd on both real logs we have: attitude- and
geometry-dependent antenna delays), so `slow_range_fraction` can move that share of each range's sd into
the offsets and make them first-order Gauss-Markov (correlation time `slow_range_tau_s`), the white part
getting the rest (0.7 by default). It raises the 95 % coverage on every recording and simulated set by
0.02-0.07 for at most 0.004 m of RMSE; the leave-one-recording-out selection (docs/real-data.md) prefers
it off by a hair (mean score 0.647 vs 0.652), but none of its units has two barometers with anchors at
several heights, where UWB z with slow errors treated as white is worse than wls and overconfident (a
synthetic circle with slow errors of the measured size: 0.148 m and 0.81 coverage, against wls's 0.112 m;
0.114 m and 0.98 with the slow errors modelled). Estimating the offsets freely was tried on the real UTIL
log: they absorbed NLOS and motion errors and walked 10 sigma away.

Motion: a damped constant velocity (a hand does not coast) with white-noise acceleration set from the IMU's
rms acceleration. With `accel_input` and an attitude quaternion in the IMU samples, the world-frame
acceleration drives the horizontal prediction instead and the process noise covers only its errors
(`accel_input.py`: a lunge the ranges cannot follow is not trailed by 0.6-0.9 m).

Robustness, knowing that NLOS errors are positive and heavy-tailed:
- asymmetric gating of the normalised innovation: a range far longer than predicted (the NLOS case) is
  rejected beyond `gate_long`, a range far shorter beyond `gate_short`;
- an anchor whose innovations stay *positive* (behind a body or a table for seconds) gets its persistent
  excess as its variance (`nlos_tau_s`, `nlos_bias_threshold`). Symmetric, innovation-variance adaptation was
  tried: on the 4-anchor RCV recording it de-weighted anchors whose slow errors are of both signs and made
  the fix worse (0.29 -> 0.34 m), while the signed rule keeps the UTIL gain;
- an asymmetric Huber weight inside the gate (k smaller for long ranges);
- a start from a least-squares fix once the barometric height is there, velocity damping (a hand does not
  coast), the position held when no range was accepted for `coast_s` (no drift when ranging stops), and a
  reset from a fresh fix when most ranges of the last `reset_window_s` were rejected (the runaway seen on
  real data: rejections -> prediction only -> more rejections). A zero-velocity update while the IMU says
  "still" was tried and removed: the IMU test (|a| - g and the gyro rate small) also holds for a slow,
  smooth hand motion, and the update then made the filter lag 0.5 m behind a 0.2 m/s circle.

Covariance honesty: the mean normalised innovation squared of the accepted ranges over the last
`consistency_window_s` scales the reported position covariance when it exceeds 1 (ranges disagreeing with
the filter more than its model says are evidence that the model is too optimistic).

Status: `lost` before the first fix and when no range was accepted for `lost_after_s`; `degraded` (with a
reason) after a reset or a re-anchoring, with more than `degraded_reject_fraction` of recent ranges
rejected, with fewer than 3 anchors accepted recently, when a standard deviation exceeds `degraded_sd_m`,
or with coplanar anchors and no barometer (z variance then covers the mirror image in the anchor plane).
The covariance is the filter's, so it grows by itself when data stop.
"""
from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass
from operator import itemgetter

import numpy as np

from hrc_localizer.cell import Cell
from hrc_localizer.estimate import Estimate, Status
from hrc_localizer.estimators.accel_input import AccelInput
from hrc_localizer.estimators.wls import gauss_newton, mirror_inflated, start_point
from hrc_localizer.frontend import RangeObs, TickInputs
from hrc_localizer.height import G_MPS2, HeightParams, VerticalSpeed

IB = 6  # index of the barometer bias
IT = 7  # index of the common (tag) range offset
IO = 8  # index of the first anchor range offset

VERTICAL_SOURCES = ("auto", "uwb", "barometer")
UNCALIBRATED_OFFSET_SD_M = 0.10   # offset sd of an anchor the cell file gives no calibration for
MIN_GEOMETRY_DISTANCE_M = 1e-6    # a tag closer than this to an anchor gives no range direction
MAX_FIX_CONDITION = 1e4           # a least-squares start fix with a worse information condition is refused
START_POSITION_SD_M = 0.05        # added to the start fix's covariance (linearisation, timing)
START_VELOCITY_SD_MPS = 0.5       # a hand at the first fix moves at most about this fast
MIN_SINGLE_BIAS_VAR_M2 = 0.01     # single barometer: the initial bias variance is at least (0.1 m)^2
NLOS_FIRST_WEIGHT = 0.05          # EMA weight of an anchor's innovation when two ranges share a timestamp
NLOS_CLIP_SIGMAS = 10.0           # one innovation enters the NLOS average clipped to this many sd
DEFAULT_IMU_DT_S = 0.05           # step of the first IMU sample's gravity low-pass
RECONVERGE_S = 1.0                # status degraded for this long after a reset or a re-anchoring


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
    """Tuning of the robust EKF; units in the names. `slow_range_fraction`, `nlos_bias_threshold` and
    `accel_sd_no_imu_mps2` were chosen by leave-one-recording-out over every real log we have and simulator
    tuning seeds (`hrc-localizer benchmark --suite parameter-folds`, docs/real-data.md); the others are
    physical or kept from the first design (docs/localizer.md)."""

    accel_sd_moving_mps2: float = 2.0     # white-noise acceleration while moving (per axis)
    accel_sd_still_mps2: float = 0.3      # ... while the IMU says the tag is still
    accel_sd_no_imu_mps2: float = 0.7     # ... when there is no IMU
    still_gyro_radps: float = 0.15        # IMU stillness thresholds (rms over the tick)
    still_acc_mps2: float = 0.4
    vertical_accel_gain: float = 2.0      # vertical process noise sd = gain x rms vertical acceleration (IMU)
    horizontal_from_imu: bool = True      # the same for the horizontal axes while moving
    accel_input: bool = True              # IMU acceleration drives the horizontal prediction (accel_input.py)
    accel_input_highpass_s: float = 2.0   # ... its bias removed by a high-pass of this time constant
    accel_input_sd_min_mps2: float = 0.3  # ... and the process noise then covers only its errors: this floor
    accel_input_sd_gain: float = 0.25     # ... plus this share of the rms acceleration (20 Hz sampling of pulses)
    velocity_tau_s: float = 1.5           # velocity damping time constant
    coast_s: float = 0.5                  # without an accepted range for this long the filter holds still
    baro_bias_rw_dual: float = 0.005      # barometer bias random walk, m/sqrt(s), dual barometers
    baro_bias_rw_single: float = 0.10     # ... single barometer: indoor drift and flow effects are not cancelled
                                          # (UTIL log: 0.2-0.3 m excursions within 10 s)
    baro_bias_sd0_m: float = 0.05         # initial bias sd, dual barometers (zeroed side by side: +-0.05 m)
    baro_noise_floor_m: float = 0.05      # floor on a raw barometer height sd
    offset_sys_sd_m: float = 0.03         # unmodelled constant range error per anchor (antenna, delay)
    slow_range_fraction: float = 0.7      # share (in sd) of the calibrated range sd that is slow, not white
    slow_range_tau_s: float = 3.0         # correlation time of the slow range error
    tag_offset_sd_m: float = 0.02         # common range offset of the tag (antenna delay drift)
    huber_k_long: float = 1.5             # M-estimation threshold for ranges longer than predicted
    huber_k_short: float = 2.5            # ... shorter than predicted
    gate_long: float = 5.0                # rejection gates on the normalised innovation
    gate_short: float = 4.0
    gate_baro: float = 4.0
    nlos_tau_s: float = 2.0               # time constant of an anchor's mean innovation (0 disables)
    nlos_bias_threshold: float = 1.0      # mean innovation above this many nominal sd: the anchor is NLOS
    consistency_window_s: float = 2.0     # window of the innovation NIS that scales the output covariance
    healthy_nis_scale: float = 1.2        # `healthy()`: the windowed NIS at most this
    vertical_source: str = "auto"         # "auto", "uwb" or "barometer" (module docstring)
    baro_vz_sd_mps: float = 0.3           # barometric z: sd of the vertical speed from the height fusion
    reset_window_s: float = 1.0           # window of the reset test (s) ...
    reset_reject_fraction: float = 0.6    # ... reset when at least this share of its ranges was rejected ...
    degraded_reject_fraction: float = 0.15  # recent rejections above this: status degraded
    reset_min_ranges: int = 8             # ... out of at least this many
    lost_after_s: float = 1.5             # no range accepted for this long (s): status lost
    height_wait_s: float = 2.0            # at start, wait this long for the barometric height
    degraded_sd_m: float = 0.35           # a position sd above this (m): status degraded
    min_recent_anchors: int = 3           # fewer anchors accepted in the recent window: status degraded
    recent_window_s: float = 1.0          # the recent window of the status tests and of `healthy()` (s)

    def __post_init__(self) -> None:
        if self.vertical_source not in VERTICAL_SOURCES:
            raise ValueError(f"vertical_source must be one of {VERTICAL_SOURCES}, got {self.vertical_source!r}")
        if not 0.0 <= self.slow_range_fraction < 1.0:
            raise ValueError(f"slow_range_fraction must be in [0, 1), got {self.slow_range_fraction}")


def z_from_uwb(cell: Cell, params: RobustEkfParams = RobustEkfParams()) -> bool:
    """Whether the filter takes z from UWB (with the raw barometer heights) rather than from the height
    fusion: only without a base barometer (a single barometer drifts without bound and the ranges must
    bound it; without any barometer UWB is all there is). With two barometers the fusion's height wins
    (module docstring)."""
    if params.vertical_source != "auto":
        return params.vertical_source == "uwb"
    return cell.barometer.base_height_m is None


class RobustEkf:
    method = "robust-ekf"

    def __init__(self, cell: Cell, params: RobustEkfParams = RobustEkfParams()) -> None:
        self.cell = cell
        self.p = params
        self.anchor_pos = {a.id: np.array(a.position_m, dtype=float) for a in cell.anchors}
        # an anchor whose mean innovation is above this (m) is NLOS (`healthy`)
        self._nlos_limit_m = {a.id: params.nlos_bias_threshold * a.range_sd_m for a in cell.anchors}
        self.anchor_index = {a.id: IO + i for i, a in enumerate(cell.anchors)}
        cal_sd = np.array([a.range_offset_sd_m if a.range_offset_sd_m is not None else UNCALIBRATED_OFFSET_SD_M
                           for a in cell.anchors])
        range_sd = np.array([a.range_sd_m for a in cell.anchors])
        self.offset_sd0 = np.sqrt(cal_sd ** 2 + params.offset_sys_sd_m ** 2
                                  + (params.slow_range_fraction * range_sd) ** 2)
        self.white_factor = math.sqrt(1.0 - params.slow_range_fraction ** 2)
        self.n = IO + len(cell.anchors)
        self.consider_sd0 = np.concatenate([[params.tag_offset_sd_m], self.offset_sd0])
        self._offset_idx = np.arange(IO, self.n)
        self.coplanar = cell.is_coplanar()
        self.side = cell.room_side  # anchors on one line: the room's side of it (hrc_localizer/anchor_line.py)
        self.plane_z_m = float(cell.positions_m()[:, 2].mean())
        b = cell.barometer
        self.expects_height = b.base_height_m is not None or b.start_height_m is not None
        self.z_from_uwb = z_from_uwb(cell, params)
        self._first_tick_ns: int | None = None
        self.x = np.zeros(self.n)
        self.P = np.eye(self.n)
        self.t_ns: int | None = None
        self.initialised = False
        self._accel_var_h = self._accel_var_z = params.accel_sd_no_imu_mps2 ** 2
        self._vertical = VerticalSpeed(HeightParams())  # only for its gravity-removed acceleration
        self._last_imu_ns: int | None = None
        self._accel = AccelInput(params.accel_input_highpass_s) if params.accel_input else None
        self._pending_imu: list = []  # this tick's IMU samples not yet taken by the prediction (time order)
        self._history: deque[tuple[int, str, bool]] = deque()  # (t_ns, anchor, accepted)
        self._nis: deque[tuple[int, float]] = deque()           # (t_ns, normalised innovation squared)
        self._last_accept_ns: int | None = None
        self._reset_ns: int | None = None
        self._mode: str | None = None
        self._nlos_mean: dict[str, tuple[int, float]] = {}  # anchor -> (t_ns, mean innovation, m)

    @property
    def vertical_source(self) -> str:
        """Where this filter's z comes from, in words."""
        return "UWB and the barometer" if self.z_from_uwb else "the barometric height fusion"

    # --- model ------------------------------------------------------------------------------------------
    def _predict(self, t_ns: int) -> None:
        """Propagate to `t_ns`; with the acceleration input, in steps at this tick's IMU samples up to it."""
        pending = self._pending_imu
        while pending and pending[0].t_ns <= t_ns:
            s = pending.pop(0)
            if s.t_ns > self.t_ns:
                self._propagate(s.t_ns)
            self._accel.feed(s)
        self._propagate(t_ns)

    def _propagate(self, t_ns: int) -> None:
        dt = (t_ns - self.t_ns) * 1e-9
        if dt <= 0.0:
            return
        self.t_ns = t_ns
        tau = self.p.velocity_tau_s
        damp = math.exp(-dt / tau)
        x, P = self.x, self.P
        # F = I except p += c v and v *= damp; P <- F P F^T applied to the rows, then the columns (O(n^2))
        c = tau * (1.0 - damp)
        x[:3] += c * x[3:6]
        x[3:6] *= damp
        a = self._accel.value if self._accel is not None else None
        if a is not None:  # v' = -v / tau + a with a held over the step (an input: P is unchanged by it)
            x[:2] += a * (tau * (dt - c))
            x[3:5] += a * c
        P[:3, :] += c * P[3:6, :]
        P[3:6, :] *= damp
        P[:, :3] += c * P[:, 3:6]
        P[:, 3:6] *= damp
        if self.p.slow_range_fraction > 0.0:
            # the per-anchor errors are Gauss-Markov: correlations with them fade, their variance stays
            phi = math.exp(-dt / self.p.slow_range_tau_s)
            P[IO:, :] *= phi
            P[:, IO:] *= phi
            P[self._offset_idx, self._offset_idx] += (1.0 - phi * phi) * self.offset_sd0 ** 2
        # white-noise acceleration on [p, v] and the barometer bias random walk, one matrix add
        qh, qz = self._accel_var_h, self._accel_var_z
        rw = self.p.baro_bias_rw_single if self._mode == "single" else self.p.baro_bias_rw_dual
        d3, d2 = dt ** 3 / 3.0, dt ** 2 / 2.0
        P[:IT, :IT] += (qh * d3 * _Q_PP_H + qz * d3 * _Q_PP_Z + qh * d2 * _Q_PV_H + qz * d2 * _Q_PV_Z
                        + qh * dt * _Q_VV_H + qz * dt * _Q_VV_Z + (rw * rw * dt) * _Q_B)

    def _scalar_update(self, h: np.ndarray, innovation: float, r_var: float, moves_z: bool = True) -> None:
        Ph = self.P @ h
        s = float(h @ Ph) + r_var
        k = Ph / s
        k[IT:] = 0.0  # Schmidt-Kalman: the range offsets are considered, not estimated
        if not moves_z:
            k[2] = k[5] = 0.0  # barometric z: z is known to its variance, not estimated from this update
        self.x += k * innovation
        # Joseph form (I - k h) P (I - k h)^T + r k k^T expanded for a scalar measurement: valid for the
        # suboptimal (Schmidt) gain, symmetric by construction, O(n^2)
        kp = np.outer(k, Ph)
        self.P += s * np.outer(k, k) - kp - kp.T

    def _range_update(self, obs: RangeObs) -> bool:
        a = self.anchor_pos[obs.anchor_id]
        d = self.x[:3] - a
        dist = math.sqrt(float(d @ d))
        if dist < MIN_GEOMETRY_DISTANCE_M:
            return False
        io = self.anchor_index[obs.anchor_id]
        h = np.zeros(self.n)
        h[:3] = d / dist
        h[io] = 1.0
        h[IT] = 1.0
        nu = obs.range_m - dist  # the considered offsets stay at zero
        hph = float(h @ self.P @ h)
        white_var = (self.white_factor * obs.sd_m) ** 2
        # the gate uses the nominal noise: an inflated variance must not wave a jump through
        e = nu / math.sqrt(hph + white_var)
        if e > self.p.gate_long or e < -self.p.gate_short:
            return False
        r_var = self._nlos_range_var(obs, nu, white_var)
        e = nu / math.sqrt(hph + r_var)
        self._nis.append((obs.t_ns, e * e))
        k = self.p.huber_k_long if e > 0 else self.p.huber_k_short
        if abs(e) > k:
            r_var *= abs(e) / k
        self._scalar_update(h, nu, r_var, moves_z=self.z_from_uwb)
        return True

    def _nlos_range_var(self, obs: RangeObs, nu: float, white_var: float) -> float:
        """An anchor's range variance: the nominal white variance, or the square of its persistent positive
        innovation when that exceeds `nlos_bias_threshold` nominal sd. The mean is an exponential average
        (time constant `nlos_tau_s`) of the clipped innovation, so an anchor behind a body or furniture
        (positive bias of decimetres for seconds) weighs less for as long as it stays biased, while slow
        errors of both signs (attitude, multipath in LOS) leave the geometry alone."""
        if self.p.nlos_tau_s <= 0:
            return white_var
        sd = obs.sd_m
        last_t, mean = self._nlos_mean.get(obs.anchor_id, (obs.t_ns, 0.0))
        dt_s = (obs.t_ns - last_t) * 1e-9
        w = 1.0 - math.exp(-dt_s / self.p.nlos_tau_s) if dt_s > 0 else NLOS_FIRST_WEIGHT
        mean += w * (min(max(nu, -NLOS_CLIP_SIGMAS * sd), NLOS_CLIP_SIGMAS * sd) - mean)
        self._nlos_mean[obs.anchor_id] = (obs.t_ns, mean)
        return max(white_var, mean * mean) if mean > self.p.nlos_bias_threshold * sd else white_var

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

    def _set_height(self, inputs: TickInputs) -> None:
        """Barometric z: z and v_z are the height fusion's (eq. 1-4), uncorrelated with the horizontal state."""
        h = inputs.height
        if h is None:
            return
        self.x[2], self.x[5] = h.z_m, h.vz_mps
        for i in (2, 5):
            self.P[i, :] = 0.0
            self.P[:, i] = 0.0
        self.P[2, 2] = h.var_m2
        self.P[5, 5] = self.p.baro_vz_sd_mps ** 2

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
            dt = DEFAULT_IMU_DT_S if self._last_imu_ns is None else (s.t_ns - self._last_imu_ns) * 1e-9
            self._last_imu_ns = s.t_ns
            dyn.append(self._vertical.dynamic_accel(s, dt))
        a_h_rms, a_z_rms = np.sqrt(np.mean(np.square(dyn), axis=0))
        lo, hi, gain = self.p.accel_sd_still_mps2, self.p.accel_sd_moving_mps2, self.p.vertical_accel_gain
        sd_z = min(max(gain * float(a_z_rms), lo), hi)
        self._accel_var_z = sd_z * sd_z
        if self.p.horizontal_from_imu and not still:
            if self._accel is not None and self._accel.value is not None:
                # the input carries the acceleration: the process noise covers only its errors
                lo, gain = self.p.accel_input_sd_min_mps2, self.p.accel_input_sd_gain
            sd_h = min(max(gain * float(a_h_rms), lo), hi)
            self._accel_var_h = sd_h * sd_h

    # --- initialisation, reset and re-anchoring -------------------------------------------------------------
    def _ls_fix(self, inputs: TickInputs) -> tuple[np.ndarray, np.ndarray] | None:
        obs = list(inputs.latest.values())
        if len(obs) < 3:
            return None
        anchors = np.array([self.anchor_pos[o.anchor_id] for o in obs])
        ranges = np.array([o.range_m for o in obs])
        sd = np.array([o.sd_m for o in obs])
        z = inputs.height.z_m if inputs.height is not None else None
        start = start_point(anchors, ranges, z)
        if self.side is not None:
            start = self.side.start(start)
        fit = gauss_newton(anchors, ranges, sd, start, z_fixed_m=z)
        if not np.all(np.isfinite(fit.p_m)) or fit.condition > MAX_FIX_CONDITION:
            return None
        p, cov = (fit.p_m, fit.cov_m2) if self.side is None else self.side.folded(fit.p_m, fit.cov_m2)
        cov = cov.copy()
        cov[2, 2] = inputs.height.var_m2 if inputs.height is not None else max(cov[2, 2], 1.0)
        return p, cov

    def _fold_into_room(self) -> None:
        """Anchors on one line see the tag and its mirror image alike: a state that crossed the plane through
        them is moved to its mirror image (position, velocity and their covariance), the side the room is on."""
        if self.side is None or self.side.offset_m(self.x) >= 0.0:
            return
        r = self.side.reflection()
        self.x[:3] = self.side.mirrored(self.x[:3])
        self.x[3:6] = r @ self.x[3:6]
        t = np.eye(self.n)
        t[:3, :3] = t[3:6, 3:6] = r
        self.P = t @ self.P @ t.T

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
        self.P[:3, :3] = cov + np.eye(3) * START_POSITION_SD_M ** 2
        self.P[3:6, 3:6] = np.eye(3) * START_VELOCITY_SD_MPS ** 2
        bias_var = self.p.baro_bias_sd0_m ** 2 if self._mode == "dual" else max(cov[2, 2], MIN_SINGLE_BIAS_VAR_M2)
        self.P[IB, IB] = bias_var
        self.P[IT:, IT:] = np.diag(self.consider_sd0 ** 2)
        self.t_ns = inputs.t_ns
        self.initialised = True
        self._history.clear()
        self._nis.clear()
        return True

    def reanchor_horizontal(self, t_ns: int, p_xy_m: np.ndarray, cov_xy_m2: np.ndarray) -> None:
        """Move the horizontal position to `p_xy_m` with covariance `cov_xy_m2` (2 x 2), forgetting its
        correlations and the horizontal velocity: for a supervisor that found the filter persistently away
        from the snapshot fixes (estimators/fused.py)."""
        self.x[:2] = p_xy_m
        self.x[3:5] = 0.0
        for i in (0, 1, 3, 4):
            self.P[i, :] = 0.0
            self.P[:, i] = 0.0
        self.P[:2, :2] = cov_xy_m2
        self.P[3, 3] = self.P[4, 4] = START_VELOCITY_SD_MPS ** 2
        self._reset_ns = t_ns
        self._nis.clear()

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
        if self._accel is not None:
            # (only samples with an attitude can move the input: without, the propagation is not split)
            self._pending_imu = sorted((s for s in inputs.new_imu if s.quat_wxyz is not None), key=lambda s: s.t_ns)
        if not self.initialised:
            for s in self._pending_imu:  # (the bias estimate starts before the first fix)
                self._accel.feed(s)
            self._pending_imu = []
            if not self._initialise(inputs):
                why = "waiting for the barometric height" if inputs.height is None and self.expects_height else "no least-squares fix yet"
                return Estimate.lost(t, self.method, f"initialising: {why}")
            self._last_accept_ns = t
            return self._output(t, "initialised from a least-squares fix", Status.DEGRADED)

        if not self.z_from_uwb:
            self._set_height(inputs)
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
            elif self._mode is not None and self.z_from_uwb:
                self._baro_update(ev.z_m, ev.sd_m)
        self._predict(t)
        if (t - self._last_accept_ns) * 1e-9 > self.p.coast_s:
            self.x[3:6] = 0.0  # no ranges: a hand does not coast, so hold the position (P keeps growing)
        if not self.z_from_uwb:
            self._set_height(inputs)

        self._fold_into_room()
        if self._should_reset(t) and self._initialise(inputs):
            self._reset_ns = t
            self._last_accept_ns = t
            return self._output(t, "reset: most ranges rejected, re-initialised from a least-squares fix", Status.DEGRADED)
        return self._output(t)

    def healthy(self, t_ns: int) -> bool:
        """True when the filter's own checks find nothing wrong: no anchor flagged NLOS, no range rejected
        in the last `recent_window_s`, and the innovation NIS not above `healthy_nis_scale`. A supervisor
        can then trust this filter over a second opinion that disagrees with it (estimators/fused.py)."""
        if any(mean > self._nlos_limit_m[a] for a, (_, mean) in self._nlos_mean.items()):
            return False
        horizon = t_ns - int(self.p.recent_window_s * 1e9)
        if any(not ok for tt, _, ok in self._history if tt >= horizon):
            return False
        return self.consistency_scale(t_ns) <= self.p.healthy_nis_scale

    def consistency_scale(self, t_ns: int) -> float:
        """Mean normalised innovation squared of the ranges accepted in the last `consistency_window_s`,
        at least 1: the factor the reported covariance is scaled by."""
        horizon = t_ns - int(self.p.consistency_window_s * 1e9)
        while self._nis and self._nis[0][0] < horizon:
            self._nis.popleft()
        if not self._nis:
            return 1.0
        return max(1.0, sum(map(itemgetter(1), self._nis)) / len(self._nis))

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
        if self._reset_ns is not None and (t_ns - self._reset_ns) * 1e-9 < RECONVERGE_S and not reason:
            status = Status.DEGRADED
            reasons.append("re-converging after a reset")
        scale = self.consistency_scale(t_ns)
        # D P D with D = sqrt(scale) on the axes the ranges determine (z from the height fusion keeps its own)
        d = np.full(3, math.sqrt(scale))
        if not self.z_from_uwb:
            d[2] = 1.0
        cov = P * np.outer(d, d)
        sd_h = math.sqrt(max(cov[0, 0], cov[1, 1]))
        sd_z = math.sqrt(cov[2, 2])
        if max(sd_h, sd_z) > self.p.degraded_sd_m:
            status = Status.DEGRADED
            reasons.append(f"uncertain (sd xy {sd_h:.2f} m, z {sd_z:.2f} m)")
        if self._mode is None and self.coplanar:
            status = Status.DEGRADED
            reasons.append("coplanar anchors without barometer: z weakly observable")
            cov = mirror_inflated(cov, self.x[:3], self.plane_z_m)
        return Estimate(t_ns, self.x[:3].copy(), cov, status, self.method, "; ".join(reasons))
