"""The robot's stop: a jerk-limited Ruckig velocity-interface trajectory to zero velocity at the Panda limits.

The same planner serves the safety monitor (to *simulate* the stop for T_s and S_s) and the trajectory player
(to *execute* it), so the stop that S_p assumes is the stop the robot performs. Phase synchronisation keeps
the joint velocities proportional while braking where Ruckig can; it falls back to time synchronisation, and
then the stop leaves the joint-space line a little and a joint can briefly speed up: ``StopEnvelope`` bounds
every velocity of a planned stop exactly.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

from .panda_model import PandaModel


class StopSim(NamedTuple):
    """A simulated stop: duration_s and joint displacement travel_rad (7,) until standstill; ok=False if Ruckig
    failed. (A NamedTuple: one is made every millisecond, and a frozen dataclass costs three times as much.)"""

    ok: bool
    duration_s: float
    travel_rad: np.ndarray


class StopPlanner:
    """Plans stops from (q, dq, ddq). ``acc_fraction`` / ``jerk_fraction`` of the Panda limits (default 1.0)."""

    def __init__(self, panda: PandaModel, acc_fraction: float = 1.0, jerk_fraction: float = 1.0):
        import ruckig

        self._ruckig = ruckig
        self._a = np.asarray(panda.a_max) * acc_fraction
        self._a_in = 0.999 * self._a
        self._otg = ruckig.Ruckig(7)
        self._inp = self._input(panda, jerk_fraction)
        # simulate(): the profile does not depend on the position, so it starts at 0 and the end position
        # is the travel; one trajectory object is reused (only its duration and end are read)
        self._sim_inp = self._input(panda, jerk_fraction)
        self._sim_inp.current_position = [0.0] * 7
        self._sim_traj = ruckig.Trajectory(7)
        self._working, self._finished = ruckig.Result.Working, ruckig.Result.Finished
        self._clip_of, self._clip = None, []
        self._last_sim: tuple[list, list, StopSim] | None = None  # (velocity, clipped acceleration, stop)

    def _input(self, panda: PandaModel, jerk_fraction: float):
        ruckig = self._ruckig
        inp = ruckig.InputParameter(7)
        inp.control_interface = ruckig.ControlInterface.Velocity
        inp.synchronization = ruckig.Synchronization.Phase  # falls back to Time when phase sync is impossible
        inp.max_velocity = list(panda.v_max)
        inp.max_acceleration = list(self._a)
        inp.max_jerk = list(np.asarray(panda.j_max) * jerk_fraction)
        inp.target_velocity = [0.0] * 7
        inp.target_acceleration = [0.0] * 7
        return inp

    def _state_lists(self, dq_radps, ddq_radps2) -> tuple[list, list]:
        # lists: pybind11 converts them several times faster than numpy arrays
        dq = (dq_radps if type(dq_radps) is np.ndarray else np.asarray(dq_radps, dtype=float)).tolist()
        return dq, self._clipped(ddq_radps2)

    def _calculate(self, inp, dq: list, ddq: list, traj) -> bool:
        inp.current_velocity, inp.current_acceleration = dq, ddq
        try:
            res = self._otg.calculate(inp, traj)
        except Exception:  # ruckig raises RuckigError on invalid input (e.g. NaN)
            return False
        return res is self._working or res is self._finished

    def _clipped(self, ddq_radps2) -> list:
        """A measured acceleration can sit a hair outside the limit; Ruckig rejects that, so clip it. The
        monitor simulates two stops from one read-only state array: the second reuses the first's result."""
        if ddq_radps2 is self._clip_of:
            return self._clip
        clip = np.minimum(np.maximum(ddq_radps2, -self._a_in), self._a_in).tolist()
        read_only = type(ddq_radps2) is np.ndarray and not ddq_radps2.flags.writeable
        self._clip_of, self._clip = (ddq_radps2 if read_only else None), clip
        return clip

    def plan(self, q_rad, dq_radps, ddq_radps2):
        """A ruckig.Trajectory from the given state to standstill, or None when Ruckig cannot plan it."""
        self._inp.current_position = np.asarray(q_rad, dtype=float).tolist()
        traj = self._ruckig.Trajectory(7)
        return traj if self._calculate(self._inp, *self._state_lists(dq_radps, ddq_radps2), traj) else None

    def simulate(self, q_rad, dq_radps, ddq_radps2) -> StopSim:
        """Duration and joint travel of the stop from (dq, ddq); q_rad is not needed (kept for symmetry
        with ``plan``). The same (dq, ddq) as the last call gives the same stop (the same object, its travel
        read-only): an arm at rest asks for the stop from rest every millisecond."""
        dq, ddq = self._state_lists(dq_radps, ddq_radps2)
        last = self._last_sim
        if last is not None and last[0] == dq and last[1] == ddq:
            return last[2]
        traj = self._sim_traj
        if not self._calculate(self._sim_inp, dq, ddq, traj):
            stop = StopSim(False, float("nan"), np.full(7, np.nan))
        else:
            stop = StopSim(True, float(traj.duration), np.array(traj.at_time(traj.duration)[0]))
        stop.travel_rad.setflags(write=False)
        self._last_sim = (dq, ddq, stop)
        return stop




