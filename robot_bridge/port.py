"""The robot port: the only place that talks to a robot (and, for a real one, reads its clock).

``RobotPort`` is the protocol the 1 kHz loop uses: ``read_state() -> JointState`` and ``command(JointCommand)``.
``SimulatedPanda`` is a perfect-tracking Panda in simulated time: each command is reached one cycle later,
time advances by ``cycle_ns`` per command, and like libfranka it refuses a command whose finite-difference
velocity, acceleration or jerk exceeds the limits (strict mode raises, otherwise the fault is recorded and
the arm holds).
"""

from __future__ import annotations

from typing import Protocol, runtime_checkable

import numpy as np

from .errors import RobotBridgeError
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

    def _fault(self, q: np.ndarray, x: np.ndarray) -> str:
        """Why a command failed the combined test; x = (dq, ddq, dddq) side by side (21,)."""
        if not np.isfinite(q).all():
            return "command not a finite (7,) joint position"
        if not (np.abs(x) <= self._lim_tol).all():
            i = int(np.argmax(np.abs(x) / self._lim))
            name = ("velocity", "acceleration", "jerk")[i // 7]
            return f"joint {i % 7 + 1} {name} {x[i]:.4g} exceeds {self._lim[i]:.4g} at t_ns={self._t_ns}"
        return f"joint position outside limits at t_ns={self._t_ns}"

    def read_state(self) -> JointState:
        # the state arrays are frozen (read-only, never written after creation): JointState shares them
        return JointState(self._t_ns, self._q, self._dq, self._ddq)

    def command(self, cmd: JointCommand) -> None:
        q = np.asarray(cmd.q_rad, dtype=float)
        fault = None
        if q.shape != (7,):
            fault = "command not a finite (7,) joint position"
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
            self.faults.append(fault)
            if self.strict:
                raise RobotBridgeError(f"simulated Panda refused the command: {fault}")
            self._dq, self._ddq = _ZERO7, _ZERO7  # libfranka-style reflex: hold
            return
        self._q, self._dq, self._ddq = read_only(q), frozen(dq), frozen(ddq)


_ZERO7 = frozen(np.zeros(7))
