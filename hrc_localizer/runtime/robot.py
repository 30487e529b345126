"""The simulated robot port used by `run`: robot_bridge's `SimulatedPanda` kept on the loop's clock.

`SimulatedPanda` advances one 1 kHz cycle per command. When the realtime loop misses a deadline, the
robot's own 1 kHz cycle still ran: like a real controller it interpolates the lost command(s). Here the
port feeds the inner `SimulatedPanda` a quintic (position, velocity, acceleration) interpolation between the previous and the new command
for every cycle elapsed between the two commands' cycle times (`cmd.t_ns`, on the loop's deadline grid), so the simulated arm's time stays the loop's time. In simulated
runs exactly one cycle passes per command and the port is `SimulatedPanda` unchanged. The inner robot is
non-strict: a command it refuses is recorded in `faults` (reported in the summary) and the arm holds.
"""
from __future__ import annotations

import numpy as np

from robot_bridge.records import JointCommand


class SimRobotPort:
    """A `robot_bridge.port.RobotPort` over `SimulatedPanda(panda, q0_rad)` on `clock` (loop time, ns)."""

    def __init__(self, panda, q0_rad, clock, cycle_ns: int = 1_000_000) -> None:
        from robot_bridge.port import SimulatedPanda
        self.clock = clock
        self.cycle_ns = int(cycle_ns)
        self.inner = SimulatedPanda(panda, q0_rad=q0_rad, t0_ns=clock.now_ns(), cycle_ns=cycle_ns, strict=False)
        self._last_q = np.array(q0_rad, dtype=float)
        self._last_dq, self._last_ddq = np.zeros(7), np.zeros(7)
        self._last_cmd_ns = clock.now_ns() - self.cycle_ns  # commands carry their cycle's time (cmd.t_ns)

    @property
    def faults(self) -> list[str]:
        return self.inner.faults

    def read_state(self):
        return self.inner.read_state()

    def command(self, cmd) -> None:
        now = int(cmd.t_ns)
        step = now - self._last_cmd_ns
        n = 1 if step == self.cycle_ns else max(1, int(round(step / self.cycle_ns)))
        q, dq, ddq = cmd.q_rad, cmd.dq_radps, cmd.ddq_radps2
        if n > 1:  # cycles the loop missed: the controller interpolates the lost commands (quintic Hermite)
            T = n * self.cycle_ns * 1e-9
            q, dq, ddq = (np.asarray(x, dtype=float) for x in (q, dq, ddq))
            c = _quintic(*(np.asarray(x, dtype=float) for x in (self._last_q, self._last_dq, self._last_ddq)),
                         q, dq, ddq, T)
            for i in range(1, n):
                tau = i * self.cycle_ns * 1e-9
                qi = c[0] + tau * (c[1] + tau * (c[2] + tau * (c[3] + tau * (c[4] + tau * c[5]))))
                self.inner.command(JointCommand(now - (n - i) * self.cycle_ns, qi, dq, ddq, cmd.mode))
        self.inner.command(cmd)
        self._last_q, self._last_dq, self._last_ddq = q, dq, ddq
        self._last_cmd_ns = now


def _quintic(p0, v0, a0, p1, v1, a1, T):
    """Coefficients c0..c5 of the quintic matching position, velocity and acceleration at 0 and T (s)."""
    d = p1 - p0
    return (p0, v0, a0 / 2.0,
            (20 * d - (8 * v1 + 12 * v0) * T - (3 * a0 - a1) * T ** 2) / (2 * T ** 3),
            (-30 * d + (14 * v1 + 16 * v0) * T + (3 * a0 - 2 * a1) * T ** 2) / (2 * T ** 4),
            (12 * d - 6 * (v1 + v0) * T - (a0 - a1) * T ** 2) / (2 * T ** 5))