_FLOAT_TOL_RADPS = 1e-9  # rounding of the profiles' phase ends (a stop ends at 1e-17 rad/s, not 0)


class StopEnvelope:
    """The joint velocities a planned stop (a ruckig.Trajectory) can still reach: ``box(el_s, dq_now)`` gives
    each DoF's lowest and highest velocity over [el_s, end] and at rest after it, exactly. Per constant-jerk
    phase the velocity is a parabola, so its extremes are at the phase ends or where the acceleration crosses
    0: a stop can overshoot its start speed while the jerk limit turns a rising acceleration, and can cross 0
    when it starts braking hard at a low speed. After ``monotone_from_s`` every DoF only falls toward 0, so the
    box is the current velocity and 0 (widened by 1e-9 rad/s of rounding). Built once per stop (it reads the
    profiles: about 30 us)."""

    def __init__(self, traj):
        self.duration_s = float(traj.duration)
        self._phases = []  # per DoF: [(start_s, duration_s, v, a, j), ...]
        self._suffix = []  # per DoF: [(lo, hi) over phase k and all later ones and rest, ...]
        monotone_from = 0.0
        for dof in traj.profiles[0]:
            rows, t0 = [], 0.0
            for part in ((dof.brake, dof) if dof.brake.duration > 0.0 else (dof,)):
                durations, v, a, j = part.t, part.v, part.a, part.j  # each read converts a list: once
                for k, d in enumerate(durations):
                    if d > 0.0:
                        rows.append((t0, d, v[k], a[k], j[k]))
                        t0 += d
            suffix, lo, hi, falling_from = [], 0.0, 0.0, t0
            for start, d, v, a, j in reversed(rows):
                p_lo, p_hi = _phase_extremes(v, a, j, 0.0, d)
                # monotone toward 0 over this phase, and the later ones were too: extremes {v(start), 0}
                v_lo, v_hi = min(v, 0.0) - _FLOAT_TOL_RADPS, max(v, 0.0) + _FLOAT_TOL_RADPS
                if falling_from == start + d and v_lo <= min(p_lo, lo) and max(p_hi, hi) <= v_hi:
                    falling_from = start
                lo, hi = min(lo, p_lo), max(hi, p_hi)
                suffix.append((lo, hi))
            suffix.reverse()
            self._phases.append(rows)
            self._suffix.append(suffix)
            monotone_from = max(monotone_from, falling_from)
        self.monotone_from_s = monotone_from

    def box(self, el_s: float, dq_now) -> tuple[np.ndarray, np.ndarray]:
        """(lo, hi) (7,) rad/s: every velocity of the stop from ``el_s`` (s since its start) on; ``dq_now``
        (7,) is its velocity at el_s (the fast answer once the stop only falls)."""
        if el_s >= self.monotone_from_s:
            dq = np.asarray(dq_now, dtype=float)
            return np.minimum(dq, 0.0) - _FLOAT_TOL_RADPS, np.maximum(dq, 0.0) + _FLOAT_TOL_RADPS
        lo, hi = [], []
        for rows, suffix in zip(self._phases, self._suffix):
            d_lo = d_hi = 0.0  # at rest after the stop
            for k, (start, d, v, a, j) in enumerate(rows):
                if el_s < start + d:
                    p_lo, p_hi = _phase_extremes(v, a, j, max(el_s - start, 0.0), d)
                    later = suffix[k + 1] if k + 1 < len(suffix) else (0.0, 0.0)
                    d_lo, d_hi = min(p_lo, later[0], 0.0), max(p_hi, later[1], 0.0)
                    break
            lo.append(d_lo)
            hi.append(d_hi)
        return np.array(lo), np.array(hi)


def _phase_extremes(v: float, a: float, j: float, t_from: float, t_to: float) -> tuple[float, float]:
    """Lowest and highest velocity over [t_from, t_to] of a phase that starts at (v, a) with jerk j."""
    v0 = v + a * t_from + 0.5 * j * t_from * t_from
    v1 = v + a * t_to + 0.5 * j * t_to * t_to
    lo, hi = min(v0, v1), max(v0, v1)
    if j != 0.0 and t_from < -a / j < t_to:
        vi = v - a * a / (2.0 * j)
        lo, hi = min(lo, vi), max(hi, vi)
    return lo, hi
