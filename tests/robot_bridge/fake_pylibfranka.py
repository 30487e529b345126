"""A fake ``pylibfranka`` module for tests: the documented API of pylibfranka 0.20 (``Robot``,
``ActiveControlBase``, ``RobotState``, ``Duration``, ``Errors``, ``JointPositions``, ``JointVelocities``,
``ControllerMode``, ``RealtimeConfig``, ``RobotMode`` and the exception hierarchy under ``FrankaException``)
in front of a simulated arm, ``FakePanda``, instead of a network connection.

What the fake models, as libfranka documents it:
* the external-control loop: ``start_joint_position_control`` / ``start_joint_velocity_control(mode)``
  return an active control; ``readOnce()`` returns ``(RobotState, Duration)`` with the time since the last
  read (1 ms, more when the loop missed packets); ``writeOnce`` takes the command type of its interface
  (another type raises ``ControlException``, as libfranka's ``wrong_write_once_method_called``); a
  non-finite command raises ``ValueError`` (libfranka's ``std::invalid_argument``); ``motion_finished``
  ends the control; ``Robot.stop()`` preempts it with ``ControlException``; ``read_once()`` while a control
  runs raises ``InvalidOperationException``; ``automatic_error_recovery()`` clears the errors;
* 1 kHz timing as data: the arm owns a clock (``FakePanda.clock``) that each ``readOnce`` moves to the
  next packet's time, so a loop on that clock is paced by the robot, as with the real ``readOnce``;
* the arm tracks commands perfectly one cycle later (q = q_d, dq = dq_d) and, like the robot, refuses a
  command beyond the Panda's joint velocity or acceleration limits: the next ``readOnce`` raises
  ``ControlException`` naming the error flag and the robot is in ``RobotMode.Reflex``;
* the headroom libfranka's rate limiter keeps (``include/franka/rate_limiting.h``: each limit minus 1e-3,
  the velocity limit also 3 lost packets of full acceleration below): a command beyond it is one that
  limiter would change, recorded in ``FakePanda.beyond_rate_limits`` (cycle, what) and executed as sent;
* error injection at a given cycle: a reflex (``ControlException``), a communication error
  (``NetworkException``, the robot stops listening), an error flag in the state without an exception,
  late packets (``Duration`` above 1 ms).
Not modelled: dynamics, torques, Cartesian interfaces, the model library, the gripper.
"""
from __future__ import annotations

import enum
import math

import numpy as np

# --- exceptions (pylibfranka's hierarchy) ---------------------------------------------------------------


class FrankaException(Exception):
    pass


class CommandException(FrankaException):
    pass


class NetworkException(FrankaException):
    pass


class ControlException(FrankaException):
    pass


class InvalidOperationException(FrankaException):
    pass


class RealtimeException(FrankaException):
    pass


# --- enums and small types -----------------------------------------------------------------------------

class RealtimeConfig(enum.Enum):
    kEnforce = 0
    kIgnore = 1


class ControllerMode(enum.Enum):
    JointImpedance = 0
    CartesianImpedance = 1


class RobotMode(enum.Enum):
    Other = 0
    Idle = 1
    Move = 2
    Guiding = 3
    Reflex = 4
    UserStopped = 5
    AutomaticErrorRecovery = 6


ERROR_NAMES = (
    "joint_position_limits_violation", "cartesian_position_limits_violation", "self_collision_avoidance_violation",
    "joint_velocity_violation", "cartesian_velocity_violation", "force_control_safety_violation", "joint_reflex",
    "cartesian_reflex", "max_goal_pose_deviation_violation", "max_path_pose_deviation_violation",
    "cartesian_velocity_profile_safety_violation", "joint_position_motion_generator_start_pose_invalid",
    "joint_motion_generator_position_limits_violation", "joint_motion_generator_velocity_limits_violation",
    "joint_motion_generator_velocity_discontinuity", "joint_motion_generator_acceleration_discontinuity",
    "communication_constraints_violation", "power_limit_violation", "instability_detected",
)


class Errors:
    """Boolean flags, one per error name; true when any is set; ``str`` lists the active names."""

    def __init__(self, *active: str) -> None:
        for name in active:
            if name not in ERROR_NAMES:
                raise ValueError(f"unknown error flag {name!r}")
        for name in ERROR_NAMES:
            setattr(self, name, name in active)

    def __bool__(self) -> bool:
        return any(getattr(self, n) for n in ERROR_NAMES)

    def __str__(self) -> str:
        return ", ".join(n for n in ERROR_NAMES if getattr(self, n))


class Duration:
    """A time span of whole milliseconds (libfranka's resolution)."""

    def __init__(self, milliseconds: int = 0) -> None:
        self._ms = int(milliseconds)

    def to_sec(self) -> float:
        return self._ms / 1000.0


