"""Trajectory player: a nominal Ruckig joint trajectory played at the safety monitor's speed scale.

The nominal trajectory is rest-to-rest segments between waypoints, each a straight line in joint space
q = q_from + sigma (q_to - q_from) with sigma a 1-DoF jerk-limited Ruckig profile from 0 to 1 whose limits keep
every joint within a fraction of the Panda limits (``PlayerParams``). (A 7-DoF Ruckig with phase
synchronisation falls back to time synchronisation whenever the joints' limits differ in ratio, and its
joints then peak at different times: not a line.) It is played through ``at_time(tau)`` with d(tau)/dt = s; s itself is the velocity
of a 1-DoF jerk-limited Ruckig (velocity interface) whose target is the commanded scale, so

    dq = q'(tau) s,   ddq = q''(tau) s^2 + q'(tau) s',   dddq = q''' s^3 + 3 q'' s s' + q' s''.

The limits on s' and s'' (``ScaleRamp``) are derived from the nominal fractions so that these stay within the
Panda limits whatever the scale does. A scale of 0 (or no fresh scale within ``heartbeat_budget_ns``) stops
the arm through the Ruckig velocity interface with target velocity 0 at the full Panda limits (the same stop
the monitor simulates); after standstill a positive scale plays the current segment replanned from where the
arm stopped and ramps s up from 0, so the resume is smooth.

``outlook()`` tells the safety monitor what the arm can do next (``MotionOutlook``): the scale state and its
ramp limits, velocities bounding the nominal path it can play within the next ``outlook_s``, and while stopping
the bounds of the rest of the stop and the segment a resume would play. With it the monitor's S_p assumes
the fastest motion the player can actually produce within the reaction time.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Callable, NamedTuple

import numpy as np

from .errors import RobotBridgeError
from .panda_model import PandaModel
from .records import JointCommand, ScaleDecision, frozen
from .stopping import StopEnvelope, StopPlanner

_ZERO7 = frozen(np.zeros(7))
_NO_ROWS = frozen(np.zeros((0, 7)))
# A segment shorter than this (rad, every joint) is no motion: its limits over the displacement would be
# astronomically large for Ruckig; the next segment starts from the waypoint, a step this small.
_ARRIVED_RAD = 1e-9


@dataclass(frozen=True)
class PlayerParams:
    """vel/acc/jerk_fraction: nominal trajectory limits as fractions of the Panda limits. scale_margin: safety
    factor on the derived limits of s' (1/s) and s'' (1/s^2). heartbeat_budget_ns: a scale older than this
    counts as 0 (stop). outlook_s: time (s) the outlook covers: the path the player can play within it (at
    most outlook_s * min(1, s + s'_max outlook_s)) is bounded by its rows. It must cover the monitor's
    reaction time (T_r plus the sensing latency) and its slow-down horizon plus a few ms (0.156 s with the
    defaults); 0.2 s leaves room for 45 ms of sensing latency, and a longer horizon only costs speed."""

    vel_fraction: float = 0.8
    acc_fraction: float = 0.4
    jerk_fraction: float = 0.4
    scale_margin: float = 0.9
    heartbeat_budget_ns: int = 10_000_000
    outlook_s: float = 0.2

    def __post_init__(self) -> None:
        for name in ("vel_fraction", "acc_fraction", "jerk_fraction", "scale_margin"):
            v = getattr(self, name)
            if not 0.0 < v < 1.0 + (name == "vel_fraction" or name == "scale_margin"):
                raise RobotBridgeError(f"PlayerParams.{name} must be in (0, 1), got {v}")
        if self.heartbeat_budget_ns <= 0:
            raise RobotBridgeError("PlayerParams.heartbeat_budget_ns must be > 0")
        if not (math.isfinite(self.outlook_s) and self.outlook_s > 0.0):
            raise RobotBridgeError(f"PlayerParams.outlook_s must be > 0, got {self.outlook_s}")


class ScaleRamp(NamedTuple):
    """The dynamics of the speed scale s: |s'| <= sd_max (1/s), |s''| <= sdd_max (1/s^2)."""

    sd_max: float
    sdd_max: float

    def overshoot(self, sd: float) -> float:
        """How far s still rises while the jerk limit turns a rate sd (1/s) > 0 to 0: sd^2 / (2 s''_max)."""
        return sd * sd / (2.0 * self.sdd_max) if sd > 0.0 else 0.0

    @property
    def max_overshoot(self) -> float:
        """The largest overshoot of any target (at the full rate sd_max)."""
        return self.overshoot(self.sd_max)

    @property
    def reversal_s(self) -> float:
        """Time to turn the full rising rate into the full falling rate: 2 s'_max / s''_max."""
        return 2.0 * self.sd_max / self.sdd_max


def scale_limits(panda: PandaModel, p: PlayerParams) -> ScaleRamp:
    """(s'_max in 1/s, s''_max in 1/s^2) keeping joint acceleration and jerk within the Panda limits."""
    v = p.vel_fraction * np.asarray(panda.v_max)
    a, j = np.asarray(panda.a_max), np.asarray(panda.j_max)
    sd = float(np.min((1.0 - p.acc_fraction) * a / v)) * p.scale_margin
    sdd = float(np.min(((1.0 - p.jerk_fraction) * j - 3.0 * p.acc_fraction * a * sd) / v)) * p.scale_margin
    if sd <= 0.0 or sdd <= 0.0:
        raise RobotBridgeError("PlayerParams leave no room for the speed scale to change; lower the fractions")
    return ScaleRamp(sd, sdd)


class MotionOutlook(NamedTuple):
    """What the player can do next, for the safety monitor. Made by ``TrajectoryPlayer.outlook()`` after a
    step; describes the state the arm is in until the next step.

    t_ns: time of that step. mode: the player's mode. command: (q_rad, dq_radps, ddq_radps2), the state it
    commanded then, which a stop ordered now starts from (a robot's measured velocity lags it: a finite
    difference of positions). scale, scale_rate: s and s' (1/s) (0 unless playing).
    ramp: the ``ScaleRamp`` s follows. nominal_dq_radps (7,): q'(tau), the joint velocity at scale 1 now.
    path_rows (K, 7) and horizon_s: every nominal joint velocity q'(tau') on the path the player can play
    within the next horizon_s seconds (from tau; while stopping or stopped, from the start of the segment a
    resume plays) is c * path_rows[k] for some row k and some c in [0, 1]; peak_rows[k] is the fastest
    velocity of row k's segment (a stop fitted from it is fitted once per segment). stop: while stopping, the ``StopEnvelope`` of the stop being played
    (None otherwise), stop_elapsed_s: time since it started, stop_remaining_s: time to standstill.
    stop_now: while playing, a function giving the ``StopEnvelope`` of the stop a 0 would start from this
    state (planned on the first call only, and then the very stop the player plays; None otherwise).
    """

    t_ns: int
    mode: str
    command: tuple[np.ndarray, np.ndarray, np.ndarray]
    scale: float
    scale_rate: float
    ramp: ScaleRamp
    nominal_dq_radps: np.ndarray
    path_rows: np.ndarray
    peak_rows: np.ndarray
    horizon_s: float
    stop: StopEnvelope | None = None
    stop_elapsed_s: float = 0.0
    stop_remaining_s: float = 0.0
    stop_now: Callable[[], StopEnvelope] | None = None


class _Segment(NamedTuple):
    """A rest-to-rest straight segment q = q_from + sigma(tau) delta (sigma: 1-DoF Ruckig from 0 to 1, its
    speed rising then falling) and its speed peak, the end of the profile's acceleration phases."""

    q_from: np.ndarray
    delta: np.ndarray
    traj: object
    duration: float
    peak_tau: float
    peak_dq: np.ndarray

    def at_time(self, tau: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(q, q', q'') at path time tau."""
        p, v, a = self.traj.at_time(tau)
        return self.q_from + p[0] * self.delta, v[0] * self.delta, a[0] * self.delta

    def max_velocity(self, tau0: float, tau1: float) -> np.ndarray:
        """A row r with q'(tau) = c r, c in [0, 1], for every tau in [tau0, tau1] (the speed is unimodal)."""
        if tau0 <= self.peak_tau <= tau1:
            return self.peak_dq
        return self.traj.at_time(tau1 if tau1 < self.peak_tau else tau0)[1][0] * self.delta


class TrajectoryPlayer:
    """Plays ``waypoints_rad`` (N >= 1, 7) starting at rest at waypoints_rad[0]. Times are int ns."""

    def __init__(self, panda: PandaModel, waypoints_rad, params: PlayerParams = PlayerParams()):
        import ruckig

        wp = np.asarray(waypoints_rad, dtype=float)
        if wp.ndim != 2 or wp.shape[1] != 7 or len(wp) < 1 or not np.all(np.isfinite(wp)):
            raise RobotBridgeError(f"waypoints must be a finite (N, 7) array, got shape {wp.shape}")
        for i, q in enumerate(wp):
            if not panda.within_limits(q):
                raise RobotBridgeError(f"waypoint {i} is outside the Panda joint limits")
        self._rk = ruckig
        self.panda, self.params, self.waypoints = panda, params, wp
        self.ramp = scale_limits(panda, params)
        self.sd_max, self.sdd_max = self.ramp
        self._stops = StopPlanner(panda)
        self._seg_limits = (params.vel_fraction * np.asarray(panda.v_max),
                            params.acc_fraction * np.asarray(panda.a_max),
                            params.jerk_fraction * np.asarray(panda.j_max))
        self._seg_inp = ruckig.InputParameter(1)
        self._seg_inp.current_position, self._seg_inp.target_position = [0.0], [1.0]
        self._seg_otg = ruckig.Ruckig(1)
        s_inp = ruckig.InputParameter(1)
        s_inp.control_interface = ruckig.ControlInterface.Velocity
        s_inp.max_acceleration, s_inp.max_jerk = [self.sd_max], [self.sdd_max]
        s_inp.target_acceleration = [0.0]
        self._s_inp, self._s_otg, self._s_traj = s_inp, ruckig.Ruckig(1), ruckig.Trajectory(1)
        # the nominal segments, planned once: segment i goes from waypoint i to waypoint i + 1. A closed cycle
        # (last waypoint = first) may be played again from the start (a cyclic program does): the outlook
        # past the end then continues with the first segment.
        self._nominal = [self._plan_segment(wp[i], i + 1) for i in range(len(wp) - 1)]
        self._closed = len(wp) > 1 and bool(np.allclose(wp[0], wp[-1]))

        self.mode = "play"
        self.tau_s, self.s, self.sd = 0.0, 0.0, 0.0  # path time, scale, its derivative (1/s)
        self._goal = 1  # index of the waypoint the current segment goes to
        self._seg = self._nominal[0] if self._nominal else None
        if self._seg is None:
            self.mode = "done"
        self._q, self._dq, self._ddq = wp[0].copy(), np.zeros(7), np.zeros(7)
        self._dq_nom = _ZERO7
        self._stop_traj, self._stop_t0, self._stop_env = None, 0.0, None
        self._planned_stop = None  # (the state's dq array, trajectory, envelope): a stop planned for this state
        self._resume_cache = None  # (segment, goal, path time, rows, peaks) of the segment a resume plays
        self._t_ns: int | None = None
        self._scale, self._scale_t_ns = 0.0, None

    # -- public ------------------------------------------------------------------------------------------------
    def nominal_velocity_radps(self) -> np.ndarray:
        """q'(tau) (7,) rad/s, read-only: the joint velocity at scale 1 here."""
        return self._dq_nom

    def outlook(self) -> MotionOutlook:
        """What the arm can do next (see ``MotionOutlook``): feed it to ``SafetyMonitor.tick``."""
        t_ns = 0 if self._t_ns is None else self._t_ns
        horizon = self.params.outlook_s
        state = (self._q, self._dq, self._ddq)
        # the path time playable within the horizon: s rises at most s'_max, and never above 1
        path = horizon * min(1.0, (self.s if self.mode == "play" else 0.0) + self.sd_max * horizon)
        if self.mode == "play":
            rows, peaks = self._window_rows(self._seg, self.tau_s, path)
            return MotionOutlook(t_ns, "play", state, self.s, self.sd, self.ramp, self._dq_nom, rows, peaks,
                                 horizon, stop_now=self._stop_from_here)
        if self.mode == "done":
            return MotionOutlook(t_ns, "done", state, 0.0, 0.0, self.ramp, _ZERO7, _NO_ROWS, _NO_ROWS, horizon)
        rows, peaks = self._resume_rows(path)
        if self.mode == "stopping":
            elapsed = (t_ns - self._stop_t0) * 1e-9
            return MotionOutlook(t_ns, "stopping", state, 0.0, 0.0, self.ramp, _ZERO7, rows, peaks, horizon,
                                 self._stop_env, elapsed, max(self._stop_env.duration_s - elapsed, 0.0))
        return MotionOutlook(t_ns, "stopped", state, 0.0, 0.0, self.ramp, _ZERO7, rows, peaks, horizon)

    def step(self, t_ns: int, scale: ScaleDecision | float | None) -> JointCommand:
        """Advance to ``t_ns`` and return the joint command. ``scale``: the latest decision (its t_ns is used
        for the heartbeat), a float taken as fresh at t_ns, or None when no new scale arrived."""
        t_ns = int(t_ns)
        if isinstance(scale, ScaleDecision):
            self._scale, self._scale_t_ns = float(scale.scale), int(scale.t_ns)
        elif scale is not None:
            self._scale, self._scale_t_ns = float(scale), t_ns
        fresh = self._scale_t_ns is not None and t_ns - self._scale_t_ns <= self.params.heartbeat_budget_ns
        target = self._scale if fresh and math.isfinite(self._scale) else 0.0
        target = min(max(target, 0.0), 1.0)
        prev_t_ns = t_ns if self._t_ns is None else self._t_ns
        dt = max(t_ns - prev_t_ns, 0) * 1e-9
        self._t_ns = t_ns

        if self.mode == "stopped" and target > 0.0:
            self.mode, self.tau_s, self.s, self.sd = "play", 0.0, 0.0, 0.0  # from rest on the replanned segment
        if self.mode == "play":
            if target <= 0.0:
                # The stop starts from the last commanded state, i.e. at the previous tick.
                self._begin_stop(prev_t_ns)
            else:
                self._advance(dt, target)
        if self.mode == "stopping":
            self._follow_stop(t_ns)
        # the player never writes these arrays again (each tick makes new ones): the command shares them
        return JointCommand(t_ns, frozen(self._q), frozen(self._dq), frozen(self._ddq), self.mode)

    # -- internals ---------------------------------------------------------------------------------------------
    def _plan_segment(self, q_from, goal_index: int) -> _Segment:
        q_from = np.array(q_from, dtype=float)
        delta = self.waypoints[goal_index] - q_from
        moving = np.abs(delta) > 0.0
        traj = self._rk.Trajectory(1)
        if np.abs(delta).max() > _ARRIVED_RAD:
            # sigma's limits: the tightest joint's limit over its share of the displacement
            v, a, j = (float(np.min(lim[moving] / np.abs(delta[moving]))) for lim in self._seg_limits)
            inp = self._seg_inp
            inp.max_velocity, inp.max_acceleration, inp.max_jerk = [v], [a], [j]
            res = self._seg_otg.calculate(inp, traj)
            if res not in (self._rk.Result.Working, self._rk.Result.Finished):
                raise RobotBridgeError(f"Ruckig could not plan the segment to waypoint {goal_index}: {res}")
            # the first three phases accelerate: the speed peaks at their end
            peak_tau = min(float(sum(traj.profiles[0][0].t[:3])), traj.duration)
            duration = float(traj.duration)
        else:  # at the waypoint already (a repeated one, or a stop that ended on it): nothing to play
            peak_tau = duration = 0.0
        frozen(delta)
        peak_dq = frozen(traj.at_time(peak_tau)[1][0] * delta) if duration > 0.0 else _ZERO7
        return _Segment(frozen(q_from), delta, traj, duration, peak_tau, peak_dq)

    def _segment_after(self, goal: int) -> tuple[_Segment | None, int]:
        """The nominal segment played after the one to waypoint ``goal`` (None at the end of an open path)."""
        if goal + 1 < len(self.waypoints):
            return self._nominal[goal], goal + 1
        if self._closed:
            return self._nominal[0], 1
        return None, goal

    def _resume_rows(self, path: float) -> tuple[np.ndarray, np.ndarray]:
        """The rows of the segment a resume plays (planned at the stop): the same for every tick of a stop
        and of the rest after it, so they are made once (read-only)."""
        cached = self._resume_cache
        if cached is None or cached[0] is not self._seg or cached[1:3] != (self._goal, path):
            rows, peaks = self._window_rows(self._seg, 0.0, path)
            cached = self._resume_cache = (self._seg, self._goal, path, rows, peaks)
        return cached[3], cached[4]

    def _window_rows(self, seg: _Segment, tau: float, horizon: float) -> tuple[np.ndarray, np.ndarray]:
        """Rows bounding q' over [tau, tau + horizon] of path time, from ``seg`` on, and their segments'
        peak velocities (see MotionOutlook)."""
        rows, peaks, goal, left = [], [], self._goal, horizon
        while seg is not None:
            end = tau + left
            rows.append(seg.max_velocity(tau, min(end, seg.duration)))
            peaks.append(seg.peak_dq)
            left = end - seg.duration
            if left <= 0.0:
                break
            seg, goal = self._segment_after(goal)
            tau = 0.0
        # read-only: the monitor may then work out what depends on the rows alone once per outlook
        return (frozen(np.array(rows)), frozen(np.array(peaks))) if rows else (_NO_ROWS, _NO_ROWS)

    def _advance(self, dt: float, target: float) -> None:
        if dt > 0.0 and self.s == target and self.sd == 0.0:
            # at the commanded scale already: Ruckig's step is exactly this (checked bit for bit), for less
            self.tau_s += dt * target
        elif dt > 0.0:
            inp = self._s_inp
            inp.current_position, inp.current_velocity = [self.tau_s], [self.s]
            inp.current_acceleration, inp.target_velocity = [self.sd], [target]
            self._s_otg.calculate(inp, self._s_traj)
            tau, s, sd = self._s_traj.at_time(dt)
            self.tau_s, self.s, self.sd = tau[0], s[0], sd[0]
        # Segments are rest-to-rest, so q' = q'' = 0 at a boundary: carrying tau over is continuous.
        while self.tau_s >= self._seg.duration:
            if self._goal + 1 >= len(self.waypoints):
                self._finish()
                return
            self.tau_s -= self._seg.duration
            self._seg = self._nominal[self._goal]
            self._goal += 1
        q, qd, qdd = self._seg.at_time(max(self.tau_s, 0.0))
        qd = frozen(qd)
        self._q = q
        if self.s == 1.0 and self.sd == 0.0:  # full speed, steady (most of the time): the same numbers
            self._dq, self._ddq = qd, qdd
        else:
            self._dq = qd * self.s
            self._ddq = qdd * (self.s * self.s) + qd * self.sd
        self._dq_nom = qd

    def _finish(self) -> None:
        self.mode = "done"
        self._q = self.waypoints[-1].copy()
        self._dq, self._ddq, self._dq_nom = np.zeros(7), np.zeros(7), _ZERO7
        self.s = self.sd = 0.0

    def _stop_from_here(self) -> StopEnvelope:
        """The envelope of the stop from the current state, planned once (the monitor asks for it before a
        0, and ``_begin_stop`` then plays that stop)."""
        if self._planned_stop is None or self._planned_stop[0] is not self._dq:
            traj = self._stops.plan(self._q, self._dq, self._ddq)
            if traj is None:  # cannot happen for a state this player produced; fail loudly rather than jump
                raise RobotBridgeError("Ruckig could not plan the stop")
            self._planned_stop = (self._dq, traj, StopEnvelope(traj))
        return self._planned_stop[2]

    def _begin_stop(self, t_ns: int) -> None:
        self._stop_env = self._stop_from_here()
        traj = self._planned_stop[1]
        self.mode, self._stop_traj, self._stop_t0 = "stopping", traj, t_ns
        # The stop leaves the planned path a little: a resume replans the current segment from where the
        # stop ends, from rest (planned now, so that the outlook can show it while stopping).
        self._seg = self._plan_segment(np.asarray(traj.at_time(traj.duration)[0]), self._goal)
        self.s = self.sd = 0.0
        self._dq_nom = _ZERO7

    def _follow_stop(self, t_ns: int) -> None:
        el = (t_ns - self._stop_t0) * 1e-9
        traj = self._stop_traj
        if el >= traj.duration:
            q, _, _ = traj.at_time(traj.duration)
            self.mode = "stopped"
            self._q, self._dq, self._ddq = np.asarray(q), np.zeros(7), np.zeros(7)
            return
        q, qd, qdd = traj.at_time(el)
        self._q, self._dq, self._ddq = np.asarray(q), np.asarray(qd), np.asarray(qdd)
