"""Measurement models: UWB ranges, the two barometers and the IMU, each a pure function of the true
signals, the parameters (scenarios/data/sensors.toml) and a numpy Generator.

Units: metres, seconds, pascal, m/s^2, rad/s. Arrays are over time (T) and anchors (K).
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import Mapping

import numpy as np
from scipy.spatial.transform import Rotation

from scenarios.trajectories import min_jerk_profile
from scenarios.world import KIND_NAMES, LOS, MATERIAL_CODES

G0 = 9.80665          # m/s^2, standard gravity
M_AIR = 0.0289644     # kg/mol
R_GAS = 8.3144598     # J/(mol K)


def ar1(rng: np.random.Generator, n: int, dims: int, dt_s: float, corr_s: float) -> np.ndarray:
    """(n, dims) stationary unit-variance AR(1) (a sampled Ornstein-Uhlenbeck process) with time
    constant corr_s at step dt_s."""
    phi = float(np.exp(-dt_s / max(corr_s, 1e-9)))
    e = rng.standard_normal((n, dims))
    e[0] /= np.sqrt(1.0 - phi ** 2)  # start in the stationary distribution
    return _first_order_filter(e, phi, np.sqrt(1.0 - phi ** 2))


def _first_order_filter(x: np.ndarray, phi: float, gain: float) -> np.ndarray:
    """y[k] = phi * y[k-1] + gain * x[k] along axis 0, from y[-1] = 0: `scipy.signal.lfilter([gain],
    [1, -phi], x, axis=0)` to the last bit (the same operations in the same order), without importing
    scipy.signal (0.2 s of every run's start-up, in two processes)."""
    y = np.empty_like(x)
    state = np.zeros(x.shape[1:])
    for k in range(len(x)):
        state = state * phi + gain * x[k]
        y[k] = state
    return y


def quantise(x: np.ndarray, step: float) -> np.ndarray:
    return np.round(np.asarray(x) / step) * step if step > 0 else np.asarray(x)


def _window_fields(w, key: str, fields: tuple[str, ...]) -> tuple:
    if not isinstance(w, Mapping) or any(f not in w for f in fields):
        raise ValueError(f"{key}: each window needs {', '.join(fields)}, got {w!r}")
    if not float(w["duration_s"]) >= 0.0:
        raise ValueError(f"{key}: duration_s must be >= 0, got {w['duration_s']!r}")
    return tuple(w[f] for f in fields)


def in_windows(t_s: np.ndarray, windows, key: str = "windows") -> np.ndarray:
    """(T,) True where t_s falls in any window [start_s, start_s + duration_s) of `windows` (mappings)."""
    hit = np.zeros(len(t_s), bool)
    for w in windows:
        start, length = _window_fields(w, key, ("start_s", "duration_s"))
        hit |= (t_s >= float(start)) & (t_s < float(start) + float(length))
    return hit


def _anchor_column(anchor_ids, anchor, key: str) -> int:
    """Column of `anchor`: an anchor id, or an integer taken modulo the number of anchors (so a drawn fault
    needs no cell: scenarios.campaign)."""
    if isinstance(anchor, (int, np.integer)) and not isinstance(anchor, bool):
        return int(anchor) % len(anchor_ids)
    if anchor not in anchor_ids:
        raise ValueError(f"{key}: unknown anchor {anchor!r} (known: {', '.join(anchor_ids)}, or an index)")
    return list(anchor_ids).index(anchor)


def anchor_outage_mask(t_s: np.ndarray, anchor_ids, outages) -> np.ndarray:
    """(T, K) True where an anchor is out (uwb.anchor_outages: {anchor, start_s, duration_s} windows, the anchor
    an id or an index): a failed or rebooting anchor answers nothing."""
    lost = np.zeros((len(t_s), len(anchor_ids)), bool)
    for w in outages:
        anchor, start, length = _window_fields(w, "uwb.anchor_outages", ("anchor", "start_s", "duration_s"))
        k = _anchor_column(anchor_ids, anchor, "uwb.anchor_outages")
        lost[:, k] |= (t_s >= float(start)) & (t_s < float(start) + float(length))
    return lost


def with_nlos_bursts(kind: np.ndarray, t_s: np.ndarray, anchor_ids, bursts) -> np.ndarray:
    """Obstacle kinds (T, K) with the transient obstacles of uwb.nlos_bursts ({anchor, start_s, duration_s,
    material} windows: a passing person, "body", or a trolley, "metal", in that anchor's path) added: the
    worse of the geometric kind and the burst's material decides the NLOS model, as for fixed obstacles."""
    if not bursts:
        return kind
    out = kind.copy()
    for w in bursts:
        anchor, start, length, material = _window_fields(w, "uwb.nlos_bursts",
                                                         ("anchor", "start_s", "duration_s", "material"))
        k = _anchor_column(anchor_ids, anchor, "uwb.nlos_bursts")
        if material not in MATERIAL_CODES:
            raise ValueError(f"uwb.nlos_bursts: unknown material {material!r} (known: {', '.join(MATERIAL_CODES)})")
        on = (t_s >= float(start)) & (t_s < float(start) + float(length))
        out[on, k] = np.maximum(out[on, k], MATERIAL_CODES[material])
    return out


@dataclass(frozen=True, eq=False)
class UwbMeasurement:
    """Simulated ranges and why each one looks the way it does.

    measured_m: (T, K) raw range reported, NaN where not reported (not scheduled or dropped).
    offset_m: (K,) constant per-anchor offsets included in every raw range.
    nlos_bias_m: (T, K) positive NLOS bias added (0 in LOS). outlier: (T, K) gross outlier substituted.
    dropped: (T, K) scheduled but lost. scheduled: (T, K) the anchor was due in this report.
    kind: (T, K) obstacle kind that decided the model (the geometric kind, worsened by NLOS bursts).
    """

    measured_m: np.ndarray
    offset_m: np.ndarray
    nlos_bias_m: np.ndarray
    outlier: np.ndarray
    dropped: np.ndarray
    scheduled: np.ndarray
    kind: np.ndarray


def uwb_ranges(rng: np.random.Generator, t_s: np.ndarray, true_range_m: np.ndarray, kind: np.ndarray,
               p: Mapping, offset_m: np.ndarray | None = None, anchor_ids=None,
               tag_silent: np.ndarray | None = None) -> UwbMeasurement:
    """Raw UWB ranges from true ranges (T, K) and the obstacle kind of each (T, K) (world.LOS/BODY/...).

    raw = true + offset[k] + N(0, los_sigma) + NLOS bias, then dropouts, gross outliers, resolution.
    The NLOS bias is log-normal, bias = min(exp(ln(median) + sigma * z), max_m), with z a unit AR(1) per anchor
    (time constant bias_corr_s): multipath changes smoothly as the hand moves, it is not white.
    Scripted faults (none by default; they draw no random numbers, so a run without them is unchanged):
    p["nlos_bursts"] and p["anchor_outages"] (windows per anchor of `anchor_ids`, see `with_nlos_bursts`,
    `anchor_outage_mask`) and `tag_silent` (T,): reports the tag never sent.
    """
    T, K = true_range_m.shape
    ids = tuple(anchor_ids) if anchor_ids is not None else tuple(str(k) for k in range(K))
    kind = with_nlos_bursts(kind, t_s, ids, p.get("nlos_bursts", ()))
    dt = float(np.median(np.diff(t_s))) if T > 1 else 0.05
    if offset_m is None:
        offset_m = rng.uniform(p["offset_min_m"], p["offset_max_m"], size=K)
    noise = rng.normal(0.0, p["los_sigma_m"], size=(T, K))
    z = ar1(rng, T, K, dt, p["bias_corr_s"])
    bias = np.zeros((T, K))
    drop_p = np.full((T, K), float(p["dropout_los"]))
    for code in (c for c in KIND_NAMES if c != LOS):
        m = kind == code
        model = p["nlos"][KIND_NAMES[code]]
        # Capped: the path actually detected is a reflection or a diffraction around the obstacle, whose
        # excess length is bounded by the room and the obstacle's size.
        bias[m] = np.minimum(np.exp(np.log(model["median_m"]) + model["sigma"] * z[m]), model["max_m"])
        drop_p[m] = model["dropout"]
    dropped = rng.random((T, K)) < drop_p
    # Bursts: an anchor leaves the network for a while (Poisson starts, exponential lengths).
    duration = float(t_s[-1] - t_s[0]) if T > 1 else 0.0
    for k in range(K):
        n_bursts = rng.poisson(p["burst_rate_per_min"] * duration / 60.0)
        for start, length in zip(rng.uniform(t_s[0], t_s[-1], n_bursts), rng.exponential(p["burst_mean_s"], n_bursts)):
            dropped[(t_s >= start) & (t_s < start + length), k] = True
    dropped |= anchor_outage_mask(t_s, ids, p.get("anchor_outages", ()))
    if tag_silent is not None:
        dropped |= np.asarray(tag_silent, bool)[:, None]
    raw = true_range_m + offset_m[None, :] + noise + bias
    outlier = rng.random((T, K)) < p["outlier_prob"]
    negative = rng.random((T, K)) < p["outlier_negative_frac"]
    absurd = np.where(negative, rng.uniform(p["outlier_negative_min_m"], 0.0, (T, K)),
                      rng.uniform(p["outlier_far_min_m"], p["outlier_far_max_m"], (T, K)))
    raw = np.where(outlier, absurd, raw)
    raw = quantise(raw, p["resolution_m"])
    scheduled = np.ones((T, K), bool)
    if p["mode"] == "round_robin":
        scheduled = (np.arange(T)[:, None] % K) == np.arange(K)[None, :]
    elif p["mode"] != "synchronous":
        raise ValueError(f"uwb.mode must be 'synchronous' or 'round_robin', got {p['mode']!r}")
    measured = np.where(scheduled & ~dropped, raw, np.nan)
    return UwbMeasurement(measured, offset_m, bias, outlier & scheduled & ~dropped, dropped & scheduled, scheduled,
                          kind)


def pressure_at_height(z_m: np.ndarray, floor_pressure_pa: np.ndarray | float, temp_c: float) -> np.ndarray:
    """Hydrostatic pressure (Pa) at height z above the floor in an isothermal room at temp_c:
    P = P_floor * exp(-g M z / (R T)). (The estimator's standard-atmosphere formula assumes 15 C; the
    ~3 % scale difference at 23 C is a real effect a dual-barometer system lives with.)"""
    return floor_pressure_pa * np.exp(-G0 * M_AIR * np.asarray(z_m) / (R_GAS * (temp_c + 273.15)))


def common_pressure_drift(rng: np.random.Generator, t_s: np.ndarray, p: Mapping) -> np.ndarray:
    """Indoor pressure change common to every barometer in the room (Pa): a weather trend, a slow AR(1)
    drift and ventilation / door steps with a smooth rise."""
    t = t_s - t_s[0]
    dt = float(np.median(np.diff(t_s))) if len(t_s) > 1 else 0.05
    drift = rng.normal(0.0, p["trend_sd_pa_per_min"]) * t / 60.0
    drift = drift + p["drift_sd_pa"] * ar1(rng, len(t), 1, dt, p["drift_corr_s"])[:, 0]
    n_steps = rng.poisson(p["step_rate_per_min"] * (t[-1] if len(t) else 0.0) / 60.0)
    for start, amp in zip(rng.uniform(0.0, max(t[-1], 1e-9), n_steps), rng.normal(0.0, p["step_sd_pa"], n_steps)):
        drift = drift + amp * min_jerk_profile((t - start) / p["step_rise_s"])
    return drift


@dataclass(frozen=True, eq=False)
class BaroMeasurement:
    """tag_pa, base_pa (T,) pressures (base None without a base barometer); temperatures in deg C;
    drift_pa (T,) the common drift that was added."""

    tag_pa: np.ndarray
    base_pa: np.ndarray | None
    tag_temp_c: np.ndarray
    base_temp_c: np.ndarray | None
    drift_pa: np.ndarray


def barometers(rng: np.random.Generator, t_s: np.ndarray, tag_z_m: np.ndarray, base_height_m: float | None,
               p: Mapping, tag_offset_m: float = 0.0) -> BaroMeasurement:
    """Tag and base barometer pressures at the sample times t_s (T,), the tag at heights tag_z_m (T,); the
    tag barometer reads `tag_offset_m` high (a pair not zeroed)."""
    drift = common_pressure_drift(rng, t_s, p)
    floor = p["floor_pressure_pa"] + drift
    temp = float(p["temp_base_c"])
    rel = rng.normal(0.0, p["relative_offset_sd_pa"])
    tag = pressure_at_height(tag_z_m + tag_offset_m, floor, temp) + rel + rng.normal(0.0, p["noise_pa"], len(t_s))
    drift_rate = float(p.get("tag_drift_pa_per_min", 0.0))
    if drift_rate:  # the tag's sensor alone drifts (it warms on the hand); the base one does not
        tag = tag + drift_rate * (t_s - t_s[0]) / 60.0
    tag_t = p["temp_tag_c"] + rng.normal(0.0, p["temp_noise_c"], len(t_s))
    base = base_t = None
    if base_height_m is not None:
        base = pressure_at_height(base_height_m, floor, temp) + rng.normal(0.0, p["noise_pa"], len(t_s))
        base = quantise(base, p["resolution_pa"])
        base_t = temp + rng.normal(0.0, p["temp_noise_c"], len(t_s))
    return BaroMeasurement(quantise(tag, p["resolution_pa"]), base, np.round(tag_t, 2),
                           None if base_t is None else np.round(base_t, 2), drift)


@dataclass(frozen=True, eq=False)
class ImuMeasurement:
    """acc_mps2, gyro_radps (T, 3) in the sensor frame; quat_wxyz (T, 4) sensor to world; the biases."""

    acc_mps2: np.ndarray
    gyro_radps: np.ndarray
    quat_wxyz: np.ndarray
    acc_bias_mps2: np.ndarray
    gyro_bias_radps: np.ndarray


def imu(rng: np.random.Generator, t_s: np.ndarray, acc_world_mps2: np.ndarray, rot: Rotation,
        omega_body_radps: np.ndarray, p: Mapping) -> ImuMeasurement:
    """JY901-like samples: specific force R^T (a + g e_z) and body rate plus bias and noise, quantised;
    the attitude quaternion with small roll/pitch noise and a slow yaw random walk."""
    g = float(p["gravity_mps2"])
    T = len(t_s)
    acc_bias = rng.uniform(-1.0, 1.0, 3) * p["acc_bias_max_g"] * g
    gyro_bias = np.deg2rad(rng.uniform(-1.0, 1.0, 3) * p["gyro_bias_max_dps"])
    f = rot.inv().apply(acc_world_mps2 + np.array([0.0, 0.0, g]))
    acc = f + acc_bias + rng.normal(0.0, p["acc_noise_g"] * g, (T, 3))
    gyro = omega_body_radps + gyro_bias + np.deg2rad(rng.normal(0.0, p["gyro_noise_dps"], (T, 3)))
    dt = float(np.median(np.diff(t_s))) if T > 1 else 0.05
    yaw_walk = np.cumsum(rng.normal(0.0, np.deg2rad(p["yaw_drift_deg_per_min"]) * np.sqrt(dt / 60.0), T))
    tilt = np.deg2rad(rng.normal(0.0, p["att_noise_deg"], (T, 2)))
    # Yaw error is about the world vertical (left factor), roll/pitch noise about the sensor axes (right).
    est = Rotation.from_rotvec(np.column_stack([np.zeros(T), np.zeros(T), yaw_walk])) * rot * \
        Rotation.from_euler("xy", tilt)
    q = est.as_quat()[:, [3, 0, 1, 2]]
    q *= np.where(q[:, :1] < 0, -1.0, 1.0)  # one hemisphere: w >= 0
    return ImuMeasurement(
        acc_mps2=quantise(acc, p["acc_resolution_g"] * g),
        gyro_radps=quantise(gyro, np.deg2rad(p["gyro_resolution_dps"])),
        quat_wxyz=quantise(q, p["quat_resolution"]),
        acc_bias_mps2=acc_bias, gyro_bias_radps=gyro_bias)
