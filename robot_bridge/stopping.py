"""The robot's stop: a jerk-limited Ruckig velocity-interface trajectory to zero velocity at the Panda limits.

The same planner serves the safety monitor (to *simulate* the stop for T_s and S_s) and the trajectory player
(to *execute* it), so the stop that S_p assumes is the stop the robot performs. Phase synchronisation keeps
the joint velocities proportional while braking, so the arm stays on its current joint-space direction.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .panda_model import PandaModel


@dataclass(frozen=True, eq=False)
class StopSim:
    """A simulated stop: duration_s and joint displacement travel_rad (7,) until standstill; ok=False if Ruckig failed."""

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
        inp = ruckig.InputParameter(7)
        inp.control_interface = ruckig.ControlInterface.Velocity
        inp.synchronization = ruckig.Synchronization.Phase  # falls back to Time when phase sync is impossible
        inp.max_velocity = list(panda.v_max)
        inp.max_acceleration = list(self._a)
        inp.max_jerk = list(np.asarray(panda.j_max) * jerk_fraction)
        inp.target_velocity = [0.0] * 7
        inp.target_acceleration = [0.0] * 7
        self._inp = inp
        self._otg = ruckig.Ruckig(7)

    def plan(self, q_rad, dq_radps, ddq_radps2):
        """A ruckig.Trajectory from the given state to standstill, or None when Ruckig cannot plan it."""
        inp = self._inp
        inp.current_position = q_rad
        inp.current_velocity = dq_radps
        # A measured acceleration can sit a hair outside the limit; Ruckig rejects that, so clip it.
        inp.current_acceleration = np.minimum(np.maximum(ddq_radps2, -self._a_in), self._a_in)
        traj = self._ruckig.Trajectory(7)
        try:
            res = self._otg.calculate(inp, traj)
        except Exception:  # ruckig raises RuckigError on invalid input (e.g. NaN)
            return None
        return traj if res in (self._ruckig.Result.Working, self._ruckig.Result.Finished) else None

    def simulate(self, q_rad, dq_radps, ddq_radps2) -> StopSim:
        traj = self.plan(q_rad, dq_radps, ddq_radps2)
        if traj is None:
            return StopSim(False, float("nan"), np.full(7, np.nan))
        q_end = np.asarray(traj.at_time(traj.duration)[0])
        return StopSim(True, float(traj.duration), q_end - np.asarray(q_rad, dtype=float))
