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
from .records import JointCommand, JointState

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
        self._q, self._dq, self._ddq = q0, np.zeros(7), np.zeros(7)
        self._t_ns, self.cycle_ns, self.strict, self.tol = int(t0_ns), int(cycle_ns), strict, limit_tol
        self.faults: list[str] = []

    def read_state(self) -> JointState:
        return JointState(self._t_ns, self._q.copy(), self._dq.copy(), self._ddq.copy())

    def command(self, cmd: JointCommand) -> None:
        dt = self.cycle_ns * 1e-9
        q = np.asarray(cmd.q_rad, dtype=float)
        fault = None
        if q.shape != (7,) or not np.all(np.isfinite(q)):
            fault = "command not a finite (7,) joint position"
        else:
            dq = (q - self._q) / dt
            ddq = (dq - self._dq) / dt
            dddq = (ddq - self._ddq) / dt
            p, k = self.panda, 1.0 + self.tol
            for name, x, lim in (("velocity", dq, p.v_max), ("acceleration", ddq, p.a_max), ("jerk", dddq, p.j_max)):
                over = np.abs(x) > lim * k
                if np.any(over):
                    i = int(np.argmax(np.abs(x) / lim))
                    fault = f"joint {i + 1} {name} {x[i]:.4g} exceeds {lim[i]:.4g} at t_ns={self._t_ns}"
                    break
            if fault is None and not p.within_limits(q, 1e-9):
                fault = f"joint position outside limits at t_ns={self._t_ns}"
        self._t_ns += self.cycle_ns
        if fault is not None:
            self.faults.append(fault)
            if self.strict:
                raise RobotBridgeError(f"simulated Panda refused the command: {fault}")
            self._dq, self._ddq = np.zeros(7), np.zeros(7)  # libfranka-style reflex: hold
            return
        self._q, self._dq, self._ddq = q, dq, ddq
