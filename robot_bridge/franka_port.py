"""Real Panda adapter for the robot port, over pylibfranka (optional extra: ``pip install hrc-localizer[franka]``).

Why pylibfranka and not franky-control
--------------------------------------
Both ship CPython 3.11 manylinux wheels. ``franky-control`` is a high-level library built on Ruckig: you give it
targets and it plans and executes the motion itself, with a *relative dynamics factor* to slow it. That is
exactly what must not happen here: robot_bridge already plans the nominal trajectory, applies the speed scale
in ONE place (the player) and simulates the very stop it executes. A second planner with its own speed factor
would be a second authority over speed (the "override applied twice" anti-pattern) and its stopping behaviour
would no longer be the one S_p was computed for. ``pylibfranka`` is Franka's official binding of libfranka's
1 kHz external-control loop (``readOnce`` / ``writeOnce``): it streams our joint commands unchanged, which is
the port protocol 1:1, and it follows libfranka releases.

The external-control loop (pylibfranka's documented API)
--------------------------------------------------------
``Robot(ip, RealtimeConfig)`` connects; ``start_joint_position_control(ControllerMode.JointImpedance)`` or
``start_joint_velocity_control(...)`` returns an active control; then every 1 ms cycle
``readOnce() -> (RobotState, Duration)`` blocks until the robot's next packet (so the robot paces the loop)
and ``writeOnce(JointPositions(q) | JointVelocities(dq))`` answers it. ``readOnce`` raises ``ControlException``
(reflex, limit, discontinuity: the robot is in an error state), ``NetworkException`` (connection lost, timeout)
or other ``FrankaException``s; ``RobotState.current_errors`` / ``last_motion_errors`` name the error flags.
``robot.stop()`` ends the motion; ``automatic_error_recovery()`` clears recoverable errors.

Here: ``FrankaPort(robot_ip, clock, interface)``; ``read_state()`` stamps each state with ``clock.now_ns()``
(the loop's clock, so the monitor's staleness check compares like with like) and converts any library
exception, or an error flag in the state, into ``RobotFault`` with the library's message. ``read_state`` and
``command`` must alternate (the robot expects one answer per packet). Time is read only from the injected
clock. Nothing of this has run on a real Panda (docs/robot_bridge.md).
"""

from __future__ import annotations

from typing import Protocol

import numpy as np

from .errors import RobotBridgeError, RobotFault
from .records import JointCommand, JointState

INTERFACES = ("position", "velocity")
CYCLE_S = 1e-3  # libfranka's control period


class Clock(Protocol):
    def now_ns(self) -> int: ...


def _import_pylibfranka():
    try:
        import pylibfranka  # noqa: PLC0415 - optional extra, imported lazily
    except ImportError as exc:
        raise RobotBridgeError("the real Panda needs the optional extra: pip install 'hrc-localizer[franka]'") from exc
    return pylibfranka


def error_names(errors) -> tuple[str, ...]:
    """The active flags of a pylibfranka ``Errors`` (its ``str`` is the comma-separated list of names,
    libfranka prints it bracketed and quoted); () when none is set."""
    if not errors:
        return ()
    text = str(errors).strip().strip("[]")
    return tuple(n.strip().strip('"') for n in text.split(",") if n.strip())


