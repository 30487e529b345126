"""ISO/TS 15066 speed and separation monitoring: pure functions of distances, speeds and times.

    S_p = v_h (T_r + T_s) + v_r T_r + S_s + C + Z_d + Z_r

T_r here is the reaction time plus the sensing latency (``SsmParams.t_react_s``). The robot's stop is modelled
as a delay T_d followed by a constant deceleration a, fitted to the simulated jerk-limited stop
(``stopping.py``) so that the model reproduces the simulated T_s and S_s exactly at the simulated speed:
T_s(v) = T_d + v / a, S_s(v) = v T_d + v^2 / (2 a).

The monitor sizes a speed *scale* s (the fraction of the nominal path speed), so the largest-speed functions
work in scale units: with w the approach speed per unit of scale (m/s, >= 0) and a stop model in scale units
(T_s(s) = T_d + s / alpha, approach travel w (s T_d + s^2 / (2 alpha))), S_p(s) = v_h (T_r + T_s(s)) + w s T_r +
w (s T_d + s^2 / (2 alpha)) + C + Z_d + Z_r. The stop time grows with s even when the robot recedes (w = 0).
With w = 1 the scale is the approach speed, and with T_d = 0 ``max_scale`` is the closed form of
CNR-STIIMA-IRAS ssm_safety.

A slow-down is not a stop: the player lowers its scale at a bounded rate, so ``ramp_feasible_scale`` gives the
largest scale from which a slow-down to rest keeps S_p satisfied at every instant of the way while the hand
approaches at v_h (the monitor never lets the robot faster than that, so a slow-down does not end in a
violated S_p).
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
    confidence: the probability with which Z_d bounds the hand's position error: over the whole error vector
    (3-D chi distribution, ``z_d_k``) or along the separation normal (one-sided normal, ``z_d_k_along``).
    sensing_latency_s: time from a measurement to its arrival at the host (transport: radio, serial, USB),
    which the host receive time does not show; it adds to the hand's age (Z_d grows by v_h times it) and to
    T_r (``t_react_s``). 0 by default: the caller knows its devices (the runtime passes the cell's value)."""

    v_h_mps: float = 2.0
    t_r_s: float = 0.15
    c_m: float = 0.2
    z_r_m: float = 0.01
    confidence: float = 0.999
    sensing_latency_s: float = 0.0

    def __post_init__(self) -> None:
        for name in ("v_h_mps", "t_r_s", "c_m", "z_r_m", "sensing_latency_s"):
            v = getattr(self, name)
            if not (math.isfinite(v) and v >= 0.0):
                raise RobotBridgeError(f"SsmParams.{name} must be finite and >= 0, got {v}")
        if not 0.0 < self.confidence < 1.0:
            raise RobotBridgeError(f"SsmParams.confidence must be in (0, 1), got {self.confidence}")

    @property
    def z_d_k(self) -> float:
        """k such that k * sqrt(lambda_max) bounds the hand position at ``confidence`` (4.03 at 99.9 %)."""
        return _chi3_quantile(self.confidence)

    @property
    def z_d_k_along(self) -> float:
        """k such that k * sqrt(n' P n) bounds the error along one unit direction n from above at
        ``confidence``: the one-sided normal quantile (3.09 at 99.9 %), for Z_d sized along the separation
        normal (``MonitorParams.z_d_along``)."""
        return _normal_quantile(self.confidence)

    @functools.cached_property  # (frozen: worked out once; S_p asks for it several times a millisecond)
    def t_react_s(self) -> float:
        """The reaction time S_p assumes (s): T_r plus the sensing latency."""
        return self.t_r_s + self.sensing_latency_s


@functools.lru_cache(maxsize=16)
def _chi3_quantile(confidence: float) -> float:
    """sqrt of the chi-square(3) quantile: scipy.stats.chi2.ppf(confidence, 3) to the last bit (it is this
    expression), without importing scipy.stats (0.2 s of every run's start-up)."""
    from scipy import special

    return float(math.sqrt(2.0 * special.gammaincinv(1.5, confidence)))


@functools.lru_cache(maxsize=16)
def _normal_quantile(confidence: float) -> float:
    """The standard normal quantile (scipy.stats.norm.ppf, which is this function)."""
    from scipy import special

    return float(special.ndtri(confidence))


