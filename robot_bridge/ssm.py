"""ISO/TS 15066 speed and separation monitoring: pure functions of distances, speeds and times.

    S_p = v_h (T_r + T_s) + v_r T_r + S_s + C + Z_d + Z_r

The robot's stop is modelled as a delay T_d followed by a constant deceleration a, fitted to the simulated
jerk-limited stop (``stopping.py``) so that the model reproduces the simulated T_s and S_s exactly at the
simulated speed: T_s(v) = T_d + v / a, S_s(v) = v T_d + v^2 / (2 a). With T_d = 0 the largest allowed
approach speed is the closed form of FACTS.md / CNR-STIIMA-IRAS ssm_safety.
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass
from typing import NamedTuple

import numpy as np

from .errors import RobotBridgeError


@dataclass(frozen=True)
class SsmParams:
    """Named ISO/TS 15066 terms. v_h_mps: human (hand) approach speed (ISO 13855 K = 2.0 m/s). t_r_s: robot
    system reaction time (sensing + processing + command). c_m: intrusion distance (fingers beyond the tracked
    point). z_r_m: robot position uncertainty (>= 0.01 m: capsules under-estimate the mesh distance by <= 10 mm).
    confidence: probability mass of the hand covariance ellipsoid used for Z_d (3D chi distribution)."""

    v_h_mps: float = 2.0
    t_r_s: float = 0.15
    c_m: float = 0.2
    z_r_m: float = 0.01
    confidence: float = 0.999

    def __post_init__(self) -> None:
        for name in ("v_h_mps", "t_r_s", "c_m", "z_r_m"):
            v = getattr(self, name)
            if not (math.isfinite(v) and v >= 0.0):
                raise RobotBridgeError(f"SsmParams.{name} must be finite and >= 0, got {v}")
        if not 0.0 < self.confidence < 1.0:
            raise RobotBridgeError(f"SsmParams.confidence must be in (0, 1), got {self.confidence}")

    @property
    def z_d_k(self) -> float:
        """k such that k * sqrt(lambda_max) bounds the hand position at ``confidence`` (4.03 at 99.9 %)."""
        return _chi3_quantile(self.confidence)


@functools.lru_cache(maxsize=16)
def _chi3_quantile(confidence: float) -> float:
    from scipy.stats import chi2

    return float(math.sqrt(chi2.ppf(confidence, 3)))


class BrakingModel(NamedTuple):
    """Robot stop as delay_s then constant decel_mps2 (inf = no distance travelled while braking). A
    NamedTuple: one is fitted every millisecond."""

    delay_s: float
    decel_mps2: float

    def stop_time_s(self, v_mps: float) -> float:
        v = max(v_mps, 0.0)
        return self.delay_s + (v / self.decel_mps2 if v > 0.0 else 0.0)

    def stop_distance_m(self, v_mps: float) -> float:
        v = max(v_mps, 0.0)
        return v * self.delay_s + (v * v / (2.0 * self.decel_mps2) if v > 0.0 else 0.0)


def fit_braking(v0_mps: float, stop_time_s: float, stop_distance_m: float) -> BrakingModel:
    """Delay + constant deceleration that reproduce a simulated stop (T_s, S_s) from speed v0 (m/s)."""
    t_s, s_s = max(stop_time_s, 0.0), max(stop_distance_m, 0.0)
    slack = v0_mps * t_s - s_s  # = v0^2 / (2a) > 0 for any decelerating stop
    if v0_mps <= 1e-6 or slack <= 1e-12:
        # Speed too small to separate delay from deceleration: all of T_s as delay (conservative: S_s = v T_s).
        return BrakingModel(delay_s=t_s, decel_mps2=math.inf)
    a = v0_mps * v0_mps / (2.0 * slack)
    return BrakingModel(delay_s=max(t_s - v0_mps / a, 0.0), decel_mps2=a)


def z_d_from_covariance(cov_m2: np.ndarray, params: SsmParams) -> float:
    """Z_d (m) = k * sqrt(largest eigenvalue) of a 3x3 PSD covariance (caller validates PSD)."""
    lam = float(np.linalg.eigvalsh(cov_m2)[-1])
    return params.z_d_k * math.sqrt(max(lam, 0.0))


def static_distance_m(z_d_m: float, params: SsmParams) -> float:
    """The speed-independent part C + Z_d + Z_r (m)."""
    return params.c_m + z_d_m + params.z_r_m


def protective_distance_m(v_r_mps: float, stop_time_s: float, stop_distance_m: float, z_d_m: float,
                          params: SsmParams) -> float:
    """S_p (m) for robot approach speed v_r (negative = receding, counts as 0) and a stop (T_s, S_s)."""
    v_r = max(v_r_mps, 0.0)
    return (params.v_h_mps * (params.t_r_s + stop_time_s) + v_r * params.t_r_s + max(stop_distance_m, 0.0)
            + static_distance_m(z_d_m, params))


def max_approach_speed_mps(distance_m: float, z_d_m: float, braking: BrakingModel, params: SsmParams) -> float:
    """Largest robot approach speed v >= 0 with S_p(v) <= distance (0 when even a robot at rest violates it).

    Solves v^2/(2a) + v (v_h/a + T_r + T_d) + v_h (T_r + T_d) + C + Z_d + Z_r - d = 0; monotone in d.
    """
    if not math.isfinite(distance_m):
        return 0.0
    t = params.t_r_s + braking.delay_s
    c0 = params.v_h_mps * t + static_distance_m(z_d_m, params) - distance_m
    if c0 >= 0.0:
        return 0.0
    if math.isinf(braking.decel_mps2):
        return -c0 / t if t > 0.0 else math.inf
    a = braking.decel_mps2
    b = params.v_h_mps / a + t
    qa = 1.0 / (2.0 * a)
    # Numerically stable root of qa v^2 + b v + c0 = 0 with c0 < 0 (the positive one).
    return (-2.0 * c0) / (b + math.sqrt(b * b - 4.0 * qa * c0))


def allowed_scale(distance_m: float, nominal_approach_mps: float, z_d_m: float, braking: BrakingModel,
                  params: SsmParams) -> float:
    """Largest s in [0, 1] such that S_p holds at the approach speed s * nominal_approach_mps."""
    v_max = max_approach_speed_mps(distance_m, z_d_m, braking, params)
    if v_max <= 0.0:
        return 0.0
    if nominal_approach_mps <= 1e-9:
        return 1.0  # receding or still: speed does not shrink the separation
    return min(1.0, v_max / nominal_approach_mps)
