"""The robot's stop: a jerk-limited Ruckig velocity-interface trajectory to zero velocity at the Panda limits.

The same planner serves the safety monitor (to *simulate* the stop for T_s and S_s) and the trajectory player
(to *execute* it), so the stop that S_p assumes is the stop the robot performs. Phase synchronisation keeps
the joint velocities proportional while braking, so the arm stays on its current joint-space direction.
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

    def _calculate(self, inp, dq_radps, ddq_radps2, traj) -> bool:
        # lists: pybind11 converts them several times faster than numpy arrays
        inp.current_velocity = (dq_radps if type(dq_radps) is np.ndarray else np.asarray(dq_radps, dtype=float)).tolist()
        inp.current_acceleration = self._clipped(ddq_radps2)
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
        return traj if self._calculate(self._inp, dq_radps, ddq_radps2, traj) else None

    def simulate(self, q_rad, dq_radps, ddq_radps2) -> StopSim:
        """Duration and joint travel of the stop from (dq, ddq); q_rad is not needed (kept for symmetry
        with ``plan``)."""
        traj = self._sim_traj
        if not self._calculate(self._sim_inp, dq_radps, ddq_radps2, traj):
            return StopSim(False, float("nan"), np.full(7, np.nan))
        return StopSim(True, float(traj.duration), np.array(traj.at_time(traj.duration)[0]))
