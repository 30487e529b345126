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
        self._t_ns, self.cycle_ns, self.strict, self.tol = int(t0_ns), int(cycle_ns), strict, limit_tol
        self._dt_s = self.cycle_ns * 1e-9
        # velocity, acceleration and jerk limits side by side (21,), with the tolerance, for one comparison
        self._lim = np.concatenate((panda.v_max, panda.a_max, panda.j_max))
        self._lim_tol = self._lim * (1.0 + limit_tol)
        self._q_lo, self._q_hi = panda.q_min - 1e-9, panda.q_max + 1e-9
        self.faults: list[str] = []

    def read_state(self) -> JointState:
        # the state arrays are frozen (read-only, never written after creation): JointState shares them
        return JointState(self._t_ns, self._q, self._dq, self._ddq)

    def command(self, cmd: JointCommand) -> None:
        q = np.asarray(cmd.q_rad, dtype=float)
        fault = None
        if q.shape != (7,) or not np.isfinite(q).all():
            fault = "command not a finite (7,) joint position"
        else:
            dt = self._dt_s
            dq = (q - self._q) / dt
            ddq = (dq - self._dq) / dt
            dddq = (ddq - self._ddq) / dt
            x = np.concatenate((dq, ddq, dddq))
            if (np.abs(x) > self._lim_tol).any():
                i = int(np.argmax(np.abs(x) / self._lim))
                name = ("velocity", "acceleration", "jerk")[i // 7]
                fault = f"joint {i % 7 + 1} {name} {x[i]:.4g} exceeds {self._lim[i]:.4g} at t_ns={self._t_ns}"
            elif ((q < self._q_lo) | (q > self._q_hi)).any():
                fault = f"joint position outside limits at t_ns={self._t_ns}"
        self._t_ns += self.cycle_ns
        if fault is not None:
            self.faults.append(fault)
            if self.strict:
                raise RobotBridgeError(f"simulated Panda refused the command: {fault}")
            self._dq, self._ddq = _ZERO7, _ZERO7  # libfranka-style reflex: hold
            return
        self._q, self._dq, self._ddq = read_only(q), frozen(dq), frozen(ddq)


_ZERO7 = frozen(np.zeros(7))