class BrakingModel(NamedTuple):
    """Robot stop as delay_s then constant decel_mps2 (inf = no distance travelled while braking), in the units
    of the speed it is used with (m/s and m/s^2; or rad/s; or scale and 1/s^2, see ``per_scale``). A
    NamedTuple: one is fitted every millisecond."""

    delay_s: float
    decel_mps2: float

    def stop_time_s(self, v_mps: float) -> float:
        v = max(v_mps, 0.0)
        return self.delay_s + (v / self.decel_mps2 if v > 0.0 else 0.0)

    def stop_distance_m(self, v_mps: float) -> float:
        v = max(v_mps, 0.0)
        return v * self.delay_s + (v * v / (2.0 * self.decel_mps2) if v > 0.0 else 0.0)

    def per_scale(self, speed_per_scale: float) -> BrakingModel:
        """The same stop with speed measured in units of ``speed_per_scale``: a stop from scale s is a stop
        from speed s * speed_per_scale."""
        return BrakingModel(self.delay_s, self.decel_mps2 / speed_per_scale)

    def covering(self, v: float, stop_time_s: float, stop_distance: float) -> BrakingModel:
        """This model with its delay raised (if needed) until a stop from v lasts at least stop_time_s and
        travels at least stop_distance (a stop simulated from the actual state that this model, fitted
        elsewhere, must not under-estimate)."""
        v = max(v, 0.0)
        braking = v / self.decel_mps2 if v > 0.0 else 0.0
        delay = max(self.delay_s, stop_time_s - braking)
        if v > 0.0:
            delay = max(delay, (stop_distance - 0.5 * v * braking) / v)
        return BrakingModel(delay, self.decel_mps2) if delay > self.delay_s else self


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
    t_r = params.t_react_s
    return (params.v_h_mps * (t_r + stop_time_s) + v_r * t_r + max(stop_distance_m, 0.0)
            + static_distance_m(z_d_m, params))


def _largest_root(alpha: float, beta: float, gamma: float) -> float:
    """Largest x >= 0 with alpha x^2 + beta x <= gamma (alpha, beta >= 0); 0 when gamma <= 0, inf when
    nothing grows with x."""
    if gamma <= 0.0:
        return 0.0
    if alpha <= 0.0 and beta <= 0.0:
        return math.inf
    return 2.0 * gamma / (beta + math.sqrt(beta * beta + 4.0 * alpha * gamma))


def max_scale(distance_m: float, z_d_m: float, braking: BrakingModel, approach_mps: float,
              params: SsmParams) -> float:
    """Largest scale s >= 0 with S_p(s) <= distance (see module doc; ``braking`` in scale units, approach_mps
    = w, the approach speed per unit of scale; 0 when even a robot at rest violates S_p). Monotone in d.

    Solves w s^2 / (2 alpha) + (v_h / alpha + w (T_r + T_d)) s + v_h (T_r + T_d) + C + Z_d + Z_r - d <= 0.
    """
    if not math.isfinite(distance_m):
        return 0.0
    t = params.t_react_s + braking.delay_s
    inv_a = 0.0 if math.isinf(braking.decel_mps2) else 1.0 / braking.decel_mps2
    w = max(approach_mps, 0.0)
    gamma = distance_m - static_distance_m(z_d_m, params) - params.v_h_mps * t
    # shrunk by a relative 1e-12 so that rounding never puts S_p at the answer above d
    return _largest_root(0.5 * w * inv_a, params.v_h_mps * inv_a + w * t, gamma) * (1.0 - 1e-12)


class _SlowDown(NamedTuple):
    """The margin h(s) = d - S_p(s) along a slow-down (see ``ramp_feasible_scale``), s in scale units."""

    gamma: float  # d - C - Z_d - Z_r - v_h (T_r + T_d) - v_h delay
    w: float  # approach per unit of scale, m/s
    inv_a: float  # 1 / alpha: the stop's seconds per unit of scale
    x: float  # v_h / alpha + w (T_r + T_d)
    v_h: float
    r: float  # the scale's falling rate, 1/s^2
    delay: float
    curvature: float  # of h as a parabola in s: w (1/r - 1/alpha)
    s_star: float  # its stationary point (x - v_h / r) / curvature, a minimum; NaN unless curvature > 0

    def top(self, s0: float) -> float:
        """The margin at s0 after the delay (the full-stop S_p at s0 then)."""
        return self.gamma - self.w * s0 * self.delay - self.x * s0 - 0.5 * self.w * self.inv_a * s0 * s0

    def at(self, s: float, s0: float) -> float:
        """The margin once s0 has fallen to s."""
        w = self.w
        return (self.gamma - w * s0 * self.delay - ((s0 - s) * self.v_h + 0.5 * w * (s0 * s0 - s * s)) / self.r
                - self.x * s - 0.5 * w * self.inv_a * s * s)

    def least(self, s0: float, fall: float) -> float:
        """The smallest margin while s0 falls by at most ``fall`` (the parabola in s has its minimum at an end
        or at its stationary point)."""
        s_end = max(s0 - fall, 0.0)
        m = min(self.top(s0), self.at(s_end, s0))
        s_star = self.s_star
        if s_end < s_star < s0:  # (never for a NaN)
            m = min(m, self.at(s_star, s0))
        return m


_SCALE_TOL = 1e-6  # the bounded slow-down's answer is refined to this (scale units), on the safe side


