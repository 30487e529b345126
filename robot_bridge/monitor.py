"""The one speed-scale authority: hand observation + joint state -> (ScaleDecision, SeparationResult).

Every factor is a scale in [0, 1] with a reason; the decision is their min() (ties keep the first, most
fundamental, reason), then hysteresis. Fail-safe: bad input gives 0, and ``tick`` never raises.

Factors: robot state (valid, within limits, fresh), hand input (present, finite, PSD covariance, status,
age: Z_d grows by v_h * age; past ``hand_age_budget_ns`` the hand is stale and the scale is capped, past the
budget plus the reaction time it is gone and the scale is 0), and the ISO/TS 15066 factor.

The ISO/TS 15066 factor knows what the trajectory player can do (its ``MotionOutlook``): the scale ramps at a
bounded rate, the nominal path speeds up and slows down, a stop overshoots a little. S_p is computed for the
fastest approach the robot can reach within the reaction time (T_r + sensing latency) when the scale rises
toward the largest one S_p allows, and no later decision lets the robot faster than an S_p of the last
reaction time assumed (the ceiling). The decision is lower still: the largest scale from which a slow-down
at the player's rate keeps S_p satisfied while the hand approaches at v_h for ``slow_down_horizon_ns``
(``ssm.ramp_feasible_scale``), so that such an approach, or a stale input's Z_d growing as fast, is ridden
out by slowing; when even that cannot keep S_p the arm stops while S_p still holds ("ssm_stop"), and
"separation_violated" is left for a separation that jumps (an estimate, a geometry switch).
"""

from __future__ import annotations

import math
from collections import Counter, deque
from dataclasses import dataclass
from typing import NamedTuple

import numpy as np

from .errors import RobotBridgeError
from .panda_model import PandaModel
from .records import HAND_STATUSES, HandObservation, JointState, ScaleDecision, SeparationResult, StopEvent
from .separation import PayloadCapsule, SeparationQuery
from .ssm import BrakingModel, SsmParams, fit_braking, max_scale, protective_distance_m, ramp_feasible_scale
from .stopping import StopPlanner, StopSim
from .trajectory import MotionOutlook, PlayerParams, scale_limits


