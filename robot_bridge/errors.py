"""Errors raised by robot_bridge outside the real-time monitor path.

The safety monitor never raises on bad input (it returns scale 0 with a reason); `RobotBridgeError` is for
set-up problems (a missing URDF, a bad parameter, a robot port that cannot connect or a limit-violating
command sent to the simulated robot); its subclass `RobotFault` is the real robot stopping the motion.
"""


class RobotBridgeError(Exception):
    """A robot_bridge problem with a one-line, user-facing message."""


class RobotFault(RobotBridgeError):
    """The real robot stopped the motion: a reflex, a limit or discontinuity it refused, an error in its state,
    or a lost connection. ``message`` is the robot library's own text, ``errors`` the names of the robot's
    active error flags (may be empty, e.g. for a network timeout). The run must stop and keep its recording."""

    def __init__(self, message: str, errors: tuple[str, ...] = ()) -> None:
        self.message, self.errors = message, tuple(errors)
        super().__init__(message)