class RobotState:
    """The fields the port uses (the real one has many more)."""

    def __init__(self, q, q_d, dq, dq_d, ddq_d, current_errors, last_motion_errors, robot_mode, time_ms):
        self.q, self.q_d, self.dq, self.dq_d, self.ddq_d = (np.array(x, dtype=float) for x in (q, q_d, dq, dq_d, ddq_d))
        self.tau_J = np.zeros(7)
        self.current_errors, self.last_motion_errors = current_errors, last_motion_errors
        self.robot_mode = robot_mode
        self.time = Duration(time_ms)
        self.control_command_success_rate = 1.0


class JointPositions:
    def __init__(self, q) -> None:
        self.q = _seven(q)
        self.motion_finished = False


class JointVelocities:
    def __init__(self, dq) -> None:
        self.dq = _seven(dq)
        self.motion_finished = False


def _seven(values) -> np.ndarray:
    a = np.array(values, dtype=float)
    if a.shape != (7,):
        raise TypeError(f"expected 7 values, got shape {a.shape}")  # pybind11 refuses the conversion
    return a


# --- the simulated arm on the other end of the network ---------------------------------------------------

PANDA_V_MAX = np.array([2.175, 2.175, 2.175, 2.175, 2.61, 2.61, 2.61])  # rad/s (Franka datasheet)
PANDA_A_MAX = np.array([15.0, 7.5, 10.0, 12.5, 15.0, 20.0, 20.0])       # rad/s^2
CYCLE_MS = 1
# the robot's limit test allows for the rounding of a finite difference at the limit (as the simulated
# Panda's 1e-6 does); a stop planned at exactly the limits sits on them
LIMIT_TOLERANCE = 1.0 + 1e-6
PANDA_J_MAX = np.array([7500.0, 3750.0, 5000.0, 6250.0, 7500.0, 10000.0, 10000.0])  # rad/s^3
# libfranka's rate limits (kLimitEps = 1e-3, kTolNumberPacketsLost = 3, kDeltaT = 1e-3)
RATE_LIMIT_EPS = 1e-3
RATE_V_MAX = PANDA_V_MAX - RATE_LIMIT_EPS - 3.0 * 1e-3 * (PANDA_A_MAX - RATE_LIMIT_EPS)
RATE_A_MAX = PANDA_A_MAX - RATE_LIMIT_EPS
RATE_J_MAX = PANDA_J_MAX - RATE_LIMIT_EPS
READY = (0.0, -math.pi / 4, 0.0, -3 * math.pi / 4, 0.0, math.pi / 2, math.pi / 4)


class PacketClock:
    """The clock of the robot's packets (ns): moved by the arm, read by the loop (``now_ns``)."""

    def __init__(self) -> None:
        self.t_ns = 0

    def now_ns(self) -> int:
        return self.t_ns


class FakePanda:
    """A Panda at ``q0`` (7,) that answers on ``NETWORK[ip]``. ``commands`` records what ``writeOnce`` got,
    as (interface, values); ``faults`` maps a cycle (1 = the first ``readOnce``) to an injected fault."""

    def __init__(self, q0=READY) -> None:
        self.q_d = np.array(q0, dtype=float)
        self.dq_d = np.zeros(7)
        self.ddq_d = np.zeros(7)
        self.clock = PacketClock()
        self.time_ms = 0
        self.cycle = 0
        self.errors = Errors()
        self.last_motion_errors = Errors()
        self.mode = RobotMode.Idle
        self.commands: list[tuple[str, np.ndarray]] = []
        self.faults: dict[int, str] = {}
        self.late: dict[int, int] = {}  # cycle -> packets the loop missed before it
        self.unreachable = False
        self.stop_calls = 0
        self.beyond_rate_limits: list[tuple[int, str]] = []  # (cycle, "velocity"|"acceleration"|"jerk")

    def inject(self, cycle: int, fault: str) -> None:
        """fault: "reflex" (a collision reflex), "network" (the connection drops), "state_error" (an error
        flag in the state, no exception)."""
        if fault not in ("reflex", "network", "state_error"):
            raise ValueError(fault)
        self.faults[cycle] = fault

    def reflex(self, *flags: str) -> ControlException:
        self.errors = self.last_motion_errors = Errors(*flags)
        self.mode = RobotMode.Reflex
        names = ", ".join(f'"{f}"' for f in flags)
        return ControlException(f"libfranka: Move command aborted: motion aborted by reflex! [{names}]")

    def state(self) -> RobotState:
        return RobotState(self.q_d, self.q_d, self.dq_d, self.dq_d, self.ddq_d, self.errors, self.last_motion_errors,
                          self.mode, self.time_ms)


NETWORK: dict[str, FakePanda] = {}


# --- the API -------------------------------------------------------------------------------------------