def ramp_feasible_scale(distance_m: float, z_d_m: float, braking: BrakingModel, approach_mps: float,
                        ramp_rate: float, delay_s: float, params: SsmParams, horizon_s: float = math.inf,
                        at_most: float = math.inf) -> float:
    """Largest scale s0 from which a slow-down keeps S_p satisfied for ``horizon_s`` (s, from now) or all the
    way to rest if that comes first (scale units as in ``max_scale``); answers above ``at_most`` are not
    refined (the result is then at_most).

    The slow-down holds s0 for ``delay_s`` (the next decision, the jerk limit turning the scale's rate), then
    lowers s at ``ramp_rate`` (1/s^2); meanwhile the separation shrinks by the hand (v_h) and the robot (w s),
    and at every scale s on the way the remaining gap must be at least S_p(s). With
    g = d - C - Z_d - Z_r - v_h (T_r + T_d) - v_h delay and x = v_h / alpha + w (T_r + T_d), the margin at s is

        h(s) = g - w s0 delay - ((s0 - s) v_h + w (s0^2 - s^2) / 2) / r - x s - w s^2 / (2 alpha),

    a parabola in s with curvature w (1/r - 1/alpha): its minimum over the way is at s0, at the end or at the
    stationary point s*. To rest, each case is a quadratic condition on s0 (closed form; the minimum falls
    with s0, so the answer is unique); with a shorter horizon the answer lies between that and the full-stop
    bound h(s0) >= 0 and is found by regula falsi on the margin (to 1e-6, the returned end keeps h >= 0).
    """
    if not math.isfinite(distance_m):
        return 0.0
    r, w, v_h = ramp_rate, max(approach_mps, 0.0), params.v_h_mps
    if not r > 0.0:  # a scale that cannot fall never reaches rest
        return 0.0
    t = params.t_react_s + braking.delay_s
    inv_a = 0.0 if math.isinf(braking.decel_mps2) else 1.0 / braking.decel_mps2
    x = v_h * inv_a + w * t
    gamma = distance_m - static_distance_m(z_d_m, params) - v_h * t - v_h * delay_s
    if gamma <= 0.0:
        return 0.0
    # (what does not depend on s0 is worked out once: the bounded slow-down evaluates h at several s0)
    curvature = w * (1.0 / r - inv_a)
    s_star = (x - v_h / r) / curvature if curvature > 0.0 else math.nan
    slow = _SlowDown(gamma, w, inv_a, x, v_h, r, delay_s, curvature, s_star)
    to_rest, at_top = _to_rest(slow)
    fall = r * max(horizon_s - delay_s, 0.0)  # how far s falls within the horizon
    if to_rest <= fall or to_rest >= at_most:  # the slow-down reaches rest within the horizon
        return min(to_rest, at_most)
    hi = min(at_top, at_most)  # h(s0) >= 0: an upper bound
    m_hi = slow.least(hi, fall)
    if m_hi >= 0.0:
        return hi
    lo, m_lo = to_rest, slow.least(to_rest, fall)  # >= 0: keeping S_p to rest keeps it for the horizon
    side = 0
    while hi - lo > _SCALE_TOL:
        mid = (lo * m_hi - hi * m_lo) / (m_hi - m_lo)  # Illinois regula falsi on the falling margin
        if not lo < mid < hi:
            mid = 0.5 * (lo + hi)
        m = slow.least(mid, fall)
        if m >= 0.0:
            lo, m_lo = mid, m
            if side == 1:
                m_hi *= 0.5
            side = 1
        else:
            hi, m_hi = mid, m
            if side == -1:
                m_lo *= 0.5
            side = -1
    return lo


def _to_rest(slow: _SlowDown) -> tuple[float, float]:
    """(largest s0 whose slow-down keeps the margin >= 0 all the way to rest (closed form, see above), largest
    s0 with h(s0) >= 0)."""
    w, inv_a, x, v_h, r, delay, gamma = slow.w, slow.inv_a, slow.x, slow.v_h, slow.r, slow.delay, slow.gamma
    # h(s0) >= 0: the full-stop S_p at s0 after the delay; h(0) >= 0: the gap left at rest
    at_top = _largest_root(0.5 * w * inv_a, w * delay + x, gamma)
    at_rest = _largest_root(0.5 * w / r, w * delay + v_h / r, gamma)
    curvature = slow.curvature
    if curvature <= 0.0:  # concave (or straight): the minimum is at an end
        return min(at_top, at_rest), at_top
    s_star = slow.s_star
    if s_star <= 0.0:  # h rises with s: the minimum is at rest
        return at_rest, at_top
    # h falls with s below s*: the minimum is at s0 while s0 <= s*, at s* beyond
    if at_top <= s_star:
        return at_top, at_top
    gamma_star = gamma + s_star * v_h / r + 0.5 * curvature * s_star * s_star - x * s_star
    return _largest_root(0.5 * w / r, w * delay + v_h / r, gamma_star), at_top