@dataclass(frozen=True)
class MonitorParams:
    """Monitor policy. Times in ns, distances in m.

    hand_radius_m: hand sphere radius around the tracked point. hand_age_budget_ns: hand input older than
    this is stale: the scale is capped at ``stale_scale_cap`` and the SSM factor uses Z_d grown by v_h * age;
    older than this plus the reaction time S_p assumes (T_r + sensing latency) the hand is gone and the scale
    is 0. robot_state_budget_ns: joint state older than this stops the robot. joint_tol_rad / velocity_tol:
    slack on the joint position / velocity limits before a state is refused. degraded_scale_cap: cap while
    the estimator says "degraded". approach_fit_min_mps: below this actual approach speed the braking model
    is fitted to a stop simulated from the fastest nominal joint speed ahead instead (and raised to cover the
    current stop). decision_period_ns: time until the next decision (the 1 kHz period): a slow-down decided
    then starts that much later. slow_down_horizon_ns: how long a worst-case approach (the hand at v_h, or
    Z_d growing at v_h while the input is stale) a slow-down absorbs: the scale stays low enough that slowing
    down at the player's rate keeps S_p satisfied for this long (or to rest, if that comes first), so such
    an approach needs no stop; a longer one ends in a stop while S_p still holds ("ssm_stop"). 75 ms is one
    and a half 20 Hz frame periods: a lost frame (the age then exceeds its usual peak by 50 ms) or an estimate
    jump of v_h * 75 ms = 0.15 m is ridden out by slowing. Chosen on seed 2 of the drill tasks among 0, 40,
    50, 75, 100, 150 and 450 ms: shorter stops the arm far more often (each stop costs its resume hold),
    longer keeps it slow near the hand (150 ms doubled the task time of task3; 0.45 s: every slow-down
    reaches rest), see docs/robot_bridge.md.
    parts: which robot parts the ISO/TS 15066 factor holds to their own S_p: "closest" (the capsule closest to
    the hand, the default so far) or "near" (also every capsule within ``parts_band_m`` of it: a part a
    little farther away can approach faster, being farther from the turning joint; the smallest scale
    wins). The truth (the run summary) judges every capsule.
    z_d_along: how Z_d bounds the hand's position error. "largest_axis" (the default): z_d_k
    sqrt(lambda_max(P)) + the age term, a bound on the whole error vector (4.03 sd on the largest axis at
    99.9 %), whatever the direction. "normal" (an option since run spec version 7): along the judged pair's
    unit normal n (robot -> estimated hand), z_d_k_along sqrt(n' P n) + the age term. The distance to a
    convex capsule is a convex function of the hand position, so the true distance is at least the estimated
    one minus n . (estimate - truth), and only that projection needs bounding: a one-sided 3.09 sd at
    99.9 %, on the covariance's extent along n. Each capsule has its own normal, so the judged pair is the
    one whose distance minus its own Z_d is the smallest (not always the closest). It needs a calibration
    fitted in this sense (the calibration file's `[along_normal]` tables); with the shipped one the arm
    stands a quarter to a third less on held-out runs. **Not safe**: its campaign found a violation at run
    3685 (an estimate 0.7 m off, status ok, with its covariance's long axis elsewhere: a direction-
    dependent Z_d is only as safe as the covariance's orientation, and the fused estimator's is not;
    docs/robot_bridge.md, "Z_d along the normal"). Kept for study; runs print a warning.
    Hysteresis: the scale falls at once, but rises only by at least ``rise_band`` (or to 1); after a 0 it
    resumes only when the allowed scale stayed >= ``resume_min_scale`` for ``resume_hold_ns``.
    """

    hand_radius_m: float = 0.05
    hand_age_budget_ns: int = 150_000_000
    stale_scale_cap: float = 0.5
    robot_state_budget_ns: int = 5_000_000
    joint_tol_rad: float = 0.01
    velocity_tol: float = 1.05
    psd_tol_m2: float = 1e-9
    degraded_scale_cap: float = 0.5
    approach_fit_min_mps: float = 0.02
    decision_period_ns: int = 1_000_000
    slow_down_horizon_ns: int = 75_000_000
    parts: str = "closest"
    parts_band_m: float = 0.5
    z_d_along: str = "largest_axis"
    rise_band: float = 0.05
    resume_min_scale: float = 0.1
    resume_hold_ns: int = 200_000_000

    def __post_init__(self) -> None:
        if not all(0.0 <= v <= 1.0 for v in (self.degraded_scale_cap, self.stale_scale_cap, self.rise_band,
                                              self.resume_min_scale)):
            raise RobotBridgeError("MonitorParams: degraded_scale_cap, stale_scale_cap, rise_band, "
                                   "resume_min_scale must be in [0, 1]")
        if (self.hand_age_budget_ns <= 0 or self.robot_state_budget_ns <= 0 or self.resume_hold_ns < 0
                or self.decision_period_ns < 0 or self.slow_down_horizon_ns < 0):
            raise RobotBridgeError("MonitorParams: budgets must be > 0 ns")
        if self.parts not in ("closest", "near") or not self.parts_band_m >= 0.0:
            raise RobotBridgeError("MonitorParams: parts must be 'closest' or 'near', parts_band_m >= 0")
        if self.z_d_along not in ("normal", "largest_axis"):
            raise RobotBridgeError("MonitorParams: z_d_along must be 'normal' or 'largest_axis'")


def _sigma_along(n: np.ndarray, cov_m2: np.ndarray) -> float:
    """sqrt(n' P n) (m): the sd of a position with covariance P along unit direction n."""
    return math.sqrt(max(float(n.dot(cov_m2).dot(n)), 0.0))


def _nan_separation(t_ns: int, age_ms: float = math.nan) -> SeparationResult:
    return SeparationResult(t_ns=t_ns, distance_m=math.nan, protective_distance_m=math.nan, closest_link="",
                            input_age_ms=age_ms)


_APPROACH_RESIDUE_MPS = 1e-3  # approach speeds below this (1 mm/s) are rounding and stillness, not a direction


