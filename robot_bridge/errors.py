"""Errors raised by robot_bridge outside the real-time monitor path.

The safety monitor never raises on bad input (it returns scale 0 with a reason); this exception is for
set-up problems (a missing URDF, a bad parameter, a robot port that cannot connect or a limit-violating
command sent to the simulated robot).
"""


class RobotBridgeError(Exception):
    """A robot_bridge problem with a one-line, user-facing message."""