class FrankaPort:
    """A ``RobotPort`` on a real Panda at ``robot_ip``: joint-impedance ``interface`` "position" (streams
    ``JointCommand.q_rad``) or "velocity" (streams ``JointCommand.dq_radps``), states stamped on ``clock``.

    ``connect()`` opens the control loop (``recover_errors=True`` first clears recoverable errors left from
    an earlier run); ``read_state`` / ``command`` then alternate at 1 kHz; ``close()`` stops the robot.
    ``missed_packets`` counts robot cycles the loop did not answer (``Duration`` above 1 ms). ``library`` is
    the pylibfranka module (default: imported on ``connect``; tests pass a fake). Usable as a context manager.
    """

    def __init__(self, robot_ip: str, clock: Clock, interface: str = "position", *, realtime_enforce: bool = True,
                 recover_errors: bool = False, library=None) -> None:
        if interface not in INTERFACES:
            raise RobotBridgeError(f"FrankaPort interface must be one of {', '.join(INTERFACES)}, got {interface!r}")
        if not callable(getattr(clock, "now_ns", None)):
            raise RobotBridgeError("FrankaPort needs the loop's clock (an object with now_ns())")
        self.robot_ip, self.clock, self.interface = robot_ip, clock, interface
        self.realtime_enforce, self.recover_errors = realtime_enforce, recover_errors
        self.missed_packets = 0
        self.initial_q_rad: np.ndarray | None = None  # the arm's pose when connect() found it (rad)
        self.stop_error: str | None = None  # what robot.stop() raised in close(), if anything
        self._lib = library
        self._robot = None
        self._control = None
        self._awaiting_command = False

    @property
    def connected(self) -> bool:
        return self._control is not None

    def connect(self) -> "FrankaPort":
        lib = self._lib if self._lib is not None else _import_pylibfranka()
        try:
            rt = lib.RealtimeConfig.kEnforce if self.realtime_enforce else lib.RealtimeConfig.kIgnore
            self._robot = lib.Robot(self.robot_ip, rt)
            if self.recover_errors:
                self._robot.automatic_error_recovery()
            self.initial_q_rad = np.asarray(self._robot.read_once().q, dtype=float)  # before control starts
            start = (self._robot.start_joint_position_control if self.interface == "position"
                     else self._robot.start_joint_velocity_control)
            self._control = start(lib.ControllerMode.JointImpedance)
        except lib.FrankaException as exc:
            self._robot = None
            raise RobotBridgeError(f"cannot start {self.interface} control of the Panda at {self.robot_ip}: "
                                   f"{type(exc).__name__}: {exc}") from exc
        self._lib = lib
        return self

    def read_state(self) -> JointState:
        """The robot's next state (blocks until its packet), stamped with ``clock.now_ns()``."""
        control = self._require()
        try:
            state, duration = control.readOnce()
        except self._lib.FrankaException as exc:
            raise self._fault(exc) from exc
        names = error_names(state.current_errors)
        if names:
            raise RobotFault(f"the Panda reports errors: {', '.join(names)}", names)
        self.missed_packets += max(0, round(duration.to_sec() / CYCLE_S) - 1)
        self._awaiting_command = True
        return JointState(self.clock.now_ns(), np.asarray(state.q, dtype=float), np.asarray(state.dq, dtype=float),
                          np.asarray(state.ddq_d, dtype=float))

    def command(self, cmd: JointCommand) -> None:
        """Answer the last state with ``cmd``'s positions or velocities, unchanged."""
        control = self._require()
        if not self._awaiting_command:
            raise RobotBridgeError("FrankaPort.command() must answer a read_state() (one command per robot packet)")
        lib = self._lib
        out = (lib.JointPositions([float(x) for x in cmd.q_rad]) if self.interface == "position"
               else lib.JointVelocities([float(x) for x in cmd.dq_radps]))
        try:
            control.writeOnce(out)
        except lib.FrankaException as exc:
            raise self._fault(exc) from exc
        self._awaiting_command = False

    def close(self) -> None:
        """Stop the robot's motion and release it. Never raises (it runs while an error is handled): what
        ``robot.stop()`` raised is kept in ``stop_error``."""
        if self._robot is None:
            return
        try:
            self._robot.stop()
        except Exception as exc:  # noqa: BLE001 - the robot may already be gone; the caller's error matters more
            self.stop_error = f"{type(exc).__name__}: {exc}"
        finally:
            self._robot = self._control = None
            self._awaiting_command = False

    def _require(self):
        if self._control is None:
            raise RobotBridgeError("FrankaPort is not connected (call connect())")
        return self._control

    def _fault(self, exc: Exception) -> RobotFault:
        """A library exception as a RobotFault carrying the library's message (libfranka puts the error flags
        of a reflex in it, e.g. 'Motion aborted by reflex! ["cartesian_reflex"]')."""
        kind = ("communication with the Panda failed" if isinstance(exc, self._lib.NetworkException)
                else "the Panda stopped the motion")
        return RobotFault(f"{kind}: {type(exc).__name__}: {exc}")

    def __enter__(self) -> "FrankaPort":
        return self.connect()

    def __exit__(self, *exc) -> None:
        self.close()
