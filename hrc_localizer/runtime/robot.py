"""The simulated robot port used by `run`: robot_bridge's `SimulatedPanda` kept on the loop's clock.

`SimulatedPanda` advances one 1 kHz cycle per command. When the realtime loop misses deadlines, the
robot's own 1 kHz cycle still ran: the port fills the lost cycles (`cmd.t_ns` is on the loop's deadline
grid, so the cycles between two commands are known) with positions the Panda's finite-difference limit
test accepts, so the simulated arm's time stays the loop's time:

* when the new command lies on robot_bridge's stop (`stopping.StopPlanner`, at the Panda limits) from the
  command before the program's stop began (where `TrajectoryPlayer` starts it), the lost cycles are that
  stop itself. A stop at the limits is time-optimal: no other trajectory reaches its state in the same
  time within the limits, so this is the only bridge that can work there;
* otherwise a jerk-limited Ruckig trajectory (position interface, time-synchronised, at the Panda limits)
  from the previous command's state (position, velocity, acceleration) to the new command's, taking
  exactly the elapsed cycles.

(The earlier quintic through the two states overshot the acceleration limit by 0.6 % across a 27 ms stall
onto a stop; the Panda froze and refused every later command while the monitor read its frozen state as
an arm at rest, scale 1.0 `clear`.) In simulated runs exactly one cycle passes per command and the port is
`SimulatedPanda` unchanged.

The inner robot is non-strict: a command it refuses puts it in reflex (the arm holds) and the next
`read_state` raises `robot_bridge.errors.RobotFault`, which ends the run with that message and a complete
recording, as a reflex of the real robot does (`FrankaPort`). When neither bridge makes the lost cycles in
the time that elapsed, the command reaches the Panda as the jump it is, and the Panda refuses it.

The bridge needs the command that follows the stall, so the state read at the first tick after a stall is
the one from before it (its age is the stall); past the monitor's `robot_state_budget_ns` (5 ms) the monitor
answers it with `robot_state_stale` (scale 0, then its resume hold), the fail-safe reading of a state it
has not seen for that long.
"""
from __future__ import annotations

import numpy as np

from robot_bridge.records import JointCommand

DURATION_TOL_S = 1e-6      # a Ruckig bridge longer than the lost cycles by more than this cannot make them
ON_STOP_TOL_RAD = 1e-9     # a command this close to the stop's position at its time lies on the stop
STOP_MODES = ("stopping", "stopped")  # `TrajectoryPlayer` command modes of its stop


class SimRobotPort:
    """A `robot_bridge.port.RobotPort` over `SimulatedPanda(panda, q0_rad)` on `clock` (loop time, ns)."""

    def __init__(self, panda, q0_rad, clock, cycle_ns: int = 1_000_000) -> None:
        from robot_bridge.port import SimulatedPanda
        self.clock = clock
        self.cycle_ns = int(cycle_ns)
        self.inner = SimulatedPanda(panda, q0_rad=q0_rad, t0_ns=clock.now_ns(), cycle_ns=cycle_ns, strict=False)
        self._bridge = _LostCycleBridge(panda, self.cycle_ns)
        self._last_q = np.array(q0_rad, dtype=float)
        self._last_dq, self._last_ddq = np.zeros(7), np.zeros(7)
        self._last_cmd_ns = clock.now_ns() - self.cycle_ns  # commands carry their cycle's time (cmd.t_ns)
        self._last_mode = ""
        self._stop_from: tuple | None = None  # (q, dq, ddq, t_ns) of the command the current stop began at

    @property
    def faults(self) -> list[str]:
        return self.inner.faults

    def read_state(self):
        """The arm's state (raises `RobotFault` once the Panda is in reflex)."""
        return self.inner.read_state()

    def command(self, cmd) -> None:
        now = int(cmd.t_ns)
        if cmd.mode in STOP_MODES and self._last_mode not in STOP_MODES:  # the player's stop starts here
            self._stop_from = (self._last_q, self._last_dq, self._last_ddq, self._last_cmd_ns)
        step = now - self._last_cmd_ns
        n = 1 if step == self.cycle_ns else max(1, int(round(step / self.cycle_ns)))
        if n > 1:  # cycles the loop missed: the controller ran them
            stop = self._stop_from if cmd.mode in STOP_MODES else None
            for i, q in enumerate(self._bridge.positions(self._last_q, self._last_dq, self._last_ddq, cmd, n,
                                                         stop), start=1):
                self.inner.command(JointCommand(now - (n - i) * self.cycle_ns, q, cmd.dq_radps, cmd.ddq_radps2,
                                                cmd.mode))
        self.inner.command(cmd)
        self._last_q, self._last_dq, self._last_ddq = cmd.q_rad, cmd.dq_radps, cmd.ddq_radps2
        self._last_cmd_ns, self._last_mode = now, cmd.mode


