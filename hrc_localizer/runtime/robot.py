"""The simulated robot port used by `run`: robot_bridge's `SimulatedPanda` kept on the loop's clock.

`SimulatedPanda` advances one 1 kHz cycle per command. When the realtime loop misses a deadline, the
robot's own 1 kHz cycle still ran: like a real controller it interpolates the lost command(s). Here the
port feeds the inner `SimulatedPanda` the linear interpolation between the previous and the new command
for every cycle elapsed on the loop clock, so the simulated arm's time stays the loop's time. In simulated
runs exactly one cycle passes per command and the port is `SimulatedPanda` unchanged. The inner robot is
non-strict: a command it refuses is recorded in `faults` (reported in the summary) and the arm holds.
"""
from __future__ import annotations

import numpy as np


class SimRobotPort:
    """A `robot_bridge.port.RobotPort` over `SimulatedPanda(panda, q0_rad)` on `clock` (loop time, ns)."""

    def __init__(self, panda, q0_rad, clock, cycle_ns: int = 1_000_000) -> None:
        from robot_bridge.port import SimulatedPanda
        self.clock = clock
        self.cycle_ns = int(cycle_ns)
        self.inner = SimulatedPanda(panda, q0_rad=q0_rad, t0_ns=clock.now_ns(), cycle_ns=cycle_ns, strict=False)
        self._last_q = np.array(q0_rad, dtype=float)
        self._last_cmd_ns = clock.now_ns() - self.cycle_ns
        self.interpolated_cycles = 0

    @property
    def faults(self) -> list[str]:
        return self.inner.faults

    def read_state(self):
        return self.inner.read_state()

    def command(self, cmd) -> None:
        from robot_bridge.records import JointCommand
        now = self.clock.now_ns()
        n = max(1, int(round((now - self._last_cmd_ns) / self.cycle_ns)))
        q = np.asarray(cmd.q_rad, dtype=float)
        for i in range(1, n):  # cycles the loop missed: the controller interpolates the lost commands
            f = i / n
            self.inner.command(JointCommand(cmd.t_ns, self._last_q + f * (q - self._last_q), cmd.dq_radps,
                                            cmd.ddq_radps2, cmd.mode))
            self.interpolated_cycles += 1
        self.inner.command(cmd)
        self._last_q = q
        self._last_cmd_ns = now
