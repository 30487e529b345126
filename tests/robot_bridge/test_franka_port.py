"""The real adapter. The hardware test runs only with HRC_FRANKA_IP set (a Panda in FCI mode on the network)."""

import os

import pytest

from robot_bridge.errors import RobotBridgeError
from robot_bridge.franka_port import FrankaPort
from robot_bridge.port import RobotPort

FRANKA_IP = os.environ.get("HRC_FRANKA_IP")


def test_adapter_satisfies_the_port_protocol_and_needs_connect():
    port = FrankaPort("192.0.2.1")  # TEST-NET address: never a real robot; nothing is opened here
    assert isinstance(port, RobotPort)
    with pytest.raises(RobotBridgeError, match="not connected"):
        port.read_state()


@pytest.mark.skipif(FRANKA_IP is None, reason="hardware test skipped: set HRC_FRANKA_IP to a Panda's FCI address")
def test_real_panda_holds_still_for_one_second():
    from robot_bridge.panda_model import load_panda
    from robot_bridge.records import JointCommand

    panda = load_panda()
    with FrankaPort(FRANKA_IP) as port:
        first = port.read_state()
        assert panda.within_limits(first.q_rad, 0.01)
        for _ in range(1000):  # command the measured start pose: the arm must not move
            js = port.read_state()
            port.command(JointCommand(js.t_ns, first.q_rad, 0 * first.q_rad, 0 * first.q_rad, "hold"))
        assert abs(port.read_state().q_rad - first.q_rad).max() < 1e-3