class _LostCycleBridge:
    """Positions for lost cycles: along robot_bridge's stop, or a Ruckig trajectory between two commands."""

    def __init__(self, panda, cycle_ns: int) -> None:
        import ruckig
        from robot_bridge.stopping import StopPlanner
        self._dt_s = cycle_ns * 1e-9
        self._stops = StopPlanner(panda)
        self._stop_key: int | None = None  # origin time of the cached stop plan
        self._stop_traj = None
        self._otg = ruckig.Ruckig(7)
        self._traj = ruckig.Trajectory(7)
        self._ok = (ruckig.Result.Working, ruckig.Result.Finished)
        inp = self._inp = ruckig.InputParameter(7)
        inp.max_velocity, inp.max_acceleration, inp.max_jerk = (
            list(x) for x in (panda.v_max, panda.a_max, panda.j_max))

    def positions(self, q0, dq0, ddq0, cmd, n: int, stop: tuple | None) -> list[np.ndarray]:
        """Joint positions (7,) at the n - 1 cycles between the previous command (q0, dq0, ddq0) and `cmd`,
        n cycles later; `stop` = (q, dq, ddq, t_ns) where the program's current stop began, if it is in
        one. Empty when no bridge makes it."""
        if stop is not None:
            qs = self._along_stop(stop, int(cmd.t_ns), cmd.q_rad, n)
            if qs is not None:
                return qs
        return self._ruckig(q0, dq0, ddq0, cmd, n)

    def _along_stop(self, stop, t_ns: int, q_rad, n: int) -> list[np.ndarray] | None:
        q, dq, ddq, t0 = stop
        if self._stop_key != t0:
            self._stop_key, self._stop_traj = t0, self._stops.plan(q, dq, ddq)
        traj = self._stop_traj
        if traj is None:
            return None

        def at(t):  # the player holds the stop's end once it is over
            return np.asarray(traj.at_time(min((t - t0) * 1e-9, traj.duration))[0])
        if np.abs(at(t_ns) - np.asarray(q_rad, dtype=float)).max() > ON_STOP_TOL_RAD:
            return None  # the program is not on this stop: not ours to reproduce
        step = int(round(self._dt_s * 1e9))
        return [at(t_ns - (n - i) * step) for i in range(1, n)]

    def _ruckig(self, q0, dq0, ddq0, cmd, n: int) -> list[np.ndarray]:
        inp = self._inp
        inp.current_position, inp.current_velocity, inp.current_acceleration = (
            np.asarray(x, dtype=float).tolist() for x in (q0, dq0, ddq0))
        inp.target_position, inp.target_velocity, inp.target_acceleration = (
            np.asarray(x, dtype=float).tolist() for x in (cmd.q_rad, cmd.dq_radps, cmd.ddq_radps2))
        T = n * self._dt_s
        inp.minimum_duration = T
        try:
            result = self._otg.calculate(inp, self._traj)
        except RuntimeError:  # Ruckig refuses the input outright (e.g. a state beyond the limits)
            return []
        if result not in self._ok or abs(self._traj.duration - T) > DURATION_TOL_S:
            return []
        return [np.asarray(self._traj.at_time(i * self._dt_s)[0]) for i in range(1, n)]


class PacedRobot:
    """The robot port of a robot-paced run: the state the `RobotPacer` read at the packet that started this
    tick, and commands straight to the robot (`FrankaPort`), which refuses what it cannot do by raising
    `RobotFault` (the run then ends with its recording)."""

    faults: list[str] = []  # a real robot does not accept a bad command and hold: it raises

    def __init__(self, pacer, port) -> None:
        self.pacer, self.port = pacer, port

    def read_state(self):
        return self.pacer.state

    def command(self, cmd: JointCommand) -> None:
        self.port.command(cmd)
