"""Real Panda adapter for the robot port, over pylibfranka (optional extra: ``pip install hrc-localizer[franka]``).

Why pylibfranka and not franky-control
--------------------------------------
Both ship CPython 3.11 manylinux wheels. ``franky-control`` is a high-level library built on Ruckig: you give it
targets and it plans and executes the motion itself, with a *relative dynamics factor* to slow it. That is
exactly what must not happen here: robot_bridge already plans the nominal trajectory, applies the speed scale
in ONE place (the player) and simulates the very stop it executes. A second planner with its own speed factor
would be a second authority over speed (the "override applied twice" anti-pattern) and its stopping behaviour
would no longer be the one S_p was computed for. ``pylibfranka`` is Franka's official binding of libfranka's
1 kHz external-control loop (``readOnce`` / ``writeOnce``): it streams our joint positions unchanged, which is
the port protocol 1:1, and it follows libfranka releases. franky would be the better choice for an application
that wants point-to-point motions without its own trajectory layer.

Real time: ``readOnce`` blocks until the robot's next 1 ms packet, so the loop is paced by the robot. The
robot aborts after 20 consecutive missed packets; the player's heartbeat stops the arm long before that when
the monitor falls silent. This is the one module allowed to read a clock (``time.monotonic_ns`` at each read).
"""

from __future__ import annotations

import time

import numpy as np

from .errors import RobotBridgeError
from .records import JointCommand, JointState


def _import_pylibfranka():
    try:
        import pylibfranka  # noqa: PLC0415 - optional extra, imported lazily
    except ImportError as exc:
        raise RobotBridgeError("the real Panda needs the optional extra: pip install 'hrc-localizer[franka]'") from exc
    return pylibfranka


class FrankaPort:
    """A ``RobotPort`` on a real Panda at ``robot_ip`` in joint-impedance position control.

    ``connect()`` opens the control loop; ``read_state`` / ``command`` must then alternate at 1 kHz
    (``read_state`` blocks for the next packet); ``close()`` finishes the motion. Usable as a context manager.
    """

    def __init__(self, robot_ip: str, realtime_enforce: bool = True):
        self.robot_ip = robot_ip
        self.realtime_enforce = realtime_enforce
        self._lib = None
        self._robot = None
        self._control = None

    def connect(self) -> "FrankaPort":
        lib = _import_pylibfranka()
        try:
            rt = lib.RealtimeConfig.kEnforce if self.realtime_enforce else lib.RealtimeConfig.kIgnore
            self._robot = lib.Robot(self.robot_ip, rt)
            self._control = self._robot.start_joint_position_control(lib.ControllerMode.JointImpedance)
        except Exception as exc:  # libfranka raises NetworkException, ControlException, ...
            raise RobotBridgeError(f"cannot connect to the Panda at {self.robot_ip}: {exc}") from exc
        self._lib = lib
        return self

    def read_state(self) -> JointState:
        if self._control is None:
            raise RobotBridgeError("FrankaPort is not connected (call connect())")
        state, _duration = self._control.readOnce()
        return JointState(time.monotonic_ns(), np.asarray(state.q, dtype=float), np.asarray(state.dq, dtype=float))

    def command(self, cmd: JointCommand) -> None:
        if self._control is None:
            raise RobotBridgeError("FrankaPort is not connected (call connect())")
        self._control.writeOnce(self._lib.JointPositions(list(map(float, cmd.q_rad))))

    def close(self) -> None:
        if self._robot is not None:
            try:
                self._robot.stop()
            finally:
                self._robot = self._control = None

    def __enter__(self) -> "FrankaPort":
        return self.connect()

    def __exit__(self, *exc) -> None:
        self.close()
