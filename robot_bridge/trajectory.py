"""Trajectory player: a nominal Ruckig joint trajectory played at the safety monitor's speed scale.

The nominal trajectory is rest-to-rest Ruckig segments between waypoints, planned at a fraction of the Panda
limits (``PlayerParams``). It is played through ``at_time(tau)`` with d(tau)/dt = s; s itself is the velocity
of a 1-DoF jerk-limited Ruckig (velocity interface) whose target is the commanded scale, so

    dq = q'(tau) s,   ddq = q''(tau) s^2 + q'(tau) s',   dddq = q''' s^3 + 3 q'' s s' + q' s''.

The limits on s' and s'' are derived from the nominal fractions so that these stay within the Panda limits
whatever the scale does. A scale of 0 (or no fresh scale within ``heartbeat_budget_ns``) stops the arm
through the Ruckig velocity interface with target velocity 0 at the full Panda limits (the same stop the
monitor simulates); after standstill a positive scale replans the current segment from where the arm stopped
and ramps s up from 0, so the resume is smooth.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from .errors import RobotBridgeError
from .panda_model import PandaModel
from .records import JointCommand, ScaleDecision, frozen
from .stopping import StopPlanner

_ZERO7 = frozen(np.zeros(7))


@dataclass(frozen=True)
class PlayerParams:
    """vel/acc/jerk_fraction: nominal trajectory limits as fractions of the Panda limits. scale_margin: safety
    factor on the derived limits of s' (1/s) and s'' (1/s^2). heartbeat_budget_ns: a scale older than this
    counts as 0 (stop)."""

    vel_fraction: float = 0.8
    acc_fraction: float = 0.4
    jerk_fraction: float = 0.4
    scale_margin: float = 0.9
    heartbeat_budget_ns: int = 10_000_000

    def __post_init__(self) -> None:
        for name in ("vel_fraction", "acc_fraction", "jerk_fraction", "scale_margin"):
            v = getattr(self, name)
            if not 0.0 < v < 1.0 + (name == "vel_fraction" or name == "scale_margin"):
                raise RobotBridgeError(f"PlayerParams.{name} must be in (0, 1), got {v}")
        if self.heartbeat_budget_ns <= 0:
            raise RobotBridgeError("PlayerParams.heartbeat_budget_ns must be > 0")


def scale_limits(panda: PandaModel, p: PlayerParams) -> tuple[float, float]:
    """(s'_max in 1/s, s''_max in 1/s^2) keeping joint acceleration and jerk within the Panda limits."""
    v = p.vel_fraction * np.asarray(panda.v_max)
    a, j = np.asarray(panda.a_max), np.asarray(panda.j_max)
    sd = float(np.min((1.0 - p.acc_fraction) * a / v)) * p.scale_margin
    sdd = float(np.min(((1.0 - p.jerk_fraction) * j - 3.0 * p.acc_fraction * a * sd) / v)) * p.scale_margin
    if sd <= 0.0 or sdd <= 0.0:
        raise RobotBridgeError("PlayerParams leave no room for the speed scale to change; lower the fractions")
    return sd, sdd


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
        self.sd_max, self.sdd_max = scale_limits(panda, params)
        self._stops = StopPlanner(panda)
        self._seg_inp = ruckig.InputParameter(7)
        self._seg_inp.synchronization = ruckig.Synchronization.Phase  # straight lines in joint space
        self._seg_inp.max_velocity = list(params.vel_fraction * np.asarray(panda.v_max))
        self._seg_inp.max_acceleration = list(params.acc_fraction * np.asarray(panda.a_max))
        self._seg_inp.max_jerk = list(params.jerk_fraction * np.asarray(panda.j_max))
        self._seg_otg = ruckig.Ruckig(7)
        s_inp = ruckig.InputParameter(1)
        s_inp.control_interface = ruckig.ControlInterface.Velocity
        s_inp.max_acceleration, s_inp.max_jerk = [self.sd_max], [self.sdd_max]
        s_inp.target_acceleration = [0.0]
        self._s_inp, self._s_otg, self._s_traj = s_inp, ruckig.Ruckig(1), ruckig.Trajectory(1)

        self.mode = "play"
        self.tau_s, self.s, self.sd = 0.0, 0.0, 0.0  # path time, scale, its derivative (1/s)
        self._goal = 1  # index of the waypoint the current segment goes to
        self._seg = self._plan_segment(wp[0], self._goal) if len(wp) > 1 else None
        if self._seg is None:
            self.mode = "done"
        self._q, self._dq, self._ddq = wp[0].copy(), np.zeros(7), np.zeros(7)
        self._dq_nom = _ZERO7
        self._stop_traj, self._stop_t0 = None, 0.0
        self._t_ns: int | None = None
        self._scale, self._scale_t_ns = 0.0, None

    # -- public ------------------------------------------------------------------------------------------------
    def nominal_velocity_radps(self) -> np.ndarray:
        """q'(tau) (7,) rad/s, read-only: the joint velocity at scale 1 here (feed it to ``SafetyMonitor.tick``)."""
        return self._dq_nom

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
            self._resume()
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
    def _plan_segment(self, q_from, goal_index: int):
        inp = self._seg_inp
        inp.current_position = list(q_from)
        inp.current_velocity = [0.0] * 7
        inp.current_acceleration = [0.0] * 7
        inp.target_position = list(self.waypoints[goal_index])
        inp.target_velocity = [0.0] * 7
        inp.target_acceleration = [0.0] * 7
        traj = self._rk.Trajectory(7)
        res = self._seg_otg.calculate(inp, traj)
        if res not in (self._rk.Result.Working, self._rk.Result.Finished):
            raise RobotBridgeError(f"Ruckig could not plan the segment to waypoint {goal_index}: {res}")
        return traj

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
            self._goal += 1
            self._seg = self._plan_segment(self.waypoints[self._goal - 1], self._goal)
        q, qd, qdd = self._seg.at_time(max(self.tau_s, 0.0))
        qd, qdd = frozen(np.asarray(qd)), np.asarray(qdd)
        self._q = np.asarray(q)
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

    def _begin_stop(self, t_ns: int) -> None:
        traj = self._stops.plan(self._q, self._dq, self._ddq)
        if traj is None:  # cannot happen for a state this player produced; fail loudly rather than jump
            raise RobotBridgeError("Ruckig could not plan the stop")
        self.mode, self._stop_traj, self._stop_t0 = "stopping", traj, t_ns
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

    def _resume(self) -> None:
        # The stop left the planned path a little: replan the current segment from here, from rest.
        self._seg = self._plan_segment(self._q, self._goal)
        self.mode, self.tau_s, self.s, self.sd = "play", 0.0, 0.0, 0.0
