"""The robot port: the only place that talks to a robot (and, for a real one, reads its clock).

``RobotPort`` is the protocol the 1 kHz loop uses: ``read_state() -> JointState`` and ``command(JointCommand)``.
``SimulatedPanda`` is a perfect-tracking Panda in simulated time: each command is reached one cycle later,
time advances by ``cycle_ns`` per command, and like libfranka it refuses a command whose finite-difference
velocity, acceleration or jerk exceeds the limits. Strict mode raises at once; otherwise the refusal is a
reflex, as on the real robot: the arm holds, later commands are ignored, and the next ``read_state`` raises
``RobotFault`` (libfranka's ``readOnce`` raises its ``ControlException`` the same way), so nothing goes on
reading a frozen arm as a healthy one.
"""

from __future__ import annotations

from typing import Protocol, runtime_checkable

import numpy as np

from .errors import RobotBridgeError, RobotFault
from .panda_model import PandaModel
from .records import JointCommand, JointState, frozen, read_only

CYCLE_NS = 1_000_000  # 1 kHz


@runtime_checkable
class RobotPort(Protocol):
    def read_state(self) -> JointState: ...

    def command(self, cmd: JointCommand) -> None: ...


class SimulatedPanda:
    """Simulated Panda at ``q0_rad`` (7,), simulated time starting at ``t0_ns``."""

    def __init__(self, panda: PandaModel, q0_rad=None, t0_ns: int = 0, cycle_ns: int = CYCLE_NS,
                 strict: bool = True, limit_tol: float = 1e-6):
        self.panda = panda
        q0 = np.array(panda.q_ready if q0_rad is None else q0_rad, dtype=float)
        self._q, self._dq, self._ddq = frozen(q0), _ZERO7, _ZERO7
        self._t_ns, self.cycle_ns, self.strict = int(t0_ns), int(cycle_ns), strict
        self._dt_s = self.cycle_ns * 1e-9
        # velocity, acceleration and jerk limits side by side (21,), with the tolerance, for one comparison
        self._lim = np.concatenate((panda.v_max, panda.a_max, panda.j_max))
        self._lim_tol = self._lim * (1.0 + limit_tol)
        # (q, dq, ddq, dddq) side by side: position limits (1e-9 rad slack), then the derivative limits
        self._lo = np.concatenate((panda.q_min - 1e-9, -self._lim_tol))
        self._hi = np.concatenate((panda.q_max + 1e-9, self._lim_tol))
        self.faults: list[str] = []
        self.reflex: RobotFault | None = None  # the reflex the arm is in (non-strict mode), None while it follows

    def _fault(self, q: np.ndarray, x: np.ndarray) -> tuple[str, str]:
        """(why a command failed the combined test, libfranka's name of that error); x = (dq, ddq, dddq)
        side by side (21,)."""
        if not np.isfinite(q).all():
            return "command not a finite (7,) joint position", _POSITION_ERROR
        if not (np.abs(x) <= self._lim_tol).all():
            i = int(np.argmax(np.abs(x) / self._lim))
            name = ("velocity", "acceleration", "jerk")[i // 7]
            return (f"joint {i % 7 + 1} {name} {x[i]:.4g} exceeds {self._lim[i]:.4g} at t_ns={self._t_ns}",
                    _LIBFRANKA_ERRORS[name])
        return f"joint position outside limits at t_ns={self._t_ns}", _POSITION_ERROR

    def read_state(self) -> JointState:
        if self.reflex is not None:
            raise self.reflex
        # the state arrays are frozen (read-only, never written after creation): JointState shares them
        return JointState(self._t_ns, self._q, self._dq, self._ddq)

    def command(self, cmd: JointCommand) -> None:
        if self.reflex is not None:  # in reflex the robot takes no commands (read_state reports it)
            self._t_ns += self.cycle_ns
            return
        q = np.asarray(cmd.q_rad, dtype=float)
        if q is self._q and self._dq is _ZERO7 and self._ddq is _ZERO7:
            # at rest and told to stay (the player repeats its read-only position): every difference is 0
            self._t_ns += self.cycle_ns
            return
        fault = None
        if q.shape != (7,):
            fault = "command not a finite (7,) joint position", _POSITION_ERROR
        else:
            dt = self._dt_s
            dq = (q - self._q) / dt
            ddq = (dq - self._dq) / dt
            dddq = (ddq - self._ddq) / dt
            x = np.concatenate((q, dq, ddq, dddq))
            # one test for the usual good command (NaN fails every comparison), then say what is wrong
            if not ((x >= self._lo) & (x <= self._hi)).all():
                fault = self._fault(q, x[7:])
        self._t_ns += self.cycle_ns
        if fault is not None:
            why, flag = fault
            self.faults.append(why)
            if self.strict:
                raise RobotBridgeError(f"simulated Panda refused the command: {why}")
            self.reflex = RobotFault(f"the simulated Panda refused a command and stopped (reflex): {why}", (flag,))
            self._dq, self._ddq = _ZERO7, _ZERO7  # libfranka-style reflex: hold
            return
        # an arm come to rest reports the shared zero arrays (the same values): its next commands take the
        # at-rest shortcut above
        self._q = read_only(q)
        self._dq = _ZERO7 if dq.tobytes() == _ZERO_BYTES else frozen(dq)
        self._ddq = _ZERO7 if ddq.tobytes() == _ZERO_BYTES else frozen(ddq)


_ZERO7 = frozen(np.zeros(7))
_ZERO_BYTES = _ZERO7.tobytes()  # +0.0 only: a -0.0 keeps its own array
# libfranka's names (franka::Errors) of the joint motion generator errors the limit test stands for
_POSITION_ERROR = "joint_motion_generator_position_limits_violation"
_LIBFRANKA_ERRORS = {"velocity": "joint_motion_generator_velocity_limits_violation",
                     "acceleration": "joint_motion_generator_velocity_discontinuity",
                     "jerk": "joint_motion_generator_acceleration_discontinuity"}