class ActiveControlBase:
    def __init__(self, robot: "Robot", interface: str) -> None:
        self._robot, self._arm, self._interface = robot, robot._arm, interface
        self._finished = False
        self._stopped = False
        self._pending: np.ndarray | None = None

    def readOnce(self) -> tuple[RobotState, Duration]:
        arm = self._arm
        if self._stopped:
            raise ControlException("libfranka: Motion aborted: the robot was stopped")
        if self._finished:
            raise InvalidOperationException("libfranka: the motion has finished; start a new control")
        if arm.unreachable:
            raise NetworkException("libfranka: UDP receive: Timeout")
        arm.cycle += 1
        elapsed = CYCLE_MS * (1 + arm.late.pop(arm.cycle, 0))
        arm.time_ms += elapsed
        arm.clock.t_ns += elapsed * 1_000_000
        fault = arm.faults.pop(arm.cycle, None)
        if fault == "network":
            arm.unreachable = True
            raise NetworkException("libfranka: UDP receive: Timeout")
        if fault == "reflex":
            self._finished = True
            raise arm.reflex("cartesian_reflex")
        if self._pending is not None:
            self._apply(self._pending, elapsed * 1e-3)
        if fault == "state_error":
            arm.errors = Errors("power_limit_violation")
        return arm.state(), Duration(elapsed)

    def _apply(self, value: np.ndarray, dt_s: float) -> None:
        """The robot executes the last command for the elapsed cycles (perfect tracking) or refuses it."""
        arm = self._arm
        if self._interface == "position":
            dq = (value - arm.q_d) / dt_s
        else:
            dq = value
        ddq = (dq - arm.dq_d) / dt_s
        if np.any(np.abs(dq) > PANDA_V_MAX * LIMIT_TOLERANCE):
            self._finished = True
            raise arm.reflex("joint_motion_generator_velocity_limits_violation")
        if np.any(np.abs(ddq) > PANDA_A_MAX * LIMIT_TOLERANCE):
            self._finished = True
            raise arm.reflex("joint_motion_generator_acceleration_discontinuity")
        dddq = (ddq - arm.ddq_d) / dt_s
        for what, x, limit in (("velocity", dq, RATE_V_MAX), ("acceleration", ddq, RATE_A_MAX),
                               ("jerk", dddq, RATE_J_MAX)):
            if np.any(np.abs(x) > limit):
                arm.beyond_rate_limits.append((arm.cycle, what))
        arm.q_d = arm.q_d + dq * dt_s
        arm.dq_d, arm.ddq_d = dq, ddq

    def writeOnce(self, command) -> None:
        want = JointPositions if self._interface == "position" else JointVelocities
        if not isinstance(command, want):
            raise ControlException("libfranka: Wrong writeOnce method called for the current control interface")
        value = command.q if self._interface == "position" else command.dq
        if not np.all(np.isfinite(value)):
            raise ValueError("Commanding value is infinite or NaN.")
        self._arm.commands.append((self._interface, value.copy()))
        self._pending = value
        if command.motion_finished:
            self._finished = True
            self._arm.mode = RobotMode.Idle
        self._robot._active = None if self._finished else self


class Robot:
    def __init__(self, franka_address: str, realtime_config: RealtimeConfig = RealtimeConfig.kEnforce) -> None:
        arm = NETWORK.get(franka_address)
        if arm is None or arm.unreachable:
            raise NetworkException(f"libfranka: Connection timeout ({franka_address})")
        self._arm, self._active = arm, None
        self.realtime_config = realtime_config

    def _start(self, interface: str, control_type: ControllerMode) -> ActiveControlBase:
        if not isinstance(control_type, ControllerMode):
            raise TypeError("control_type must be a ControllerMode")
        if self._active is not None:
            raise InvalidOperationException("libfranka: a control or motion generator is already running")
        if self._arm.errors:
            raise ControlException(f"libfranka: Move command rejected: the robot is in an error state "
                                   f"({self._arm.errors}); call automatic_error_recovery()")
        self._arm.mode = RobotMode.Move
        self._active = ActiveControlBase(self, interface)
        return self._active

    def start_joint_position_control(self, control_type: ControllerMode) -> ActiveControlBase:
        return self._start("position", control_type)

    def start_joint_velocity_control(self, control_type: ControllerMode) -> ActiveControlBase:
        return self._start("velocity", control_type)

    def read_once(self) -> RobotState:
        if self._active is not None:
            raise InvalidOperationException("libfranka: cannot read while a control loop is running")
        if self._arm.unreachable:
            raise NetworkException("libfranka: UDP receive: Timeout")
        return self._arm.state()

    def stop(self) -> None:
        self._arm.stop_calls += 1
        if self._arm.unreachable:
            raise NetworkException("libfranka: TCP send: connection lost")
        if self._active is not None:
            self._active._stopped = True
            self._active = None
        self._arm.mode = RobotMode.Idle
        self._arm.dq_d = np.zeros(7)

    def automatic_error_recovery(self) -> None:
        if self._arm.unreachable:
            raise NetworkException("libfranka: UDP receive: Timeout")
        self._arm.errors = Errors()
        self._arm.mode = RobotMode.Idle
