"""The one speed-scale authority: hand observation + joint state -> (ScaleDecision, SeparationResult).

Every factor is a scale in [0, 1] with a reason; the decision is their min() (ties keep the first, most
fundamental, reason), then hysteresis. Fail-safe: bad or stale input gives 0, and ``tick`` never raises.

Factors: robot state (valid, within limits, fresh), hand input (present, finite, PSD covariance, status,
fresh: Z_d grows by v_h * age and the scale is 0 past ``hand_age_budget_ns``), and the ISO/TS 15066 factor
(0 when the distance is below S_p for the robot's current state; otherwise the largest s for which S_p holds).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from .errors import RobotBridgeError
from .panda_model import PandaModel
from .records import HAND_STATUSES, HandObservation, JointState, ScaleDecision, SeparationResult
from .separation import PayloadCapsule, SeparationQuery
from .ssm import SsmParams, allowed_scale, fit_braking, protective_distance_m
from .stopping import StopPlanner


@dataclass(frozen=True)
class MonitorParams:
    """Monitor policy. Times in ns, distances in m.

    hand_radius_m: hand sphere radius around the tracked point. hand_age_budget_ns: hand input older than
    this stops the robot (the reaction budget). robot_state_budget_ns: joint state older than this stops it.
    joint_tol_rad / velocity_tol: slack on the joint position / velocity limits before a state is refused.
    degraded_scale_cap: cap while the estimator says "degraded". approach_fit_min_mps: below this actual
    approach speed the braking model is fitted to a stop simulated from the nominal state instead.
    Hysteresis: the scale falls at once, but rises only by at least ``rise_band`` (or to 1); after a 0 it
    resumes only when the allowed scale stayed >= ``resume_min_scale`` for ``resume_hold_ns``.
    """

    hand_radius_m: float = 0.05
    hand_age_budget_ns: int = 150_000_000
    robot_state_budget_ns: int = 5_000_000
    joint_tol_rad: float = 0.01
    velocity_tol: float = 1.05
    psd_tol_m2: float = 1e-9
    degraded_scale_cap: float = 0.5
    approach_fit_min_mps: float = 0.02
    rise_band: float = 0.05
    resume_min_scale: float = 0.1
    resume_hold_ns: int = 200_000_000

    def __post_init__(self) -> None:
        if not (0.0 <= self.degraded_scale_cap <= 1.0 and 0.0 <= self.rise_band <= 1.0
                and 0.0 <= self.resume_min_scale <= 1.0):
            raise RobotBridgeError("MonitorParams: degraded_scale_cap, rise_band, resume_min_scale must be in [0, 1]")
        if self.hand_age_budget_ns <= 0 or self.robot_state_budget_ns <= 0 or self.resume_hold_ns < 0:
            raise RobotBridgeError("MonitorParams: budgets must be > 0 ns")


def _nan_separation(t_ns: int, age_ms: float = math.nan) -> SeparationResult:
    return SeparationResult(t_ns=t_ns, distance_m=math.nan, protective_distance_m=math.nan, closest_link="",
                            input_age_ms=age_ms)


class SafetyMonitor:
    """ISO/TS 15066 speed and separation monitor for one Panda. Owns only its hysteresis state."""

    def __init__(self, panda: PandaModel, ssm: SsmParams = SsmParams(), params: MonitorParams = MonitorParams(),
                 payload: PayloadCapsule | None = None):
        self.panda = panda
        self.ssm = ssm
        self.params = params
        self._query = SeparationQuery(panda, params.hand_radius_m, "capsules", payload)
        self._stops = StopPlanner(panda)
        self._q_lo = panda.q_min - params.joint_tol_rad
        self._q_hi = panda.q_max + params.joint_tol_rad
        self._v_hi = panda.v_max * params.velocity_tol
        # (q, dq, ddq) side by side for the fast check: ddq only needs to be finite
        big = np.full(7, np.finfo(float).max)
        self._state_lo = np.concatenate((self._q_lo, -self._v_hi, -big))
        self._state_hi = np.concatenate((self._q_hi, self._v_hi, big))
        self._out = 0.0  # start stopped: the robot moves only after a first good tick (+ resume hold)
        self._ok_since_ns: int | None = None
        self._checked: HandObservation | None = None  # frozen record with read-only arrays: identity is enough
        self._check: tuple[str, float] = ("", math.nan)

    def tick(self, t_ns: int, hand: HandObservation | None, joint_state: JointState | None,
             nominal_dq_radps=None) -> tuple[ScaleDecision, SeparationResult]:
        """One 1 kHz safety tick at ``t_ns`` (int ns).

        nominal_dq_radps (7,): joint velocity the trajectory would have at scale 1 here (the player's
        ``nominal_velocity_radps()``); without it the measured velocity is taken as the nominal one.
        Returns the decision (scale in [0, 1] + reason) and the separation it was based on.
        """
        t_ns = int(t_ns)
        try:
            raw, reason, sep = self._evaluate(t_ns, hand, joint_state, nominal_dq_radps)
        except Exception as exc:  # never raise on the safety path: stop and say why
            raw, reason, sep = 0.0, f"monitor_error:{type(exc).__name__}", _nan_separation(t_ns)
        scale, reason = self._hysteresis(t_ns, raw, reason)
        return ScaleDecision(t_ns, scale, reason), sep

    # -- factors -------------------------------------------------------------------------------------------
    def _robot_factor(self, t_ns: int, js: JointState | None):
        p = self.params
        if js is None:
            return 0.0, "robot_state_missing"
        q, dq, ddq = js.q_rad, js.dq_radps, js.ddq_radps2
        age = t_ns - int(js.t_ns)
        # Fast path for the usual good state (one vectorised test; NaN fails every comparison), else the
        # detailed checks below find the reason.
        if (ddq is not None and q.shape == (7,) and dq.shape == (7,) and ddq.shape == (7,)
                and -p.robot_state_budget_ns <= age <= p.robot_state_budget_ns):
            x = np.concatenate((q, dq, ddq))
            if ((x >= self._state_lo) & (x <= self._state_hi)).all():
                return 1.0, "clear"
        # ndarray methods rather than np.all/np.any: this runs every millisecond.
        if q.shape != (7,) or dq.shape != (7,) or not (np.isfinite(q).all() and np.isfinite(dq).all()):
            return 0.0, "robot_state_invalid"
        if js.ddq_radps2 is not None and (js.ddq_radps2.shape != (7,) or not np.isfinite(js.ddq_radps2).all()):
            return 0.0, "robot_state_invalid"
        if age > p.robot_state_budget_ns or age < -p.robot_state_budget_ns:
            return 0.0, "robot_state_stale"
        if ((q < self._q_lo) | (q > self._q_hi) | (np.abs(dq) > self._v_hi)).any():
            return 0.0, "robot_state_out_of_limits"
        return 1.0, "clear"

    def _hand_factor(self, t_ns: int, hand: HandObservation | None):
        """(scale, reason, age_ns or None, z_d_m or nan)."""
        p = self.params
        if hand is None:
            return 0.0, "hand_missing", None, math.nan
        since = t_ns - int(hand.t_ns)
        age = int(hand.age_ns) + max(since, 0)
        # what depends on the observation alone is checked once per observation (it changes at the
        # localiser's rate, not every millisecond; the record is frozen with read-only arrays)
        if self._checked is not hand:
            self._checked, self._check = hand, self._check_observation(hand)
        invalid, sigma_max = self._check
        if invalid:
            return 0.0, invalid, age, math.nan
        if since < -1_000_000 or hand.age_ns < 0:
            return 0.0, "hand_time_invalid", age, math.nan
        # Fail-safe staleness: the hand may have moved v_h * age since it was measured.
        z_d = self.ssm.z_d_k * sigma_max + self.ssm.v_h_mps * age * 1e-9
        if hand.status == "lost":
            return 0.0, "hand_lost", age, z_d
        if hand.status not in HAND_STATUSES:
            return 0.0, "hand_status_unknown", age, z_d
        if age > p.hand_age_budget_ns:
            return 0.0, "hand_stale", age, z_d
        if hand.status == "degraded":
            return p.degraded_scale_cap, "hand_degraded", age, z_d
        return 1.0, "clear", age, z_d

    def _check_observation(self, hand: HandObservation) -> tuple[str, float]:
        """(reason the position/covariance is unusable or "", sqrt of the largest covariance eigenvalue)."""
        pos, cov, tol = hand.p_m, hand.cov_m2, self.params.psd_tol_m2
        if pos.shape != (3,) or not np.isfinite(pos).all():
            return "hand_position_invalid", math.nan
        if cov.shape != (3, 3) or not np.isfinite(cov).all() or float(np.abs(cov - cov.T).max()) > tol:
            return "hand_covariance_invalid", math.nan
        lam = np.linalg.eigvalsh(cov)  # the smallest eigenvalue checks PSD, the largest gives Z_d
        if float(lam[0]) < -tol:
            return "hand_covariance_not_psd", math.nan
        return "", math.sqrt(max(float(lam[2]), 0.0))

    def _evaluate(self, t_ns, hand, js, nominal_dq):
        s_robot, r_robot = self._robot_factor(t_ns, js)
        s_hand, r_hand, age_ns, z_d = self._hand_factor(t_ns, hand)
        age_ms = math.nan if age_ns is None else age_ns * 1e-6
        scale, reason = s_robot, r_robot  # the min of the factors; a tie keeps the earlier reason
        if s_hand < scale:
            scale, reason = s_hand, r_hand
        if s_robot == 0.0 or not math.isfinite(z_d):
            sep = _nan_separation(t_ns, age_ms)
        else:
            s_ssm, r_ssm, sep = self._ssm_factor(t_ns, hand.p_m, z_d, js, nominal_dq, age_ms)
            if s_ssm < scale:
                scale, reason = s_ssm, r_ssm
        if scale >= 1.0:
            reason = "clear"
        return float(min(max(scale, 0.0), 1.0)), reason, sep

    def _ssm_factor(self, t_ns, hand_p, z_d, js: JointState, nominal_dq, age_ms):
        q, dq = js.q_rad, js.dq_radps
        ddq = js.ddq_radps2 if js.ddq_radps2 is not None else np.zeros(7)
        c = self._query.compute(q, hand_p)
        v_r = float(c.approach_row.dot(dq))
        stop = self._stops.simulate(q, dq, ddq)
        if not stop.ok:
            return 0.0, "stop_model_failed", _nan_separation(t_ns, age_ms)
        s_s = max(0.0, float(c.approach_row.dot(stop.travel_rad)))
        s_p = protective_distance_m(v_r, stop.duration_s, s_s, z_d, self.ssm)
        sep = SeparationResult(
            t_ns=t_ns, distance_m=c.distance_m, protective_distance_m=s_p, closest_link=c.link,
            witness_robot_m=c.witness_robot_m, witness_hand_m=c.witness_hand_m, approach_speed_mps=v_r,
            stop_time_s=stop.duration_s, stop_distance_m=s_s, z_d_m=z_d, input_age_ms=age_ms)
        if not c.distance_m >= s_p:
            return 0.0, "separation_violated", sep
        dq_nom = dq if nominal_dq is None else np.asarray(nominal_dq, dtype=float)
        v_nom = float(c.approach_row.dot(dq_nom)) if dq_nom.shape == (7,) else math.nan
        if not math.isfinite(v_nom):  # a non-finite entry always reaches the dot product (0 * inf = nan)
            return 0.0, "nominal_velocity_invalid", sep
        if v_r >= self.params.approach_fit_min_mps:
            braking = fit_braking(v_r, stop.duration_s, s_s)
        else:
            # Nearly still: learn how this arm would brake from the speed it is about to have.
            nom = self._stops.simulate(q, dq_nom, ddq)
            if not nom.ok:
                return 0.0, "stop_model_failed", sep
            braking = fit_braking(v_nom, nom.duration_s, max(0.0, float(c.approach_row.dot(nom.travel_rad))))
        s = allowed_scale(c.distance_m, v_nom, z_d, braking, self.ssm)
        return s, ("clear" if s >= 1.0 else "ssm_speed_limit"), sep

    # -- hysteresis ------------------------------------------------------------------------------------------
    def _hysteresis(self, t_ns: int, raw: float, reason: str) -> tuple[float, str]:
        p = self.params
        if raw <= 0.0:
            self._out, self._ok_since_ns = 0.0, None
            return 0.0, reason
        if raw < self._out:  # slowing down is never delayed
            self._out = raw
            return raw, reason
        if self._out <= 0.0:  # resuming after a stop: wait until it has been safe long enough
            if raw < p.resume_min_scale:
                self._ok_since_ns = None
                return 0.0, "resume_hold"
            if self._ok_since_ns is None:
                self._ok_since_ns = t_ns
            if t_ns - self._ok_since_ns < p.resume_hold_ns:
                return 0.0, "resume_hold"
            self._out = raw
            return raw, reason
        if raw >= 1.0 or raw - self._out >= p.rise_band:
            self._out = raw
            return raw, reason
        return self._out, "hysteresis_hold"