class _Ssm(NamedTuple):
    """What the ISO/TS 15066 factor found at one tick, for the S_p of the final decision. The last four fields
    are what the path ahead allows; their defaults (no scale) stand where the factor returned before that."""

    closest: object  # separation.Closest
    v_r: float  # actual approach speed, m/s
    stop_time_s: float  # stop simulated from the current state
    stop_distance_m: float  # its travel toward the hand
    stop_travel_rad: np.ndarray  # its joint displacement
    s_p_now: float  # S_p for a stop starting now
    z_d: float
    outlook: MotionOutlook
    v_stop: float  # fastest approach during the rest of a stop being played, m/s
    age_ms: float
    q: np.ndarray
    dq: np.ndarray
    w_path: float = 0.0  # fastest nominal approach per unit of scale over the outlook, m/s
    horizon_s: float = 0.0  # the reaction time, from the player's state
    braking: BrakingModel | None = None  # the stop per unit of scale
    s_max: float = 0.0  # the largest scale S_p allows (<= 1): the ramp target S_p assumes


class SafetyMonitor:
    """ISO/TS 15066 speed and separation monitor for one Panda. Owns its hysteresis state, the scale
    assumptions of the last reaction time and the list of stops (``stops``)."""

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
        self._good_state: tuple = (None, None, None)  # the (q, dq, ddq) arrays last found within the limits
        self._latency_ns = round(ssm.sensing_latency_s * 1e9)
        self._react_ns = round(ssm.t_react_s * 1e9)
        self.hand_age_limit_ns = params.hand_age_budget_ns + self._react_ns
        self._default_ramp = scale_limits(panda, PlayerParams())  # for callers that pass no outlook
        self._out = 0.0  # start stopped: the robot moves only after a first good tick (+ resume hold)
        self._ok_since_ns: int | None = None
        self._checked: HandObservation | None = None  # frozen record with read-only arrays: identity is enough
        self._check: tuple[str, float] = ("", math.nan)
        self._assumed: deque[tuple[int, float]] = deque()  # (t_ns, largest scale S_p assumed), rising values
        self._previous = 0.0  # the last decision's scale (starting at 0 is not a stop)
        self._nominal_stop: tuple[bytes, BrakingModel | None] = (b"", None)  # (row, its stop fitted in joint space)
        self._path_cache: tuple = (None, None)  # (an outlook's read-only path rows, their `_path_facts`)
        self._along = params.z_d_along == "normal"
        self._judged_cache: tuple = (None, None, None)  # (closest pair, hand observation, their `_judged`)
        self.stops: list[StopEvent] = []
        # the stop this tick simulated from the joint state (None when it simulated none): a summary judging
        # the same states against the truth reuses it instead of planning the same stop again
        self.stop_sim: StopSim | None = None

    def stop_counts(self) -> dict[str, int]:
        """Stops so far (transitions of the decision to scale 0) by reason."""
        return dict(Counter(e.reason for e in self.stops))

    def tick(self, t_ns: int, hand: HandObservation | None, joint_state: JointState | None,
             motion: MotionOutlook | np.ndarray | None = None) -> tuple[ScaleDecision, SeparationResult]:
        """One 1 kHz safety tick at ``t_ns`` (int ns).

        motion: the player's ``outlook()`` (what the arm can do next). A (7,) joint velocity at scale 1 (the
        player's ``nominal_velocity_radps()``) is accepted too, or None (the measured velocity is taken as
        the nominal one); then the monitor knows the scale's ramp limits (the default player's) but not the
        path ahead. Returns the decision (scale in [0, 1] + reason) and the separation it was based on.
        """
        t_ns = int(t_ns)
        self.stop_sim = None
        try:
            raw, reason, ssm, age_ms = self._evaluate(t_ns, hand, joint_state, motion)
            scale, reason = self._hysteresis(t_ns, raw, reason)
            scale, reason, sep = self._assume(t_ns, scale, reason, ssm)
        except Exception as exc:  # never raise on the safety path: stop and say why
            scale, reason, sep, age_ms = 0.0, f"monitor_error:{type(exc).__name__}", None, math.nan
            self._out, self._ok_since_ns = 0.0, None
        if scale <= 0.0 < self._previous:
            self.stops.append(StopEvent(t_ns, reason))
        self._previous = scale
        return ScaleDecision(t_ns, scale, reason), sep if sep is not None else _nan_separation(t_ns, age_ms)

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
            good = self._good_state
            if good[0] is q and good[1] is dq and good[2] is ddq:
                return 1.0, "clear"  # the read-only arrays of the last good state again: the same values
            x = np.concatenate((q, dq, ddq))
            if ((x >= self._state_lo) & (x <= self._state_hi)).all():
                if all(a.base is None and not a.flags.writeable for a in (q, dq, ddq)):  # nobody can change them
                    self._good_state = (q, dq, ddq)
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
        """(scale, reason, age_ns or None, z_d_m or nan, age term of Z_d in m or nan); z_d_m is the largest
        axis' (the hand position's bound in every direction)."""
        p = self.params
        if hand is None:
            return 0.0, "hand_missing", None, math.nan, math.nan
        since = t_ns - int(hand.t_ns)
        # the transport latency is not in the host's receive time: the measurement is that much older
        age = int(hand.age_ns) + max(since, 0) + self._latency_ns
        # what depends on the observation alone is checked once per observation (it changes at the
        # localiser's rate, not every millisecond; the record is frozen with read-only arrays)
        if self._checked is not hand:
            self._checked, self._check = hand, self._check_observation(hand)
        invalid, sigma_max = self._check
        if invalid:
            return 0.0, invalid, age, math.nan, math.nan
        if since < -1_000_000 or hand.age_ns < 0:
            return 0.0, "hand_time_invalid", age, math.nan, math.nan
        # Fail-safe staleness: the hand may have moved v_h * age since it was measured.
        age_term = self.ssm.v_h_mps * age * 1e-9
        z_d = self.ssm.z_d_k * sigma_max + age_term
        if hand.status == "lost":
            return 0.0, "hand_lost", age, z_d, age_term
        if hand.status not in HAND_STATUSES:
            return 0.0, "hand_status_unknown", age, z_d, age_term
        if age > self.hand_age_limit_ns:
            return 0.0, "hand_timeout", age, z_d, age_term
        if age > p.hand_age_budget_ns:
            return p.stale_scale_cap, "hand_stale", age, z_d, age_term
        if hand.status == "degraded":
            return p.degraded_scale_cap, "hand_degraded", age, z_d, age_term
        return 1.0, "clear", age, z_d, age_term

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

    def _evaluate(self, t_ns, hand, js, motion):
        s_robot, r_robot = self._robot_factor(t_ns, js)
        s_hand, r_hand, age_ns, z_d, age_term = self._hand_factor(t_ns, hand)
        age_ms = math.nan if age_ns is None else age_ns * 1e-6
        scale, reason = s_robot, r_robot  # the min of the factors; a tie keeps the earlier reason
        if s_hand < scale:
            scale, reason = s_hand, r_hand
        ssm = None
        if s_robot > 0.0 and math.isfinite(z_d):
            s_ssm, r_ssm, ssm = self._ssm_factor(t_ns, hand, z_d, age_term, js, motion, age_ms)
            if s_ssm < scale:
                scale, reason = s_ssm, r_ssm
        if scale >= 1.0:
            reason = "clear"
        return float(min(max(scale, 0.0), 1.0)), reason, ssm, age_ms

    def _outlook(self, t_ns: int, motion, dq: np.ndarray) -> MotionOutlook | None:
        """The player's outlook, or one made from a bare nominal velocity (None when it is not finite)."""
        if isinstance(motion, MotionOutlook):
            return motion if self._path_facts(motion.path_rows)[0] else None
        nominal = dq if motion is None else np.asarray(motion, dtype=float)
        if nominal.shape != (7,) or not np.isfinite(nominal).all():
            return None
        nn = float(nominal.dot(nominal))
        s = min(max(float(nominal.dot(dq)) / nn, 0.0), 1.0) if nn > 0.0 else 0.0
        # mode "nominal": only this velocity is known, not the path ahead nor whether a 0 starts a stop; the
        # scale's rate is unknown too: assume the fastest rise (its largest overshoot)
        rows = nominal[None, :]
        return MotionOutlook(t_ns, "nominal", (None, dq, None), s, self._default_ramp.sd_max, self._default_ramp,
                             nominal, rows, rows, math.inf)

    def _ssm_factor(self, t_ns, hand: HandObservation, z_d, age_term, js: JointState, motion, age_ms):
        """(scale, reason, context or None): context None only when no stop could be simulated. z_d: the
        largest axis' Z_d, used as it is with `z_d_along` "largest_axis"; with "normal" each pair gets its own
        (`_z_d_of`) and the judged pair is the one with the smallest distance minus Z_d (`_judged`). With
        `parts` "near", every capsule within `parts_band_m` of the closest is held to its own S_p too, and
        the smallest scale wins (ties keep the judged pair); the context is the binding pair's, with the
        smallest scale S_p allows over those pairs."""
        q, dq = js.q_rad, js.dq_radps
        ddq = js.ddq_radps2 if js.ddq_radps2 is not None else np.zeros(7)
        closest = self._query.compute(q, hand.p_m)
        stop = self.stop_sim = self._stops.simulate(q, dq, ddq)
        if not stop.ok:
            return 0.0, "stop_model_failed", None
        outlook = self._outlook(t_ns, motion, dq)
        if self._along:
            c, sigma = self._judged(closest, hand)
            z_c = self.ssm.z_d_k_along * sigma + age_term
        else:
            c, z_c = closest, z_d
        best = self._pair_scale(t_ns, c, z_c, stop, outlook, q, dq, age_ms)
        if self.params.parts == "closest":
            return best
        s_max = best[2].s_max
        others = self._query.near(self.params.parts_band_m)
        if c is not closest:  # (the judged pair is one of the others: it is evaluated already)
            others = [closest] + [o for o in others if o.link != c.link or o.distance_m != c.distance_m]
        z_of = {id(o): (self._z_d_of(o, hand, age_term) if self._along else z_d) for o in others}
        for other in self._undominated(c, z_c, others, z_of, stop, outlook, dq):
            result = self._pair_scale(t_ns, other, z_of[id(other)], stop, outlook, q, dq, age_ms)
            s_max = min(s_max, result[2].s_max)
            if result[0] < best[0]:
                best = result
        return best[0], best[1], best[2]._replace(s_max=s_max)

    def _z_d_of(self, c, hand: HandObservation, age_term: float) -> float:
        """Z_d (m) along pair `c`'s normal."""
        return self.ssm.z_d_k_along * _sigma_along(c.normal, hand.cov_m2) + age_term

    def _judged(self, closest, hand: HandObservation):
        """(pair, sd of the hand's position along its normal in m): of the robot objects, the one whose
        distance minus its Z_d along its own normal is the smallest, the closest pair first (ties keep it).
        Only objects within z_d_k_along (sigma_max - sigma_closest) of the closest can undercut it (no
        object's Z_d exceeds z_d_k_along sigma_max); the age term is common to all and cancels. Worked out
        once per (closest pair, observation): the pair is the same object while the query's inputs repeat."""
        cached = self._judged_cache
        if cached[0] is closest and cached[1] is hand:
            return cached[2]
        k, cov = self.ssm.z_d_k_along, hand.cov_m2
        sigma = _sigma_along(closest.normal, cov)
        judged = (closest, sigma)
        band = k * (self._check[1] - sigma)  # (the observation's sigma_max, checked this tick)
        if band > 0.0:
            objects, d, normals = self._query.candidates(band)
            if objects:
                s = np.sqrt(np.maximum(((normals @ cov) * normals).sum(axis=1), 0.0))
                j = int(np.argmin(d - k * s))
                if d[j] - k * s[j] < closest.distance_m - k * sigma:
                    judged = (self._query.pair_of(objects[j]), float(s[j]))
        self._judged_cache = (closest, hand, judged)
        return judged

    def _undominated(self, c, z_c: float, others: list, z_of: dict, stop, outlook, dq) -> list:
        """The pairs of `others` not dominated by the judged pair `c` (Z_d z_c), the only ones evaluated: a
        pair at least as far away once its Z_d is taken off (`z_of`: id -> Z_d), whose approach now, stop
        travel, stop-in-progress approach and path-ahead approach per unit of scale are all at most the
        judged pair's, has no larger S_p term than it. (Its braking fit could still differ, so this is a
        prune, not a proof: on 20 campaign runs it changed no decision, and the truth judges every
        capsule.)"""
        if not others:
            return []
        rows = np.array([c.approach_row] + [o.approach_row for o in others])
        v = rows @ dq
        s = rows @ stop.travel_rad
        w = ((outlook.path_rows @ rows.T).max(axis=0) if outlook is not None and len(outlook.path_rows)
             else np.zeros(len(rows)))
        if outlook is not None and outlook.stop is not None:
            lo, hi = outlook.stop.box(outlook.stop_elapsed_s, dq)
            v_stop = np.maximum(rows * lo, rows * hi).sum(axis=1)
        else:
            v_stop = np.zeros(len(rows))
        d = np.array([c.distance_m - z_c] + [o.distance_m - z_of[id(o)] for o in others])
        held = (d[1:] >= d[0]) & (v[1:] <= max(v[0], 0.0)) & (s[1:] <= max(s[0], 0.0)) \
            & (w[1:] <= max(w[0], 0.0)) & (v_stop[1:] <= max(v_stop[0], 0.0))
        return [o for o, h in zip(others, held) if not h]

    def _pair_scale(self, t_ns, c, z_d, stop, outlook, q, dq, age_ms):
        """(scale, reason, context) the ISO/TS 15066 factor allows for one robot/hand pair `c` (a
        `separation.Closest`), given the stop simulated from the current state and the player's outlook."""
        ssm, p = self.ssm, self.params
        row = c.approach_row
        v_r = float(row.dot(dq))
        s_s = max(0.0, float(row.dot(stop.travel_rad)))
        s_p_now = protective_distance_m(v_r, stop.duration_s, s_s, z_d, ssm)
        # stopping: the rest of the stop may overshoot the current speed a little at first
        v_stop = (self._box_speed(row, *outlook.stop.box(outlook.stop_elapsed_s, dq))
                  if outlook is not None and outlook.stop is not None else 0.0)
        # the context's fields known now; each return adds what it found of the path ahead (one NamedTuple
        # per return, not a chain of _replace: this runs every millisecond)
        found = (c, v_r, stop.duration_s, s_s, stop.travel_rad, s_p_now, z_d, outlook, v_stop, age_ms, q, dq)
        if not c.distance_m >= s_p_now:
            return 0.0, "separation_violated", _Ssm(*found)  # S_p allows no scale until shown otherwise
        if outlook is None:
            return 0.0, "nominal_velocity_invalid", _Ssm(*found)
        if v_stop > 0.0 and protective_distance_m(v_stop, stop.duration_s, s_s, z_d, ssm) > c.distance_m:
            return 0.0, "ssm_stop", _Ssm(*found)
        lag_s = max(t_ns - outlook.t_ns, 0) * 1e-9  # the outlook's age
        horizon = ssm.t_react_s + lag_s
        ramp = outlook.ramp
        delay = p.decision_period_ns * 1e-9 + lag_s + ramp.reversal_s
        # the outlook must cover the reaction time and the slow-down (it lasts at most delay + 1 / s'_max)
        slow_down_horizon_s = p.slow_down_horizon_ns * 1e-9
        slow_down_s = min(slow_down_horizon_s, delay + 1.0 / ramp.sd_max)
        if outlook.horizon_s < max(horizon, slow_down_s):
            return 0.0, "outlook_too_short", _Ssm(*found)
        rows = outlook.path_rows
        approach = rows.dot(row)  # approach speed per unit of scale of each row, m/s
        w = max(float(approach.max()), 0.0) if len(rows) else 0.0
        _, n, fastest = self._path_facts(rows)
        ctx = _Ssm(*found, w, horizon)
        if n <= 0.0:  # the path ahead does not move: no scale shrinks the separation, only the hand does
            if c.distance_m - s_p_now < ssm.v_h_mps * delay:  # S_p fails before the next decision acts
                return 0.0, "ssm_stop", ctx
            return 1.0, "clear", _Ssm(*found, w, horizon, None, 1.0)
        braking = self._braking(ctx, outlook.peak_rows[fastest], n)
        if braking is None:
            return 0.0, "stop_model_failed", ctx
        s_now = outlook.scale + ramp.overshoot(outlook.scale_rate)
        s_max = max_scale(c.distance_m, z_d, braking, w, ssm)
        # the next decision, or the jerk limit turning the scale, acts only after ``delay``
        s_then = max_scale(c.distance_m, z_d, BrakingModel(braking.delay_s + delay, braking.decel_mps2), w, ssm)
        if s_now > s_then:
            # even slowing down from here lets the arm faster within T_r than S_p allows: stop now (S_p
            # holds for a stop now, checked above)
            return 0.0, "ssm_stop", _Ssm(*found, w, horizon, braking, 0.0)
        ctx = _Ssm(*found, w, horizon, braking, min(s_max, 1.0))
        # the ramp may overshoot its target by max_overshoot: the target stays that far below the answer
        max_overshoot = ramp.max_overshoot
        s_slow = ramp_feasible_scale(c.distance_m, z_d, braking, w, ramp.sd_max, delay, ssm,
                                     horizon_s=slow_down_horizon_s, at_most=1.0 + max_overshoot)
        s = min(1.0, s_slow - max_overshoot)
        if s <= 0.0:  # a slow-down can no longer keep S_p: stop while S_p still holds
            return 0.0, "ssm_stop", ctx
        return s, ("clear" if s >= 1.0 else "ssm_speed_limit"), ctx

    def _path_facts(self, rows: np.ndarray) -> tuple[bool, float, int]:
        """(finite, n, k) of an outlook's path rows: whether they are all finite, the fastest joint-space
        speed per unit of scale among them (rad/s, 0 without rows) and its row. Worked out once for rows
        nobody can change (read-only, own data): a stop's and the rest's resume rows are one array for
        every tick of them, most of a near-field run."""
        cached_rows, facts = self._path_cache
        if cached_rows is rows:
            return facts
        norms = np.sqrt((rows * rows).sum(axis=1))  # joint-space speed per unit of scale, rad/s
        if len(rows):
            fastest = int(norms.argmax())  # (the first NaN if there is one, as max() would return it)
            n = float(norms[fastest])
            # a finite fastest speed means finite rows (a NaN or inf in a row makes its norm one); else look
            # at the rows themselves (a huge finite row can overflow its norm)
            facts = (math.isfinite(n) or bool(np.isfinite(rows).all()), n, fastest)
        else:
            facts = (True, 0.0, 0)
        if rows.base is None and not rows.flags.writeable:
            self._path_cache = (rows, facts)
        return facts

    def _braking(self, ctx: _Ssm, peak: np.ndarray, n: float) -> BrakingModel | None:
        """The robot's stop per unit of scale (T_s(s) = T_d + s / alpha), None if no stop could be simulated.

        Fitted in joint space along the stop's direction (rad/s) to the stop simulated from the current state,
        or while the arm barely approaches, to a stop from ``peak`` (the top speed of the fastest segment
        ahead: a slow stop never reaches the full deceleration, and a segment's peak is the same for all its
        ticks, so its stop is simulated once); then per unit of scale with n (the fastest joint speed per
        unit of scale ahead), and raised to cover the stop from the current state (a model fitted elsewhere
        must not under-estimate it)."""
        dq, q = ctx.dq, ctx.q
        speed = float(np.sqrt(dq.dot(dq)))
        if ctx.v_r >= self.params.approach_fit_min_mps and speed > 0.0:
            joint = fit_braking(speed, ctx.stop_time_s, max(0.0, float(ctx.stop_travel_rad.dot(dq)) / speed))
        else:
            key = peak.tobytes()
            if key != self._nominal_stop[0]:
                peak_speed = float(np.sqrt(peak.dot(peak)))
                nom = self._stops.simulate(q, peak, np.zeros(7))  # (the profile does not depend on q)
                if not nom.ok or peak_speed <= 0.0:
                    return None
                travel = max(0.0, float(nom.travel_rad.dot(peak)) / peak_speed)
                self._nominal_stop = (key, fit_braking(peak_speed, nom.duration_s, travel))
            joint = self._nominal_stop[1]
        braking = joint.per_scale(n)
        s_now, w = ctx.outlook.scale, ctx.w_path
        if s_now > 0.0:
            # the stop's travel toward the hand per unit of approach: only where the approach is not a
            # rounding residue (dividing by one would make a stop of hours out of a micrometre)
            distance = ctx.stop_distance_m / w if w * s_now >= _APPROACH_RESIDUE_MPS else 0.0
            braking = braking.covering(s_now, ctx.stop_time_s, distance)
        return braking

    # -- what S_p assumes for the decision -----------------------------------------------------------------
    def _assume(self, t_ns: int, scale: float, reason: str, ssm: _Ssm | None):
        """The final decision under the ceiling, the separation with the S_p its speed envelope needs, and
        the ceiling's update.

        S_p assumes the fastest approach reachable within the reaction time: the ramp toward the largest scale
        S_p allows (so later rises up to it agree with this S_p), or for a 0 that starts a stop, the stop. No
        later decision may let the scale above what an S_p of the last reaction time assumed: where that S_p's
        envelope was set by the scale it allowed rather than by how fast s can rise, that scale caps the
        decisions of the next reaction time (the ceiling)."""
        assumed = self._assumed
        while assumed and assumed[0][0] < t_ns - self._react_ns:
            assumed.popleft()
        if scale > 0.0 and assumed and assumed[0][1] < scale:
            scale, reason = assumed[0][1], "rise_limited"
            self._out = scale
        cap, sep = math.inf, None  # a decision without S_p assumed nothing
        if ssm is not None:
            o = ssm.outlook
            top = 0.0
            if o is None or (scale <= 0.0 and o.mode == "play"):  # the player starts a stop now
                cap, v_stop = 0.0, self._stop_speed(ssm)
            else:  # the ramp; while stopping or at rest, a resume that may follow within the reaction time
                cap, top = self._envelope(ssm, ssm.s_max)
                v_stop = ssm.v_stop
            s_p = ssm.s_p_now
            if v_stop > 0.0:
                s_p = max(s_p, protective_distance_m(v_stop, ssm.stop_time_s, ssm.stop_distance_m, ssm.z_d,
                                                     self.ssm))
            v_path = ssm.w_path * top
            if top > 0.0 and ssm.braking is not None:
                b = ssm.braking
                s_p = max(s_p, protective_distance_m(v_path, b.stop_time_s(top), ssm.w_path * b.stop_distance_m(top),
                                                     ssm.z_d, self.ssm))
            sep = self._separation(t_ns, ssm, s_p, max(v_stop, v_path, ssm.v_r, 0.0))
        if cap < math.inf:
            while assumed and assumed[-1][1] >= cap:
                assumed.pop()
            assumed.append((t_ns, cap))
        return scale, reason, sep

    @staticmethod
    def _separation(t_ns: int, ssm: _Ssm, s_p: float, v_a: float) -> SeparationResult:
        c = ssm.closest
        return SeparationResult(
            t_ns=t_ns, distance_m=c.distance_m, protective_distance_m=s_p, closest_link=c.link,
            witness_robot_m=c.witness_robot_m, witness_hand_m=c.witness_hand_m, normal=c.normal,
            approach_speed_mps=ssm.v_r,
            stop_time_s=ssm.stop_time_s, stop_distance_m=ssm.stop_distance_m, z_d_m=ssm.z_d,
            input_age_ms=ssm.age_ms, assumed_approach_speed_mps=v_a)

    @staticmethod
    def _envelope(ssm: _Ssm, allowed: float) -> tuple[float, float]:
        """(cap, top): the largest scale reached within the reaction time when the scale follows targets up to
        ``allowed``; cap is top when that is set by ``allowed`` (later targets must stay below it), inf when
        set by how fast s rises."""
        o, h = ssm.outlook, ssm.horizon_s
        if o.mode in ("play", "nominal"):
            s0, reach = o.scale + o.ramp.overshoot(o.scale_rate), o.scale + o.ramp.sd_max * h
        elif o.mode == "stopping":  # the rest of the stop, then perhaps a resume from rest
            s0, reach = 0.0, o.ramp.sd_max * max(h - o.stop_remaining_s, 0.0)
        else:  # at rest: a resume ramps from 0
            s0, reach = 0.0, o.ramp.sd_max * h
        top = max(s0, min(allowed, reach))
        return (top if allowed < reach else math.inf), top

    def _stop_speed(self, ssm: _Ssm) -> float:
        """Fastest approach (m/s) during the stop a 0 decision starts now."""
        o = ssm.outlook
        if o is None or o.stop_now is None:  # no player outlook: the current speed
            return max(ssm.v_r, 0.0)
        # the stop the player starts from its commanded state (planned once, shared with the player)
        return self._box_speed(ssm.closest.approach_row, *o.stop_now().box(0.0, o.command[1]))

    @staticmethod
    def _box_speed(row: np.ndarray, lo: np.ndarray, hi: np.ndarray) -> float:
        """Fastest approach row . dq (m/s) over joint velocities dq in the box [lo, hi]."""
        return max(float(np.maximum(row * lo, row * hi).sum()), 0.0)

    # -- hysteresis ------------------------------------------------------------------------------------------
    def _hysteresis(self, t_ns: int, raw: float, reason: str) -> tuple[float, str]:
        p = self.params
        if raw <= 0.0:
            self._out, self._ok_since_ns = 0.0, None
            return 0.0, reason
        if raw <= self._out:  # slowing down is never delayed (and the same scale keeps its own reason)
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
